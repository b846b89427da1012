"""Reaction force of section V: eqs 40-44, the vortex force eqs 45-47 (checked against direct
integration of u x omega), R_rel's independence of delta, the E-R_rel fit, paper tables."""

import numpy as np
import pytest

from ufvm.diagnostics import reaction as R

RC = R.RC_TUBE
ETA = R.ETA1


def test_eq46_closed_form_matches_quadrature():
    for gam in (0.0159, 0.0207, 0.0254):
        for rmax in (0.3 * RC, RC, 2.5 * RC):
            a = R.vortex_force_total(gam, r_max=rmax)
            b = R.vortex_force_total(gam, r_max=rmax, method="quad")
            assert a > 0 and np.isclose(a, b, rtol=1e-10)


@pytest.mark.parametrize("xs", [0.11, 0.3, 0.46, 1.0, 1.8])
def test_eq47_against_direct_integration_of_u_cross_omega(xs):
    gam, dz = 0.0207, R.LZ_TUBE
    rs, delta = xs * RC, 0.02 * RC
    mag, vec = R.vortex_force_band_numeric(rs - delta / 2, rs + delta / 2, gam, dz=dz, n_r=16, n_theta=32)
    # the vector force of a full axisymmetric band vanishes; eq. 46 integrates the magnitude
    assert vec < 1e-10 * mag
    # eq. 46 over the band is half of the direct integral of |u x omega| dV (2 pi r dr dz)
    band46 = R.vortex_force_band(rs - delta / 2, rs + delta / 2, gam, dz=dz)
    assert np.isclose(mag, 2 * band46, rtol=1e-9)
    # eq. 47 (consistent form) = eq. 46 over the band times r_c/delta
    f47 = R.vortex_force_local(rs, gam, dz=dz, delta=delta)
    assert np.isclose(f47, band46 * RC / delta, rtol=1e-12)
    assert np.isclose(f47 * delta / RC, mag / 2, rtol=1e-9)
    # eq. 47 as printed is NOT the band integral of eq. 46 (its second term has the wrong sign)
    f47p = R.vortex_force_local(rs, gam, dz=dz, delta=delta, variant="printed")
    x = xs
    ratio_expected = (np.exp(-ETA * x * x) + np.exp(-2 * ETA * x * x)) / (np.exp(-ETA * x * x) - np.exp(-2 * ETA * x * x))
    assert np.isclose(f47p / f47, ratio_expected, rtol=5e-3)  # (band average vs point value)
    if xs < 1:
        assert f47p / f47 > 1.5


def test_eq47_printed_bracket_reproduced_literally():
    from scipy.special import erf, erfc

    gam, dz, rs, d = 0.0159, 0.005, 0.26 * RC, 0.05 * RC
    pre = dz * np.sqrt(2 * ETA) * gam**2 / (8 * np.sqrt(np.pi) * RC)
    br = lambda r: np.sqrt(2) * erf(np.sqrt(ETA) * r / RC) - erfc(np.sqrt(2 * ETA) * r / RC)  # noqa: E731
    printed = pre * (br(rs + d / 2) - br(rs - d / 2)) * RC / d
    assert np.isclose(R.vortex_force_local(rs, gam, dz=dz, delta=d, variant="printed"), printed, rtol=1e-12)
    brc = lambda r: np.sqrt(2) * erf(np.sqrt(ETA) * r / RC) + erfc(np.sqrt(2 * ETA) * r / RC)  # noqa: E731
    fixed = pre * (brc(rs + d / 2) - brc(rs - d / 2)) * RC / d
    assert np.isclose(R.vortex_force_local(rs, gam, dz=dz, delta=d), fixed, rtol=1e-12)
    with pytest.raises(ValueError):
        R.vortex_force_local(rs, gam, delta=d, variant="nope")


def test_vortex_force_on_mesh_cells():
    from ufvm.mesh.generate import box

    L, n = 3.0 * RC, 120
    m = box(n, n, 1, (-L, -L, 0), (L, L, 0.005), periodic="z")
    x = m.cell_centroid
    gam = 0.0159
    r = np.hypot(x[:, 0], x[:, 1])
    ut = R.gaussian_u_theta(r, gam)
    u = np.stack([ut * x[:, 1] / np.where(r > 0, r, 1), -ut * x[:, 0] / np.where(r > 0, r, 1), 0 * r], axis=1)
    om = -R.gaussian_omega(r, gam)
    f = R.vortex_force_cells(x, m.cell_volume, u, om, (0.0, 0.0), 0.2 * RC, 1.2 * RC)
    assert np.isclose(f, 2 * R.vortex_force_band(0.2 * RC, 1.2 * RC, gam), rtol=0.02)


def test_reaction_components_against_cartesian_vectors():
    d_b, gam, n_b = 900e-6, 0.0159, 8
    vb = np.pi * d_b**3 / 6
    for xs, th in ((0.36, 0.12), (0.2, 0.9), (1.5, 1.3)):
        rs = xs * RC
        Rf = R.reaction_force(rs, th, d_b, gam, n_b=n_b)
        er = np.array([np.cos(th), np.sin(th)])
        et = np.array([-np.sin(th), np.cos(th)])
        ut = R.gaussian_u_theta(rs, gam)
        vec = n_b * vb * (np.array([0.0, R.G * (R.RHO_L - R.RHO_B)]) - R.RHO_L * ut**2 / rs * er)  # eq. 40
        assert np.isclose(Rf.R_r, vec @ er, rtol=1e-12) and np.isclose(Rf.R_theta, vec @ et, rtol=1e-12)
        assert np.isclose(Rf.R_net, np.linalg.norm(vec), rtol=1e-12)
        assert np.isclose(np.mod(Rf.theta_R, 2 * np.pi), np.mod(np.arctan2(vec[1], vec[0]), 2 * np.pi))
        # eq. 44 as printed mirrors the arctan: differs from the true angle by 2 arctan(R_r/R_theta)
        assert np.isclose(Rf.theta_R_eq44 - Rf.theta_R, 2 * np.arctan(Rf.R_r / Rf.R_theta))
    # no buoyancy: only the (inward) dynamic-pressure term remains
    Rf = R.reaction_force(0.3 * RC, 0.4, d_b, gam, rho_b=R.RHO_L)
    ut = R.gaussian_u_theta(0.3 * RC, gam)
    assert Rf.R_theta == 0 and np.isclose(Rf.R_r, -8 * vb * R.RHO_L * ut**2 / (0.3 * RC))


def test_rrel_independent_of_delta():
    for xs, th, db, gam in ((0.46, 0.11, 1100e-6, 0.0159), (0.08, 0.32, 500e-6, 0.0254)):
        for var in R.VARIANTS:
            ref = R.relative_reaction(xs * RC, th, db, gam, variant=var)  # the delta -> 0 limit
            err = [abs(R.relative_reaction(xs * RC, th, db, gam, delta=d * RC, variant=var) / ref - 1)
                   for d in (0.01, 0.003)]
            assert err[0] < 2e-3 and err[1] < 0.15 * err[0] + 1e-12  # second order in delta
            # but a band comparable to r_c is not
            assert abs(R.relative_reaction(xs * RC, th, db, gam, delta=0.8 * RC, variant=var) / ref - 1) > 1e-3


def test_linear_fit_recovers_slope_and_r2_of_synthetic_E_vs_Rrel():
    rr = np.linspace(0.05, 1.8, 12)
    E_exact = 80.0 * rr - 4.0
    sl, ic, r2 = R.fit_line(rr, E_exact)
    assert np.isclose(sl, 80.0) and np.isclose(ic, -4.0) and np.isclose(r2, 1.0)
    rng = np.random.default_rng(2)
    e = rng.standard_normal(12)
    A = np.stack([np.ones(12), rr], axis=1)
    e -= A @ np.linalg.lstsq(A, e, rcond=None)[0]
    e *= 10.0 / np.linalg.norm(e)
    sl, ic, r2 = R.fit_line(rr, E_exact + e)
    sst = ((E_exact - E_exact.mean()) ** 2).sum() + 100.0
    assert np.isclose(sl, 80.0) and np.isclose(ic, -4.0) and np.isclose(r2, 1 - 100.0 / sst)


def test_paper_tables_rrel_and_fig21_fit():
    from ufvm.data import load_paper_tables

    T = load_paper_tables()
    assert len(T["table_V"]) == 12 and "Finn" in T["citation"]
    rr_c = R.paper_rrel("volumetric", "consistent")
    rr_p = R.paper_rrel("volumetric", "printed")
    assert rr_c.shape == (12,) and np.all(rr_c > 0) and np.all(rr_p > 0)
    # explicit settling coordinates give the same numbers
    assert np.allclose(R.paper_rrel(np.asarray(T["table_VI_volumetric_rs_theta"]), "printed"), rr_p)
    # Fig 21's linear E-R_rel relation is reproduced from the tables only with eq. 47 as printed
    a, b, r2p, _ = R.paper_fit("volumetric", "printed")
    _, _, r2c, _ = R.paper_fit("volumetric", "consistent")
    assert r2p > 0.98 and r2c < 0.6
    assert 70 < a < 95  # E [%] per unit R_rel with N_b = 8, dz = L_z = 5 mm


def test_cli_paper(capsys):
    assert R.main(["--paper"]) == 0
    out = capsys.readouterr().out
    assert "R^2" in out and "#12" in out
