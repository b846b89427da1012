"""The tiny case the unit and study tests run (imported as ``from _cases import tiny_case``:
pytest puts tests/, the folder of tests/conftest.py, on the import path).

A 4 x 4 x 1 box of 1 cm x 1 cm x 2.5 mm (periodic in z, 16 hexahedra), the Taylor-Green vortex
of U = 1 cm/s and L = 1 cm in the default fluid (water), four slip walls, dt = 1 ms: a flow
that runs in milliseconds and decays smoothly, so a test can run, stop, restart and compare it.
"""

from __future__ import annotations

import textwrap

#: one passive bubble (d_b = 100 um) at the box centre, one-way coupling
ONE_BUBBLE = textwrap.dedent(
    """\
    [bubbles]
    enabled = true
    coupling = "one-way"
    [[bubbles.inject]]
    position = [0.005, 0.005, 0.00125]
    diameter = 1e-4
    """
)


def tiny_case(name: str = "tiny", end: float = 0.005, sections: str = "", bubble: bool = False) -> str:
    """The case text: ``[case].name``, ``time.end`` (``end = <repr>`` in the text, so a test may
    replace it), then the extra TOML ``sections`` (dedented) and, with ``bubble``,
    :data:`ONE_BUBBLE` after them."""
    text = textwrap.dedent(
        f"""
        [case]
        name = "{name}"
        [mesh]
        generator = "box"
        params = {{nx = 4, ny = 4, nz = 1, hi = [0.01, 0.01, 0.0025], periodic = "z"}}
        [initial]
        type = "taylor_green"
        params = {{U = 0.01, L = 0.01}}
        [time]
        dt = 1e-3
        end = {end!r}
        [boundary.xmin]
        type = "slip"
        [boundary.xmax]
        type = "slip"
        [boundary.ymin]
        type = "slip"
        [boundary.ymax]
        type = "slip"
        """
    )
    text += textwrap.dedent(sections).lstrip("\n")
    return text + (ONE_BUBBLE if bubble else "")


def gaussian_tiny_case(output: str = "vtk = false", sections: str = "") -> str:
    """A case on the shipped gaussian_box mesh, level tiny (periodic z, four no-slip walls): a
    weak clockwise Gaussian vortex (eq. 16, Gamma_0 = 0.001 m^2/s) for 2 steps of 0.1 s; the
    body of ``[output]`` and extra TOML ``sections`` (dedented) after it."""
    text = textwrap.dedent(
        """\
        [mesh]
        generator = "gaussian_box"
        resolution = "tiny"
        periodic = ["zmin:zmax"]
        [initial]
        type = "gaussian"
        params = { gamma = 0.001, r_c = 0.01145, eta_1 = 1.27, center = [0.0, 0.0], sense = "clockwise" }
        [boundary.xmin]
        type = "wall"
        [boundary.xmax]
        type = "wall"
        [boundary.ymin]
        type = "wall"
        [boundary.ymax]
        type = "wall"
        [time]
        dt = 0.1
        end = 0.2
        """
    )
    return text + textwrap.dedent(sections).lstrip("\n") + "[output]\n" + output + "\n"


def check_png(path, size: tuple[int, int]) -> None:
    """``path`` is a PNG image of ``size`` (height, width) pixels (the figure's figsize x dpi)
    with something drawn in colour (a plotted line or marker, not only axes and text)."""
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(path)
    assert img.shape[:2] == tuple(size), (path, img.shape)
    rgb = img[..., :3]
    assert (rgb.max(-1) - rgb.min(-1) > 0.3).sum() >= 20, f"{path}: nothing drawn in colour"
