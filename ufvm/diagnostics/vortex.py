"""Vortex-tube diagnostics over cell arrays (section IV.A and IV.D of Finn, Shams & Apte 2010).

Every function is pure numpy over the mesh's cell arrays: ``centroid`` (n, 3) cell centroids,
``volume`` (n,) cell volumes, ``omega`` (n,) out-of-plane vorticity (or (n, 3), the
``component`` is taken), ``u`` (n, 3) velocity.  The vortex axis is parallel to z; ``plane``
names the two in-plane axes (default x, y).  Angles are counter-clockwise from +x (the
paper's cylindrical system of section V: "ccw rotation is positive, radially outward is
positive"); the paper's vortex tube is clockwise, so its omega_z and u_theta are negative:
functions that take ``sense`` multiply by it (``sense=-1`` makes the clockwise quantities
positive).

* :func:`vorticity_centroid`   eq. 28 over a window that follows the vortex and excludes walls
* :func:`polar_map`, :func:`radial_profile`, :func:`azimuthal_distribution`   Figs 11-12
* :func:`gaussian_profile_error`, :func:`fit_gaussian_profile`   comparison with eq. 18
* :func:`core_radius`   radius of the maximum azimuthally averaged u_theta (section IV.A)
* :func:`circulation`, :func:`circulation_line`, :func:`gamma0_gaussian`   Gamma of the vortex
* :func:`angular_momentum`   L_vx of eq. 30 (and its Gaussian-vortex integral)
* :func:`peak_vorticity`   omega_p of eq. 29
* :func:`vorticity`   curl u of a flow solver's cell velocity (the LSQ gradient) [1/s]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ETA1 = 1.27  # eq. 16, Table II


def vorticity(solver) -> np.ndarray:
    """(n_cells, 3) curl u [1/s] of ``solver`` (a FlowSolver) from its cell gradient of u."""
    Gu = solver.geom.grad(solver.u, solver.ub)
    return np.stack([Gu[:, 2, 1] - Gu[:, 1, 2], Gu[:, 0, 2] - Gu[:, 2, 0], Gu[:, 1, 0] - Gu[:, 0, 1]], axis=1)


# ----------------------------------------------------------------------------- helpers
def _scalar(field, component=2) -> np.ndarray:
    f = np.asarray(field, dtype=float)
    if f.ndim == 2:
        f = f[:, component]
    return f


def _rel(centroid, centre, plane=(0, 1)):
    x = np.asarray(centroid, dtype=float)
    return x[:, plane[0]] - float(centre[0]), x[:, plane[1]] - float(centre[1])


def polar_coordinates(centroid, centre, plane=(0, 1)):
    """(r, theta) of every cell about ``centre`` in the ``plane``; theta in [0, 2 pi), ccw."""
    dx, dy = _rel(centroid, centre, plane)
    return np.hypot(dx, dy), np.mod(np.arctan2(dy, dx), 2 * np.pi)


def azimuthal_velocity(centroid, u, centre, plane=(0, 1)):
    """(r, u_theta) of every cell, u_theta = e_theta . u (ccw positive); 0 on the axis."""
    dx, dy = _rel(centroid, centre, plane)
    r = np.hypot(dx, dy)
    u = np.asarray(u, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ut = np.where(r > 0, (dx * u[:, plane[1]] - dy * u[:, plane[0]]) / r, 0.0)
    return r, ut


def window_mask(centroid, centre=None, radius=None, walls=(), wall_margin=0.0, bounds=None, plane=(0, 1)):
    """Cells inside the tracking window.

    ``radius``: keep cells within this distance of ``centre`` (in the plane); ``walls``: a
    sequence of (axis, coordinate) planes, cells closer than ``wall_margin`` to any of them are
    dropped (the wall boundary layers); ``bounds``: {axis: (lo, hi)} keeps lo <= x_axis <= hi
    (e.g. {1: (-0.15, -0.02)} for "y above a bound")."""
    x = np.asarray(centroid, dtype=float)
    m = np.ones(x.shape[0], dtype=bool)
    for axis, coord in walls:
        m &= np.abs(x[:, axis] - coord) >= wall_margin
    if bounds:
        for axis, (lo, hi) in bounds.items():
            m &= (x[:, axis] >= lo) & (x[:, axis] <= hi)
    if radius is not None and centre is not None:
        dx, dy = _rel(x, centre, plane)
        m &= dx * dx + dy * dy <= radius * radius
    return m


# ------------------------------------------------------------------------- eq. 28
def vorticity_centroid(centroid, omega, volume=None, seed=None, radius=None, walls=(), wall_margin=0.0,
                       bounds=None, sign=0, n_iter=20, tol=None, plane=(0, 1), component=2):
    """Centre of vorticity, eq. 28: X_c = sum X_i w_i / sum w_i with w_i = omega_i^2 (times the
    cell volume when ``volume`` is given: on a uniform grid, as in the paper, identical).

    The sum runs over a window that follows the vortex: cells within ``radius`` of the current
    estimate, away from ``walls`` (see :func:`window_mask`).  Starting at ``seed`` (default: the
    eligible cell of largest w), the window is re-centred on the new centroid until it moves
    less than ``tol`` (default 1e-6 radius) or ``n_iter`` passes.  ``sign`` = +1/-1 keeps only
    vorticity of that sign (the clockwise tube: -1; the wall layers under it carry the opposite
    sign), 0 keeps all.  ``radius=None`` sums over every eligible cell (eq. 28 literally).
    Returns (X_c, Y_c)."""
    x = np.asarray(centroid, dtype=float)
    om = _scalar(omega, component)
    w = om * om
    if sign:
        w = np.where(sign * om > 0, w, 0.0)
    if volume is not None:
        w = w * np.asarray(volume, dtype=float)
    base = window_mask(x, walls=walls, wall_margin=wall_margin, bounds=bounds, plane=plane)
    if not np.any(base & (w > 0)):
        raise ValueError("vorticity_centroid: no vorticity in the eligible cells (walls/bounds exclude all)")
    if seed is None:
        i = int(np.argmax(np.where(base, w, -1.0)))
        c = np.array([x[i, plane[0]], x[i, plane[1]]])
    else:
        c = np.asarray(seed, dtype=float)[:2].copy()
    if radius is None:
        n_iter = 1
    tol = 1e-6 * (radius if radius is not None else 1.0) if tol is None else tol
    for _ in range(max(1, n_iter)):
        m = base if radius is None else base & window_mask(x, c, radius, plane=plane)
        ws = w[m].sum()
        if ws <= 0:
            raise ValueError(f"vorticity_centroid: window of radius {radius} about {tuple(c)} holds no vorticity")
        new = np.array([(x[m, plane[0]] * w[m]).sum() / ws, (x[m, plane[1]] * w[m]).sum() / ws])
        moved = np.hypot(*(new - c))
        c = new
        if moved < tol:
            break
    return float(c[0]), float(c[1])


# ---------------------------------------------------------------- Figs 11-12 mappings
@dataclass
class PolarMap:
    """Vorticity (or any field) mapped onto (r, theta) bins about the vortex centre.

    ``mean[i, j]`` is the volume-weighted mean of the cells in radial bin i and sector j (nan
    where empty); ``radial`` the azimuthal average (all cells of the annulus); ``azimuthal``
    the radial average over r < r_max in each sector; ``r_mean`` the weighted mean radius of
    the cells of each annulus (use it as the abscissa of ``radial``)."""

    r_edges: np.ndarray
    theta_edges: np.ndarray
    mean: np.ndarray
    count: np.ndarray
    radial: np.ndarray
    r_mean: np.ndarray
    azimuthal: np.ndarray

    @property
    def r_mid(self):
        return 0.5 * (self.r_edges[1:] + self.r_edges[:-1])

    @property
    def theta_mid(self):
        return 0.5 * (self.theta_edges[1:] + self.theta_edges[:-1])


def _binned_mean(idx, n, f, w):
    s = np.bincount(idx, weights=f * w, minlength=n)
    ws = np.bincount(idx, weights=w, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ws > 0, s / np.where(ws > 0, ws, 1.0), np.nan), ws


def polar_map(centroid, field, centre, r_max, n_r=20, n_theta=16, volume=None, plane=(0, 1), component=2,
              mask=None) -> PolarMap:
    """Discrete averaging of every cell within ``r_max`` of ``centre`` onto n_r x n_theta bins
    (Figs 11-12).  ``field`` (n,) or (n, 3) (``component`` taken); ``mask`` restricts cells."""
    f = _scalar(field, component)
    r, th = polar_coordinates(centroid, centre, plane)
    w = np.ones_like(r) if volume is None else np.asarray(volume, dtype=float)
    m = r < r_max
    if mask is not None:
        m &= mask
    r, th, f, w = r[m], th[m], f[m], w[m]
    r_edges = np.linspace(0.0, r_max, n_r + 1)
    t_edges = np.linspace(0.0, 2 * np.pi, n_theta + 1)
    ir = np.minimum((r / r_max * n_r).astype(int), n_r - 1)
    it = np.minimum((th / (2 * np.pi) * n_theta).astype(int), n_theta - 1)
    mean, _ = _binned_mean(ir * n_theta + it, n_r * n_theta, f, w)
    count = np.bincount(ir * n_theta + it, minlength=n_r * n_theta)
    radial, _ = _binned_mean(ir, n_r, f, w)
    r_mean, _ = _binned_mean(ir, n_r, r, w)
    azim, _ = _binned_mean(it, n_theta, f, w)
    return PolarMap(r_edges, t_edges, mean.reshape(n_r, n_theta), count.reshape(n_r, n_theta), radial, r_mean, azim)


def radial_profile(centroid, field, centre, r_max, n_r=20, volume=None, plane=(0, 1), component=2, mask=None):
    """Azimuthally averaged profile: (r_mean of each annulus, mean field) (Fig 11 b, d)."""
    pm = polar_map(centroid, field, centre, r_max, n_r, 1, volume, plane, component, mask)
    return pm.r_mean, pm.radial


def azimuthal_distribution(centroid, field, centre, r_max, n_theta=16, volume=None, plane=(0, 1), component=2,
                           mask=None):
    """Mean field in each of n_theta sectors of the disc r < r_max: (theta_mid, mean) (Fig 11 a, c)."""
    pm = polar_map(centroid, field, centre, r_max, 1, n_theta, volume, plane, component, mask)
    return pm.theta_mid, pm.azimuthal


def gaussian_profile(r, gamma0, rc, eta1=ETA1):
    """Eq. 18: omega(r) = Gamma_0 eta_1 / (pi r_c^2) exp(-eta_1 (r/r_c)^2)."""
    r = np.asarray(r, dtype=float)
    return gamma0 * eta1 / (np.pi * rc * rc) * np.exp(-eta1 * (r / rc) ** 2)


def gaussian_profile_error(r, omega_r, rc, eta1=ETA1, omega_max=None):
    """RMS difference between the normalised radial profile omega(r)/omega_max and the Gaussian
    shape exp(-eta_1 (r/r_c)^2) of eq. 18 (Fig 12b); ``omega_max`` defaults to max |omega_r|.
    nan bins are skipped.  A Gaussian vortex gives ~0 (up to binning); a Rankine core ~0.2."""
    r = np.asarray(r, dtype=float)
    w = np.abs(np.asarray(omega_r, dtype=float))
    ok = np.isfinite(w) & np.isfinite(r)
    om = np.nanmax(w[ok]) if omega_max is None else abs(omega_max)
    d = w[ok] / om - np.exp(-eta1 * (r[ok] / rc) ** 2)
    return float(np.sqrt(np.mean(d * d)))


def fit_gaussian_profile(r, omega_r, eta1=ETA1, rc_guess=None):
    """Least-squares fit of eq. 18 to a radial profile: returns (Gamma_0, r_c, rms residual
    relative to the peak).  The sign of omega is dropped (|omega| is fitted)."""
    from scipy.optimize import curve_fit

    r = np.asarray(r, dtype=float)
    w = np.abs(np.asarray(omega_r, dtype=float))
    ok = np.isfinite(w) & np.isfinite(r)
    r, w = r[ok], w[ok]
    if rc_guess is None:
        half = r[w >= 0.5 * w.max()]
        rc_guess = max(float(half.max()) if half.size else float(r.max()) / 3, 1e-12) * np.sqrt(eta1 / np.log(2))
    g_guess = w.max() * np.pi * rc_guess**2 / eta1
    p, _ = curve_fit(lambda rr, g, c: gaussian_profile(rr, g, c, eta1), r, w, p0=(g_guess, rc_guess))
    res = w - gaussian_profile(r, *p, eta1)
    return float(p[0]), float(abs(p[1])), float(np.sqrt(np.mean(res**2)) / w.max())


# ------------------------------------------------------------- core radius, circulation
def core_radius(centroid, u, centre, r_max, n_bins=40, volume=None, sense=0, plane=(0, 1), mask=None):
    """Radius of the maximum azimuthally averaged |u_theta| (the Gaussian vortex radius r_c,
    "the radius of maximum angular velocity", section IV.A: 1.145 cm in the paper).

    Cells within ``r_max`` are binned into ``n_bins`` annuli (choose the width ~ a cell size);
    the bin of largest mean (sense * u_theta, or |mean u_theta| when sense=0) and its two
    neighbours are fitted with a parabola in (mean r, mean u_theta); its vertex is returned."""
    r, ut = azimuthal_velocity(centroid, u, centre, plane)
    w = np.ones_like(r) if volume is None else np.asarray(volume, dtype=float)
    m = r < r_max
    if mask is not None:
        m &= mask
    r, ut, w = r[m], ut[m], w[m]
    ib = np.minimum((r / r_max * n_bins).astype(int), n_bins - 1)
    um, ws = _binned_mean(ib, n_bins, ut, w)
    rm, _ = _binned_mean(ib, n_bins, r, w)
    ok = ws > 0
    um, rm = um[ok], rm[ok]
    if um.size < 3:
        raise ValueError("core_radius: fewer than 3 populated radial bins")
    prof = sense * um if sense else np.abs(um)
    k = int(np.argmax(prof))
    if k == 0 or k == prof.size - 1:
        return float(rm[k])
    a, b, c = np.polyfit(rm[k - 1:k + 2], prof[k - 1:k + 2], 2)
    if a >= 0:
        return float(rm[k])
    return float(np.clip(-b / (2 * a), rm[k - 1], rm[k + 1]))


def circulation(centroid, omega, volume, centre, radius, thickness, plane=(0, 1), component=2, mask=None):
    """Gamma(R) = integral of omega_z over the disc r < R = sum omega_i V_i / L_z (cells of a
    mesh extruded over the thickness L_z); signed (ccw positive)."""
    om = _scalar(omega, component)
    r, _ = polar_coordinates(centroid, centre, plane)
    m = r < radius
    if mask is not None:
        m &= mask
    return float((om[m] * np.asarray(volume, dtype=float)[m]).sum() / thickness)


def circulation_line(centroid, u, centre, radius, width, volume=None, plane=(0, 1)):
    """Line-integral circulation Gamma(R) = 2 pi <r u_theta>, the (volume-weighted) mean over
    the cells of the annulus |r - R| < width/2 (for an axisymmetric vortex 2 pi r u_theta(r) =
    Gamma(r), so this is the mean of Gamma over the annulus); signed (ccw positive)."""
    r, ut = azimuthal_velocity(centroid, u, centre, plane)
    m = np.abs(r - radius) < 0.5 * width
    if not np.any(m):
        raise ValueError("circulation_line: no cells in the annulus (increase width)")
    w = np.ones_like(r) if volume is None else np.asarray(volume, dtype=float)
    return float(2 * np.pi * (r[m] * ut[m] * w[m]).sum() / w[m].sum())


def gamma0_gaussian(gamma_r, radius, rc, eta1=ETA1):
    """Gamma_0 of a Gaussian vortex (eq. 16) from its circulation within ``radius``:
    Gamma(R) = Gamma_0 (1 - exp(-eta_1 R^2 / r_c^2))."""
    return gamma_r / (-np.expm1(-eta1 * (radius / rc) ** 2))


# ----------------------------------------------------------------------- eq. 30, eq. 29
def angular_momentum(centroid, u, volume, centre, radius, rho=1000.0, sense=1, plane=(0, 1), mask=None):
    """L_vx of eq. 30: sum over the core cells (r_cv < ``radius``) of rho_l u_theta r_cv V_cv,
    r_cv measured from the vorticity centroid; times ``sense`` (-1 gives a positive value for the
    paper's clockwise vortex).  ``rho`` may be a scalar or a per-cell array."""
    r, ut = azimuthal_velocity(centroid, u, centre, plane)
    m = r < radius
    if mask is not None:
        m &= mask
    rho = np.broadcast_to(np.asarray(rho, dtype=float), r.shape)
    return float(sense * (rho[m] * ut[m] * r[m] * np.asarray(volume, dtype=float)[m]).sum())


def angular_momentum_gaussian(gamma0, rc, radius, thickness, rho=1000.0, eta1=ETA1):
    """Analytic eq. 30 for the Gaussian vortex (eq. 16): rho L_z int_0^R u_theta r 2 pi r dr
    = rho L_z Gamma_0 [R^2/2 - r_c^2/(2 eta_1) (1 - exp(-eta_1 R^2/r_c^2))]."""
    return rho * thickness * gamma0 * (0.5 * radius**2 + rc**2 / (2 * eta1) * np.expm1(-eta1 * (radius / rc) ** 2))


def peak_vorticity(centroid, omega, centre, radius, sign=0, plane=(0, 1), component=2, mask=None):
    """omega_p of eq. 29: the largest sign * omega (|omega| when sign=0) within ``radius`` of the
    centre (and ``mask``); returned as a positive magnitude for the vortex's own sign."""
    om = _scalar(omega, component)
    r, _ = polar_coordinates(centroid, centre, plane)
    m = r < radius
    if mask is not None:
        m &= mask
    if not np.any(m):
        raise ValueError("peak_vorticity: no cells within the radius")
    v = sign * om[m] if sign else np.abs(om[m])
    return float(v.max())


@dataclass
class VortexSnapshot:
    """Everything measured on the vortex at one instant (see :func:`measure_vortex`)."""

    t: float
    xc: float
    yc: float
    omega_peak: float
    l_vx: float
    gamma: float
    r_core: float


def measure_vortex(t, centroid, volume, omega, u, seed, window_radius, core_r, thickness, rho=1000.0, sense=-1,
                   walls=(), wall_margin=0.0, bounds=None, n_bins=None, plane=(0, 1), component=2,
                   measure_core=True) -> VortexSnapshot:
    """One time step of vortex tracking: eq-28 centroid in the wall-excluding window (seeded at
    ``seed``, e.g. the previous centre), peak vorticity and circulation within the window, L_vx
    over r < ``core_r`` (eq. 30, paper: r_c = 1.145 cm), and the measured core radius."""
    x = np.asarray(centroid, dtype=float)
    base = window_mask(x, walls=walls, wall_margin=wall_margin, bounds=bounds, plane=plane)
    xc, yc = vorticity_centroid(x, omega, volume, seed, window_radius, walls, wall_margin, bounds, sense, plane=plane,
                                component=component)
    c = (xc, yc)
    wp = peak_vorticity(x, omega, c, window_radius, sense, plane, component, base)
    gam = sense * circulation(x, omega, volume, c, window_radius, thickness, plane, component, base)
    lvx = angular_momentum(x, u, volume, c, core_r, rho, sense, plane, base)
    rcore = np.nan
    if measure_core:
        r_max = min(window_radius, 3 * core_r)
        if n_bins is None:  # annuli about one cell wide (cell size from the in-plane area V/L_z)
            near = base & window_mask(x, c, r_max, plane=plane)
            h = float(np.median(np.sqrt(np.asarray(volume, dtype=float)[near] / thickness)))
            n_bins = int(np.clip(round(r_max / h), 8, 200))
        try:
            rcore = core_radius(x, u, c, r_max, n_bins, volume, sense, plane, base)
        except ValueError:
            pass
    return VortexSnapshot(float(t), xc, yc, wp, lvx, gam, rcore)
