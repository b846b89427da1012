"""Relative reaction force of section V (eqs 40-47) and the E-R_rel correlation (Fig 21).

* :func:`reaction_force`        R_r, R_theta, R_net, theta_R of eqs 41-44 for N_b bubbles
                                 settled at (r_s, theta_s) in a Gaussian vortex (eq. 16)
* :func:`vortex_force_total`     eq. 46 (closed form, or by quadrature)
* :func:`vortex_force_band`      eq. 46 with the limits of a band [r_a, r_b]
* :func:`vortex_force_local`     eq. 47: band of width delta at r_s, times r_c/delta
* :func:`vortex_force_band_numeric`  direct integration of eq. 45 (|u x omega|) over the band
* :func:`vortex_force_cells`     the same sum over mesh cells (measured vortices)
* :func:`relative_reaction`      R_rel = R_net / F_vx^local
* :func:`paper_rrel`, :func:`paper_fit`   R_rel for the 12 cases of Table V from the settling
                                 coordinates of Table VI, and the E (Table VII) vs R_rel fit

Eq. 47 as printed is not the band integral of eq. 46: its bracket reads
[sqrt2 erf(sqrt(eta) r/r_c) - erfc(sqrt(2 eta) r/r_c)], whose derivative is proportional to
e^{-eta x^2} + e^{-2 eta x^2} instead of the e^{-eta x^2} - e^{-2 eta x^2} of eq. 46 (x = r/r_c;
-erfc = erf - 1 flips the sign of the second term).  ``variant="consistent"`` (default) is
the band integral of eq. 46 (the printed bracket with -erfc -> +erfc); ``variant="printed"``
is eq. 47 as printed.  Eq. 46 itself is half of the direct integral of |u x omega| over the
annulus (2 pi r dr dz), a constant factor that changes no correlation.  See
docs/decisions.md "Diagnostics: eq. 47" and docs/equations_diagnostics.md.

Run ``python -m ufvm.diagnostics.reaction --paper`` for the paper-table numbers.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from scipy.special import erf

from ufvm.diagnostics.series import fit_line

ETA1 = 1.27  # eq. 16 (Table II)
ETA2 = 0.715  # eq. 17 (Table II)
RC_TUBE = 1.145e-2  # [m] core radius of the vortex tube, section IV.A ("r_c = 1.145 cm")
LZ_TUBE = 0.005  # [m] domain thickness L_z = h_jet/20, Table IV
N_BUBBLES = 8  # bubbles injected, section IV.B
G = 9.81  # [m/s^2]
RHO_L = 1000.0  # [kg/m^3], Table IV
RHO_B = 1.2  # [kg/m^3], air
VARIANTS = ("consistent", "printed")


def gaussian_u_theta(r, gamma0, rc=RC_TUBE, eta1=ETA1):
    """Eq. 16: u_theta = Gamma_0/(2 pi r) (1 - exp(-eta_1 (r/r_c)^2)) (magnitude; 0 at r = 0)."""
    r = np.asarray(r, dtype=float)
    a = eta1 / rc**2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(r > 0, gamma0 / (2 * np.pi) * -np.expm1(-a * r * r) / np.where(r > 0, r, 1.0), 0.0)


def gaussian_omega(r, gamma0, rc=RC_TUBE, eta1=ETA1):
    """Eq. 18 (magnitude)."""
    return gamma0 * eta1 / (np.pi * rc**2) * np.exp(-eta1 * (np.asarray(r, dtype=float) / rc) ** 2)


# -------------------------------------------------------------------- eqs 40-44
@dataclass
class Reaction:
    R_r: float  # eq. 41 [N], radially outward positive
    R_theta: float  # eq. 42 [N], ccw positive
    R_net: float  # eq. 43 [N]
    theta_R: float  # direction of (R_r, R_theta) from the horizontal, ccw [rad] (atan2)
    theta_R_eq44: float  # eq. 44 as printed: theta_s + pi/2 + arctan(R_r / R_theta)


def reaction_force(r_s, theta_s, d_b, gamma0, rc=RC_TUBE, n_b=N_BUBBLES, rho_l=RHO_L, rho_b=RHO_B, g=G,
                   eta1=ETA1) -> Reaction:
    """Total reaction of N_b bubbles of diameter d_b settled at (r_s [m], theta_s [rad]) on the
    liquid, eqs 40-44, u_theta(r_s) from eq. 16 with Gamma_0, r_c.

    R_r = N_b V_b [g (rho_l - rho_b) sin theta_s - rho_l u_theta^2 / r_s]       (41)
    R_theta = N_b V_b g (rho_l - rho_b) cos theta_s                            (42)
    theta_R is computed as theta_s + atan2(R_theta, R_r) (the true direction of the vector);
    eq. 44's theta_s + pi/2 + arctan(R_r/R_theta) is also returned: for R_theta > 0 the two
    differ by 2 arctan(R_r/R_theta) (eq. 44 has the sign of the arctan reversed)."""
    vb = np.pi * d_b**3 / 6.0
    ut = float(gaussian_u_theta(r_s, gamma0, rc, eta1))
    buoy = g * (rho_l - rho_b)
    R_r = n_b * vb * (buoy * np.sin(theta_s) - rho_l * ut * ut / r_s)
    R_t = n_b * vb * buoy * np.cos(theta_s)
    with np.errstate(divide="ignore"):
        eq44 = theta_s + np.pi / 2 + np.arctan(R_r / R_t)
    return Reaction(float(R_r), float(R_t), float(np.hypot(R_r, R_t)), float(theta_s + np.arctan2(R_t, R_r)),
                    float(eq44))


# -------------------------------------------------------------------- eqs 45-47
def _prefactor(gamma0, rc, dz, eta1):
    return dz * gamma0**2 * eta1 / (2 * np.pi * rc**2)  # eq. 46


def _antiderivative(r, rc, eta1, variant):
    """Antiderivative of [e^{-eta x^2} -/+ e^{-2 eta x^2}] dr (x = r/r_c)."""
    x = np.asarray(r, dtype=float) / rc
    s = 1.0 if variant == "printed" else -1.0
    if variant not in VARIANTS:
        raise ValueError(f"unknown eq-47 variant {variant!r} ({', '.join(VARIANTS)})")
    return rc * np.sqrt(np.pi) / (2 * np.sqrt(2 * eta1)) * (np.sqrt(2) * erf(np.sqrt(eta1) * x)
                                                            + s * erf(np.sqrt(2 * eta1) * x))


def vortex_force_band(r_a, r_b, gamma0, rc=RC_TUBE, dz=LZ_TUBE, eta1=ETA1, variant="consistent"):
    """Eq. 46 with limits [r_a, r_b] (closed form).  ``variant="printed"`` integrates the
    printed eq-47 integrand e^{-eta x^2} + e^{-2 eta x^2} instead."""
    return float(_prefactor(gamma0, rc, dz, eta1) * (_antiderivative(r_b, rc, eta1, variant)
                                                     - _antiderivative(r_a, rc, eta1, variant)))


def vortex_force_total(gamma0, rc=RC_TUBE, dz=LZ_TUBE, eta1=ETA1, r_max=None, method="closed"):
    """Eq. 46: F_vx = dz Gamma_0^2 eta_1/(2 pi r_c^2) int_0^{r_max} [e^{-eta x^2} - e^{-2 eta x^2}] dr,
    r_max = r_c as printed; ``method="quad"`` by adaptive quadrature, else closed form."""
    r_max = rc if r_max is None else r_max
    if method == "quad":
        from scipy.integrate import quad

        val, _ = quad(lambda r: np.exp(-eta1 * (r / rc) ** 2) - np.exp(-2 * eta1 * (r / rc) ** 2), 0.0, r_max)
        return float(_prefactor(gamma0, rc, dz, eta1) * val)
    return vortex_force_band(0.0, r_max, gamma0, rc, dz, eta1)


def vortex_force_local(r_s, gamma0, rc=RC_TUBE, dz=LZ_TUBE, delta=None, eta1=ETA1, variant="consistent"):
    """Eq. 47: band of width ``delta`` centred at r_s, times r_c/delta.  ``delta=None`` is the
    limit delta -> 0: dz Gamma_0^2 eta_1/(2 pi r_c) [e^{-eta x_s^2} -/+ e^{-2 eta x_s^2}].
    (a band reaching below r = 0 is cut at 0.)"""
    if delta is None:
        x = np.asarray(r_s, dtype=float) / rc
        s = 1.0 if variant == "printed" else -1.0
        if variant not in VARIANTS:
            raise ValueError(f"unknown eq-47 variant {variant!r} ({', '.join(VARIANTS)})")
        return _prefactor(gamma0, rc, dz, eta1) * rc * (np.exp(-eta1 * x * x) + s * np.exp(-2 * eta1 * x * x))
    lo = max(r_s - 0.5 * delta, 0.0)
    return vortex_force_band(lo, r_s + 0.5 * delta, gamma0, rc, dz, eta1, variant) * rc / delta


def vortex_force_band_numeric(r_a, r_b, gamma0, rc=RC_TUBE, dz=LZ_TUBE, eta1=ETA1, n_r=64, n_theta=64):
    """Direct numerical integration of eq. 45 over the band r_a < r < r_b (full circle, depth dz)
    for the clockwise Gaussian vortex, with u and omega built as Cartesian vectors and the cross
    product taken explicitly (Gauss-Legendre in r, midpoint in theta).
    Returns (integral of |u x omega| dV, |integral of u x omega dV|): the first is twice eq. 46's
    band value; the second (the vector force) vanishes by symmetry for a full band."""
    xg, wg = np.polynomial.legendre.leggauss(n_r)
    r = 0.5 * (r_b - r_a) * xg + 0.5 * (r_b + r_a)
    wr = 0.5 * (r_b - r_a) * wg
    th = (np.arange(n_theta) + 0.5) * 2 * np.pi / n_theta
    R, TH = np.meshgrid(r, th, indexing="ij")
    X, Y = R * np.cos(TH), R * np.sin(TH)
    ut = gaussian_u_theta(R, gamma0, rc, eta1)
    u = np.stack([ut * Y / R, -ut * X / R, np.zeros_like(R)], axis=-1)  # clockwise
    om = np.zeros_like(u)
    om[..., 2] = -gaussian_omega(R, gamma0, rc, eta1)
    c = np.cross(u, om)
    dV = (wr * r)[:, None] * (2 * np.pi / n_theta) * dz
    mag = float((np.linalg.norm(c, axis=-1) * dV).sum())
    vec = float(np.linalg.norm((c * dV[..., None]).sum(axis=(0, 1))))
    return mag, vec


def vortex_force_cells(centroid, volume, u, omega, centre, r_a, r_b, plane=(0, 1)):
    """Sum of |u x omega| V over the cells with r_a <= r < r_b about ``centre`` (eq. 45 on a
    measured field; ``omega`` (n, 3) or (n,) out-of-plane).  Twice eq. 46 for a Gaussian vortex."""
    x = np.asarray(centroid, dtype=float)
    r = np.hypot(x[:, plane[0]] - centre[0], x[:, plane[1]] - centre[1])
    m = (r >= r_a) & (r < r_b)
    uu = np.asarray(u, dtype=float)[m]
    om = np.asarray(omega, dtype=float)
    if om.ndim == 1:
        o3 = np.zeros((om.size, 3))
        o3[:, 2] = om
        om = o3
    c = np.cross(uu, om[m])
    return float((np.linalg.norm(c, axis=1) * np.asarray(volume, dtype=float)[m]).sum())


def relative_reaction(r_s, theta_s, d_b, gamma0, rc=RC_TUBE, dz=LZ_TUBE, delta=None, n_b=N_BUBBLES, rho_l=RHO_L,
                      rho_b=RHO_B, g=G, eta1=ETA1, variant="consistent"):
    """R_rel = R_net / F_vx^local (section V), r_s in metres."""
    R = reaction_force(r_s, theta_s, d_b, gamma0, rc, n_b, rho_l, rho_b, g, eta1)
    return float(R.R_net / vortex_force_local(r_s, gamma0, rc, dz, delta, eta1, variant))


# ------------------------------------------------------------------ paper tables
def paper_rrel(settling="volumetric", variant="consistent", delta=None, rc=RC_TUBE, dz=LZ_TUBE, n_b=N_BUBBLES,
               tables=None, **kw):
    """R_rel for the 12 cases of Table V (d_b, Gamma_0) at the settling coordinates of Table VI
    (``settling="volumetric"`` or ``"oneway"``; r_s/r_c scaled by ``rc``) or at an explicit
    (12, 2) array of (r_s/r_c, theta_s)."""
    from ufvm.data import load_paper_tables

    T = tables or load_paper_tables()
    cases = np.asarray(T["table_V"], dtype=float)
    if isinstance(settling, str):
        key = {"volumetric": "table_VI_volumetric_rs_theta", "oneway": "table_VI_oneway_rs_theta"}[settling]
        st = np.asarray(T[key], dtype=float)
    else:
        st = np.asarray(settling, dtype=float)
    return np.array([relative_reaction(x * rc, th, db * 1e-6, gam, rc, dz, delta, n_b, variant=variant, **kw)
                     for (_, db, gam), (x, th) in zip(cases, st)])


def paper_fit(settling="volumetric", variant="consistent", quantity="E", **kw):
    """Linear fit of Table VII's E (or W) [%] against :func:`paper_rrel`: (slope, intercept, R^2, R_rel)."""
    from ufvm.data import load_paper_tables

    T = load_paper_tables()
    y = np.asarray(T["table_VII_E_percent" if quantity == "E" else "table_VII_W_percent"], dtype=float)
    rr = paper_rrel(settling, variant, tables=T, **kw)
    return (*fit_line(rr, y), rr)


def _report() -> str:
    from ufvm.data import load_paper_tables

    T = load_paper_tables()
    E = np.asarray(T["table_VII_E_percent"])
    W = np.asarray(T["table_VII_W_percent"])
    out = [f"Finn, Shams & Apte (2010) section V from its own tables (r_c = {RC_TUBE * 100:.3f} cm, "
           f"N_b = {N_BUBBLES}, dz = L_z = {LZ_TUBE} m, eta_1 = {ETA1}, delta -> 0)", ""]
    vol = np.asarray(T["table_VI_volumetric_rs_theta"])
    rc_ = paper_rrel("volumetric", "consistent")
    rp_ = paper_rrel("volumetric", "printed")
    out.append("case  d_b[um] Gamma0   r_s/r_c theta_s  R_net[N]   F_loc,cons[N] F_loc,print[N] "
               "R_rel,cons R_rel,print   E[%]   W[%]")
    for i, ((c, db, gam), (x, th)) in enumerate(zip(T["table_V"], vol)):
        R = reaction_force(x * RC_TUBE, th, db * 1e-6, gam)
        fc = vortex_force_local(x * RC_TUBE, gam, variant="consistent")
        fp = vortex_force_local(x * RC_TUBE, gam, variant="printed")
        out.append(f"#{c:<4d}{db:6.0f} {gam:8.4f} {x:7.2f} {th:7.2f}  {R.R_net:9.3e}  {fc:11.3e}  {fp:12.3e}  "
                   f"{rc_[i]:10.4f} {rp_[i]:10.4f} {E[i]:7.2f} {W[i]:6.2f}")
    out += ["", "linear fits  y = a R_rel + b  over the 12 cases:"]
    for st in ("volumetric", "oneway"):
        for var in VARIANTS:
            for q in ("E", "W"):
                a, b, r2, _ = paper_fit(st, var, q)
                out.append(f"  settling {st:10s} eq-47 {var:10s} {q}: a = {a:10.4g}  b = {b:9.4g}  R^2 = {r2:.4f}")
    out += ["", "delta independence (volumetric, case #10, R_rel at delta/r_c = 0.3, 0.1, 0.01, 0.001, ->0):"]
    c10 = T["table_V"][9]
    x10, th10 = vol[9]
    for var in VARIANTS:
        vals = [relative_reaction(x10 * RC_TUBE, th10, c10[1] * 1e-6, c10[2], delta=d * RC_TUBE if d else None,
                                  variant=var) for d in (0.3, 0.1, 0.01, 0.001, None)]
        out.append(f"  {var:10s} " + "  ".join(f"{v:.5g}" for v in vals))
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m ufvm.diagnostics.reaction", description=__doc__.split("\n")[0])
    ap.add_argument("--paper", action="store_true", help="R_rel of the paper's Tables V-VII and the E-R_rel fit")
    args = ap.parse_args(argv)
    if args.paper:
        print(_report())
    else:
        ap.print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
