"""OpenFOAM icoFoam reference runs of the 2D Taylor-Green vortex (peer for ufvm).

Needs OpenFOAM v1912 from Debian (``benchmarks/openfoam/install.sh``); the Debian
package puts the applications in /usr/bin and its etc/ files in /usr/share/openfoam.
The applications only need ``WM_PROJECT_DIR`` to find etc/controlDict, which this
module sets itself (no ``source .../bashrc`` needed).  See docs/openfoam.md.

Main entry point::

    from benchmarks.openfoam.icofoam import run_taylor_green
    r = run_taylor_green("tg32hex.msh2", dt=0.01, t_end=0.5, nu=0.01, p_tol=1e-8,
                         n_threads=1, workdir="/tmp/of_tg32hex")

Command line::

    python benchmarks/openfoam/icofoam.py --n 32 --kind hex --dt 0.01 --t-end 0.5
    python benchmarks/openfoam/icofoam.py --msh mesh.msh2 --np 2 --ddt CrankNicolson

Flow: u = U0 sin x cos y, v = -U0 cos x sin y, p = U0^2/4 (cos 2x + cos 2y)
(kinematic, rho = 1) on [0, 2 pi]^2; velocity decays as exp(-2 nu t), pressure as
exp(-4 nu t).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

FOAM_DIR_CANDIDATES = (
    "/usr/share/openfoam",                 # Debian / Ubuntu package "openfoam"
    "/usr/lib/openfoam/openfoam1912",      # openfoam.com .deb layout
    "/opt/openfoam1912",
)
L = 2.0 * math.pi
TWO_PI = repr(L)

HEADER = """/*--------------------------------*- C++ -*----------------------------------*\\
  written by benchmarks/openfoam/icofoam.py (ufvm reference peer)
\\*---------------------------------------------------------------------------*/
FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    object      {obj};
}}
"""


# --------------------------------------------------------------------------------------
# environment
# --------------------------------------------------------------------------------------
def foam_dir() -> str | None:
    """The OpenFOAM project directory (holding etc/controlDict), or None."""
    env = os.environ.get("WM_PROJECT_DIR")
    cands = ([env] if env else []) + list(FOAM_DIR_CANDIDATES)
    for d in cands:
        if d and os.path.isfile(os.path.join(d, "etc", "controlDict")):
            return d
    return None


def available() -> bool:
    """True when icoFoam, gmshToFoam, createPatch and postProcess can be run.

    UFVM_NO_OPENFOAM=1 in the environment forces False (to exercise the skip path).
    """
    if os.environ.get("UFVM_NO_OPENFOAM", "") not in ("", "0") or foam_dir() is None:
        return False
    return all(shutil.which(a, path=foam_env()["PATH"])
               for a in ("icoFoam", "gmshToFoam", "createPatch", "postProcess"))


def mpi_available() -> bool:
    env = foam_env()
    return all(shutil.which(a, path=env["PATH"])
               for a in ("mpirun", "decomposePar", "reconstructPar"))


def foam_env() -> dict:
    """os.environ plus what the Debian OpenFOAM binaries need (and mpirun as root)."""
    env = dict(os.environ)
    d = foam_dir()
    if d:
        env["WM_PROJECT_DIR"] = d
        env.setdefault("WM_PROJECT", "OpenFOAM")
        env.setdefault("WM_PROJECT_VERSION", "v1912")
    # Debian installs the applications to /usr/bin; other layouts keep platforms/*/bin
    paths = env.get("PATH", "").split(os.pathsep)
    if d:
        for extra in sorted(pathlib.Path(d).glob("platforms/*/bin")):
            if str(extra) not in paths:
                paths.append(str(extra))
    if "/usr/bin" not in paths:
        paths.append("/usr/bin")
    env["PATH"] = os.pathsep.join(p for p in paths if p)
    # OpenMPI refuses to run as root without these (the CI / dev machines run as root)
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


class FoamError(RuntimeError):
    pass


def run_foam(args, case, log_name: str, env=None) -> float:
    """Run an OpenFOAM command in ``case``, log to case/log.<log_name>; return wall s."""
    case = pathlib.Path(case)
    log = case / f"log.{log_name}"
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        rc = subprocess.call([str(a) for a in args], cwd=case, stdout=fh,
                             stderr=subprocess.STDOUT, env=env or foam_env())
    wall = time.perf_counter() - t0
    text = log.read_text(errors="replace")
    if rc != 0 or "FOAM FATAL" in text:
        tail = "\n".join(text.splitlines()[-30:])
        raise FoamError(f"{' '.join(map(str, args))} failed (rc={rc}) in {case}:\n{tail}")
    return wall


# --------------------------------------------------------------------------------------
# field I/O (ASCII)
# --------------------------------------------------------------------------------------
def read_internal_field(path) -> np.ndarray:
    """internalField of an ASCII OpenFOAM field file: shape (n,) or (n, 3).

    Handles ``nonuniform List<scalar|vector> N (...)`` (block and inline forms) and
    ``uniform v`` (returned with length 1).
    """
    text = pathlib.Path(path).read_text()
    i = text.find("internalField")
    if i < 0:
        raise ValueError(f"{path}: no internalField")
    rest = text[i + len("internalField"):]
    m = re.match(r"\s*uniform\s+(\([^)]*\)|[^;\s]+)\s*;", rest)
    if m:
        v = np.array(m.group(1).strip("()").split(), float)
        return v.reshape(1, -1) if v.size > 1 else v
    m = re.match(r"\s*nonuniform\s+List<(\w+)>\s*(\d+)\s*\(", rest)
    if not m:
        raise ValueError(f"{path}: cannot parse internalField")
    kind, n = m.group(1), int(m.group(2))
    start = i + len("internalField") + m.end()
    ncomp = {"scalar": 1, "vector": 3, "symmTensor": 6, "tensor": 9}.get(kind)
    if ncomp is None:
        raise ValueError(f"{path}: unsupported List<{kind}>")

    def values(end):
        body = text[start:end].replace("(", " ").replace(")", " ")
        try:
            return np.array(body.split(), dtype=float)
        except ValueError:  # ran past the list into words
            return np.empty(0)

    # block form: entries one per line, the list closes with ")" at a line start
    end = text.find("\n)", start)
    vals = values(end) if end >= 0 else np.empty(0)
    if vals.size != n * ncomp:
        # inline form "N(a b c)" (short lists): match parentheses
        depth, j = 1, start
        while depth and j < len(text):
            depth += (text[j] == "(") - (text[j] == ")")
            j += 1
        vals = values(j - 1)
    if vals.size != n * ncomp:
        raise ValueError(f"{path}: expected {n}x{ncomp} values, got {vals.size}")
    return vals if ncomp == 1 else vals.reshape(n, ncomp)


def write_field(path, name: str, values: np.ndarray, dimensions: str, boundary: str):
    """Write a volScalarField / volVectorField with a nonuniform internalField."""
    values = np.asarray(values, float)
    vec = values.ndim == 2
    cls = "volVectorField" if vec else "volScalarField"
    lines = [HEADER.format(cls=cls, obj=name), f"dimensions      {dimensions};\n"]
    n = values.shape[0]
    lines.append(f"internalField   nonuniform List<{'vector' if vec else 'scalar'}>\n{n}\n(\n")
    if vec:
        body = "\n".join(f"({a:.15g} {b:.15g} {c:.15g})" for a, b, c in values)
    else:
        body = "\n".join(f"{a:.15g}" for a in values)
    lines.append(body + "\n)\n;\n\n")
    lines.append(f"boundaryField\n{{\n{boundary}}}\n")
    pathlib.Path(path).write_text("".join(lines))


# --------------------------------------------------------------------------------------
# Taylor-Green
# --------------------------------------------------------------------------------------
def tg_velocity(xyz: np.ndarray, t: float, nu: float, U0: float = 1.0) -> np.ndarray:
    x, y = xyz[:, 0], xyz[:, 1]
    f = U0 * math.exp(-2.0 * nu * t)
    return np.column_stack([f * np.sin(x) * np.cos(y), -f * np.cos(x) * np.sin(y),
                            np.zeros_like(x)])


def tg_pressure(xyz: np.ndarray, t: float, nu: float, U0: float = 1.0) -> np.ndarray:
    x, y = xyz[:, 0], xyz[:, 1]
    return 0.25 * U0 ** 2 * math.exp(-4.0 * nu * t) * (np.cos(2 * x) + np.cos(2 * y))


def _msh_has_tets(msh_path) -> bool:
    """True if a MSH 2.2 ASCII file holds tetrahedra (element type 4)."""
    with open(msh_path) as fh:
        inside = False
        for line in fh:
            if line.startswith("$Elements"):
                inside = True
                next(fh)
                continue
            if line.startswith("$EndElements"):
                break
            if inside:
                parts = line.split(None, 2)
                if len(parts) > 1 and parts[1] == "4":
                    return True
    return False


def _msh_bounds_z(msh_path) -> tuple[float, float]:
    zs = []
    with open(msh_path) as fh:
        for line in fh:
            if line.startswith("$Nodes"):
                n = int(next(fh))
                for _ in range(n):
                    zs.append(float(next(fh).split()[3]))
                break
    return min(zs), max(zs)


def _ensure_msh22(msh_path, workdir: pathlib.Path) -> pathlib.Path:
    """Return a MSH 2.2 ASCII file: the input itself, or a meshio conversion."""
    msh_path = pathlib.Path(msh_path)
    with open(msh_path, "rb") as fh:
        head = fh.read(64).decode("latin-1").split()
    if len(head) >= 3 and head[0] == "$MeshFormat" and head[1].startswith("2.2") \
            and head[2] == "0":
        return msh_path
    # 4.1 (or binary 2.2): re-write with gmsh, which keeps physical names and periodicity
    import gmsh
    out = workdir / (msh_path.stem + "_v22.msh")
    gmsh.initialize(["", "-nt", "1"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(msh_path))
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.write(str(out))
    finally:
        gmsh.finalize()
    return out


def _controldict(dt, t_end, steps):
    return HEADER.format(cls="dictionary", obj="controlDict") + f"""
application     icoFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {t_end!r};
deltaT          {dt!r};
writeControl    timeStep;
writeInterval   {steps};
purgeWrite      0;
writeFormat     ascii;
writePrecision  15;
writeCompression off;
timeFormat      general;
timePrecision   10;
runTimeModifiable false;
"""


def _fvschemes(ddt):
    return HEADER.format(cls="dictionary", obj="fvSchemes") + f"""
ddtSchemes           {{ default {ddt}; }}
gradSchemes          {{ default Gauss linear; }}
divSchemes           {{ default none; div(phi,U) Gauss linear; }}
laplacianSchemes     {{ default Gauss linear corrected; }}
interpolationSchemes {{ default linear; }}
snGradSchemes        {{ default corrected; }}
"""


def _fvsolution(p_tol, p_solver, u_tol, n_correctors, n_nonorth):
    if p_solver.upper() == "GAMG":
        psolv = "solver GAMG; smoother GaussSeidel; nCellsInCoarsestLevel 10;"
    else:
        psolv = "solver PCG; preconditioner DIC;"
    return HEADER.format(cls="dictionary", obj="fvSolution") + f"""
solvers
{{
    p      {{ {psolv} tolerance {p_tol:g}; relTol 0; }}
    pFinal {{ $p; relTol 0; }}
    U      {{ solver smoothSolver; smoother symGaussSeidel; tolerance {u_tol:g}; relTol 0; }}
}}
PISO
{{
    nCorrectors              {n_correctors};
    nNonOrthogonalCorrectors {n_nonorth};
    pRefCell                 0;
    pRefValue                0;
}}
"""


def _createpatchdict(z_bc, dz):
    def cyc(a, vec):
        neg = " ".join(repr(-v) if v else "0" for v in vec)
        pos = " ".join(repr(v) if v else "0" for v in vec)
        return (f"    {{ name cyc_{a}min; patchInfo {{ type cyclic; neighbourPatch cyc_{a}max;"
                f" transform translational; separationVector ({pos}); }}"
                f" constructFrom patches; patches ({a}min); }}\n"
                f"    {{ name cyc_{a}max; patchInfo {{ type cyclic; neighbourPatch cyc_{a}min;"
                f" transform translational; separationVector ({neg}); }}"
                f" constructFrom patches; patches ({a}max); }}\n")
    body = cyc("x", (L, 0.0, 0.0)) + cyc("y", (0.0, L, 0.0))
    if z_bc == "cyclic":
        body += cyc("z", (0.0, 0.0, dz))
    else:
        body += ("    { name frontAndBack; patchInfo { type empty; }"
                 " constructFrom patches; patches (zmin zmax); }\n")
    return HEADER.format(cls="dictionary", obj="createPatchDict") + f"""
matchTolerance 1e-4;
pointSync      false;
patches
(
{body});
"""


def _boundary_block(z_bc):
    b = '    "cyc_.*"     { type cyclic; }\n'
    if z_bc != "cyclic":
        b += "    frontAndBack { type empty; }\n"
    return b


def _decomposepar(np_):
    # "simple" (geometric) needs no third-party library: the Debian build's scotch /
    # metis decomposition methods are dummy stubs.  Split x by nx, y by ny (nx*ny = np).
    ny = max(d for d in range(1, int(math.isqrt(np_)) + 1) if np_ % d == 0)
    nx = np_ // ny
    return HEADER.format(cls="dictionary", obj="decomposeParDict") + f"""
numberOfSubdomains {np_};
method          simple;
coeffs          {{ n ({nx} {ny} 1); delta 0.001; }}
simpleCoeffs    {{ n ({nx} {ny} 1); delta 0.001; }}
"""


def setup_case(msh_path, workdir, dt, t_end, nu, p_tol, *, ddt="Euler", z_bc="auto",
               p_solver="PCG", u_tol=1e-10, n_correctors=2, n_nonorth=0, U0=1.0,
               n_procs=1) -> dict:
    """Build the icoFoam case in ``workdir`` (wiped first). Returns case facts."""
    workdir = pathlib.Path(workdir).resolve()
    if workdir.exists():
        shutil.rmtree(workdir)
    (workdir / "system").mkdir(parents=True)
    (workdir / "constant").mkdir()
    (workdir / "0").mkdir()
    steps = int(round(t_end / dt))
    if abs(steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"t_end={t_end} is not a whole number of steps of dt={dt}")
    msh22 = _ensure_msh22(msh_path, workdir)
    if z_bc == "auto":
        z_bc = "cyclic" if _msh_has_tets(msh22) else "empty"
    z0, z1 = _msh_bounds_z(msh22)
    (workdir / "system" / "controlDict").write_text(_controldict(dt, t_end, steps))
    (workdir / "system" / "fvSchemes").write_text(_fvschemes(ddt))
    (workdir / "system" / "fvSolution").write_text(
        _fvsolution(p_tol, p_solver, u_tol, n_correctors, n_nonorth))
    (workdir / "system" / "createPatchDict").write_text(_createpatchdict(z_bc, z1 - z0))
    (workdir / "system" / "decomposeParDict").write_text(_decomposepar(max(1, n_procs)))
    (workdir / "constant" / "transportProperties").write_text(
        HEADER.format(cls="dictionary", obj="transportProperties")
        + f"\nnu              [0 2 -1 0 0 0 0] {nu!r};\n")
    t0 = time.perf_counter()
    run_foam(["gmshToFoam", str(msh22)], workdir, "gmshToFoam")
    run_foam(["createPatch", "-overwrite"], workdir, "createPatch")
    run_foam(["postProcess", "-funcs", "(writeCellCentres writeCellVolumes)", "-time", "0"],
             workdir, "postProcess")
    C = read_internal_field(workdir / "0" / "C")
    V = read_internal_field(workdir / "0" / "V")
    for f in ("C", "V"):  # keep them out of the solver's time directory
        shutil.move(workdir / "0" / f, workdir / "constant" / f"cell{f}")
    bnd = _boundary_block(z_bc)
    write_field(workdir / "0" / "U", "U", tg_velocity(C, 0.0, nu, U0),
                "[0 1 -1 0 0 0 0]", bnd)
    write_field(workdir / "0" / "p", "p", tg_pressure(C, 0.0, nu, U0),
                "[0 2 -2 0 0 0 0]", bnd)
    setup_s = time.perf_counter() - t0
    return {"workdir": workdir, "steps": steps, "cells": int(C.shape[0]), "C": C, "V": V,
            "z_bc": z_bc, "setup_s": setup_s, "msh22": msh22}


_SOLVE_RE = re.compile(r"^(\w+):\s+Solving for (\w+), Initial residual = (\S+), "
                       r"Final residual = (\S+), No Iterations (\d+)")


def parse_log(text: str) -> dict:
    """Per-step solver statistics and timings from an icoFoam log."""
    steps = []
    cur = None
    exec_times, clock_times = [], []
    for line in text.splitlines():
        if line.startswith("Time = "):
            cur = {"p_iters": [], "U_iters": [], "p_res0": []}
            steps.append(cur)
            continue
        m = _SOLVE_RE.match(line.strip())
        if m and cur is not None:
            field, it = m.group(2), int(m.group(5))
            if field == "p":
                cur["p_iters"].append(it)
                cur["p_res0"].append(float(m.group(3).rstrip(",")))
            elif field.startswith("U"):
                cur["U_iters"].append(it)
            continue
        if line.startswith("ExecutionTime"):
            m2 = re.match(r"ExecutionTime = (\S+) s\s+ClockTime = (\S+) s", line)
            if m2:
                exec_times.append(float(m2.group(1)))
                clock_times.append(float(m2.group(2)))
    p_tot = [sum(s["p_iters"]) for s in steps]
    u_tot = [sum(s["U_iters"]) for s in steps]
    n_p = sum(len(s["p_iters"]) for s in steps)
    out = {
        "log_steps": len(steps),
        "p_iterations_per_step": float(np.mean(p_tot)) if p_tot else float("nan"),
        "p_iterations_per_solve": (sum(p_tot) / n_p) if n_p else float("nan"),
        "p_solves_per_step": (n_p / len(steps)) if steps else 0.0,
        "U_iterations_per_step": float(np.mean(u_tot)) if u_tot else float("nan"),
        "exec_time_s": exec_times[-1] if exec_times else float("nan"),
        "clock_time_s": clock_times[-1] if clock_times else float("nan"),
    }
    # CPU time of the time loop alone: last minus first step, scaled to all steps
    if len(exec_times) >= 2:
        out["loop_cpu_s"] = (exec_times[-1] - exec_times[0]) * len(exec_times) / (
            len(exec_times) - 1)
    else:
        out["loop_cpu_s"] = out["exec_time_s"]
    return out


def _latest_time_dir(case: pathlib.Path) -> tuple[float, pathlib.Path]:
    best = None
    for d in case.iterdir():
        if d.is_dir():
            try:
                t = float(d.name)
            except ValueError:
                continue
            if best is None or t > best[0]:
                best = (t, d)
    if best is None:
        raise FoamError(f"no time directories in {case}")
    return best


def rel_l2(a: np.ndarray, b: np.ndarray, V: np.ndarray) -> float:
    """sqrt(sum V |a-b|^2 / sum V |b|^2)."""
    d = (a - b).reshape(len(V), -1)
    e = b.reshape(len(V), -1)
    return float(math.sqrt(np.sum(V[:, None] * d * d) / np.sum(V[:, None] * e * e)))


def run_taylor_green(msh_path, dt: float, t_end: float, nu: float, p_tol: float,
                     n_threads: int = 1, workdir=None, *, ddt: str = "Euler",
                     z_bc: str = "auto", p_solver: str = "PCG", u_tol: float = 1e-10,
                     n_correctors: int = 2, n_nonorth: int = 0, U0: float = 1.0) -> dict:
    """Run icoFoam on the 2D Taylor-Green vortex and compare with the exact solution.

    msh_path   gmsh mesh of [0,2pi]^2 x [0,dz] with physical surfaces xmin..zmax
               (MSH 2.2 ASCII preferred; other versions are re-written with gmsh)
    dt, t_end  fixed time step and end time (t_end must be a multiple of dt)
    nu         kinematic viscosity
    p_tol      absolute tolerance of the pressure solver (relTol 0)
    n_threads  MPI ranks: 1 = serial; >1 = decomposePar (simple) + mpirun -np n
    workdir    case directory (wiped); default: a new temp directory
    ddt        "Euler" (icoFoam default), "CrankNicolson 0.9", "backward", ...
    z_bc       "empty" (2D, one layer, hex/prism), "cyclic", or "auto" (cyclic for tets)
    p_solver   "PCG" (DIC-preconditioned CG) or "GAMG"

    Returns dict: cells, steps, wall_s (icoFoam wall-clock incl. its ~0.1 s start-up,
    excluding mesh conversion / decomposition), time_per_cell_step (wall_s / (cells
    steps)), loop_cpu_s and time_per_cell_step_cpu (log ExecutionTime of the time loop,
    master rank), l2_error_u (relative, volume-weighted, vs exact TG at t_end),
    linf_error_u (relative to U0 e^{-2 nu t}), l2_error_p (mean removed),
    p_iterations_per_step (summed over PISO correctors), p_iterations_per_solve,
    U_iterations_per_step, setup_s, t_final, workdir, options.
    """
    if not available():
        raise FoamError("OpenFOAM not found: run benchmarks/openfoam/install.sh")
    if workdir is None:
        workdir = tempfile.mkdtemp(prefix="icofoam_tg_")
    n_threads = int(n_threads)
    case = setup_case(msh_path, workdir, dt, t_end, nu, p_tol, ddt=ddt, z_bc=z_bc,
                      p_solver=p_solver, u_tol=u_tol, n_correctors=n_correctors,
                      n_nonorth=n_nonorth, U0=U0, n_procs=n_threads)
    wd = case["workdir"]
    env = foam_env()
    if n_threads > 1:
        if not mpi_available():
            raise FoamError("mpirun/decomposePar not found; run serially (n_threads=1)")
        t0 = time.perf_counter()
        run_foam(["decomposePar", "-force"], wd, "decomposePar", env)
        case["setup_s"] += time.perf_counter() - t0
        wall = run_foam(["mpirun", "--oversubscribe", "-np", str(n_threads), "icoFoam",
                         "-parallel"], wd, "icoFoam", env)
        run_foam(["reconstructPar", "-latestTime"], wd, "reconstructPar", env)
    else:
        wall = run_foam(["icoFoam"], wd, "icoFoam", env)
    stats = parse_log((wd / "log.icoFoam").read_text(errors="replace"))
    t_fin, tdir = _latest_time_dir(wd)
    if abs(t_fin - t_end) > 0.5 * dt:
        raise FoamError(f"icoFoam stopped at t={t_fin}, expected {t_end}")
    t_exact = case["steps"] * dt
    C, V = case["C"], case["V"]
    U = read_internal_field(tdir / "U")
    p = read_internal_field(tdir / "p")
    Ue = tg_velocity(C, t_exact, nu, U0)
    pe = tg_pressure(C, t_exact, nu, U0)
    pm = p - np.sum(V * p) / np.sum(V)
    pem = pe - np.sum(V * pe) / np.sum(V)
    cells, steps = case["cells"], case["steps"]
    amp = U0 * math.exp(-2.0 * nu * t_exact)
    return {
        "solver": "icoFoam (OpenFOAM v1912)",
        "mesh": str(msh_path),
        "cells": cells,
        "steps": steps,
        "dt": dt,
        "t_end": t_end,
        "t_final": t_fin,
        "nu": nu,
        "n_threads": n_threads,
        "wall_s": wall,
        "time_per_cell_step": wall / (cells * steps),
        "loop_cpu_s": stats["loop_cpu_s"],
        "time_per_cell_step_cpu": stats["loop_cpu_s"] / (cells * steps),
        "exec_time_s": stats["exec_time_s"],
        "setup_s": case["setup_s"],
        "l2_error_u": rel_l2(U[:, :2], Ue[:, :2], V),
        "linf_error_u": float(np.max(np.linalg.norm(U[:, :2] - Ue[:, :2], axis=1)) / amp),
        "l2_error_p": rel_l2(pm, pem, V),
        "p_iterations_per_step": stats["p_iterations_per_step"],
        "p_iterations_per_solve": stats["p_iterations_per_solve"],
        "p_solves_per_step": stats["p_solves_per_step"],
        "U_iterations_per_step": stats["U_iterations_per_step"],
        "options": {"ddt": ddt, "z_bc": case["z_bc"], "p_solver": p_solver,
                    "p_tol": p_tol, "u_tol": u_tol, "n_correctors": n_correctors,
                    "n_nonorth": n_nonorth, "U0": U0},
        "workdir": str(wd),
    }


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="icoFoam Taylor-Green reference run")
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--msh", help="existing gmsh mesh (2.2 ASCII preferred)")
    src.add_argument("--n", type=int, default=32, help="build the TG box with N cells/side")
    ap.add_argument("--kind", default="hex", choices=("hex", "prism", "tet"))
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--nu", type=float, default=0.01)
    ap.add_argument("--p-tol", type=float, default=1e-8)
    ap.add_argument("--np", type=int, default=1, dest="n_threads")
    ap.add_argument("--ddt", default="Euler")
    ap.add_argument("--p-solver", default="PCG", choices=("PCG", "GAMG"))
    ap.add_argument("--z-bc", default="auto", choices=("auto", "empty", "cyclic"))
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--json", default=None, help="also write the result here")
    a = ap.parse_args(argv)
    workdir = pathlib.Path(a.workdir or tempfile.mkdtemp(prefix="icofoam_tg_"))
    msh = a.msh
    if msh is None:
        if not __package__:  # run as a file (python benchmarks/openfoam/icofoam.py): the checkout's root importable
            sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
        from benchmarks.openfoam import tg_mesh
        workdir.mkdir(parents=True, exist_ok=True)
        msh = tg_mesh.build(a.n, a.kind, workdir.parent / f"{workdir.name}_mesh")["msh22"]
    r = run_taylor_green(msh, a.dt, a.t_end, a.nu, a.p_tol, a.n_threads, workdir,
                         ddt=a.ddt, p_solver=a.p_solver, z_bc=a.z_bc)
    s = json.dumps(r, indent=2)
    print(s)
    if a.json:
        pathlib.Path(a.json).write_text(s + "\n")


if __name__ == "__main__":
    main()
