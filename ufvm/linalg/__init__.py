"""Thread-parallel, deterministic sparse linear-algebra kernels (issue 18).

``ufvm.linalg.kernels``: CSR products, Chebyshev smoothing steps and the fused CG / BiCGSTAB
vector updates as numba ``prange`` loops over fixed blocks of rows.  Every reduction (a dot
product, a norm, a mean) is summed block by block in a fixed order: the result is the same bit
for bit on any number of threads, and the same as the serial variant of the kernel.
"""
