"""Experiment: the "relaxed" face velocity (face memory relaxing to a Rhie-Chow offset over a
fixed time tau) on box prisms: TG space and time order, inviscid energy drift, plane
Poiseuille between walls.  python docs/experiments/relaxed_face.py [--tau 0.1 0.3] [--only ...]
(--tau 0: no fixed tau, the strain-time memory of the default; --extra "{'face_tau_strain': 2}")"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from ufvm.flow import FlowSolver  # noqa: E402
from ufvm.flow.verification import l2, observed_orders, run_tg, tg_mesh  # noqa: E402
from ufvm.mesh.generate import box  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))


SCALE_H = False


LAM = None


SKEW = None
T_SPACE = 0.25


EXTRA = {}


def kw(v, tau):
    if v != "relaxed":
        return {"face_interp": v, "skew": SKEW, **EXTRA}
    if not tau:  # --tau 0: no fixed tau (face_tau_cells, in EXTRA)
        return {"face_interp": v, "skew": SKEW, **EXTRA}
    return {"face_interp": v, "skew": SKEW, **EXTRA, "face_tau": tau, "face_lambda": None if LAM is None else LAM * tau}


def space(v, tau, kind="prism"):
    nu, T = 0.05, T_SPACE
    Ns = (12, 24, 48)
    e = [run_tg(tg_mesh(N, kind), nu, 0.1 / N, T, **kw(v, tau * (2 * np.pi / N if SCALE_H else 1.0) if tau else None)) for N in Ns]
    return e, observed_orders([1 / N for N in Ns], e)


def timeo(v, tau, kind="prism"):
    m = tg_mesh(24, kind)
    nu, T = 0.02, 1.0
    ref = run_tg(m, nu, T / 128, T, return_solver=True, **kw(v, tau))[1].u
    e = [l2(run_tg(m, nu, T / n, T, return_solver=True, **kw(v, tau))[1].u, ref, m.cell_volume) for n in (8, 16, 32)]
    ex = [run_tg(m, nu, T / n, T, **kw(v, tau)) for n in (8, 32)]
    return e, observed_orders([1 / 8, 1 / 16, 1 / 32], e), ex


def energy(v, tau, kind="prism"):
    m = tg_mesh(24, kind)
    T = 2.0
    s0 = FlowSolver(m, 1.0, 0.0, {})
    s0.set_initial("taylor_green")
    E0 = s0.kinetic_energy()
    d = []
    for n in (16, 32, 64):
        _, s, _ = run_tg(m, 0.0, T / n, T, return_solver=True, **kw(v, tau))
        d.append(abs(s.kinetic_energy() / E0 - 1))
    return d, observed_orders([1, 0.5, 0.25], d)


def poiseuille(v, tau):
    from test_flow_poiseuille import _steady
    mu, G, H = 1.0, 8.0, 1.0
    errs = []
    for N in (6, 12, 24):
        m = box(N, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind="prism")
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"}, **kw(v, tau))
        s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=H)
        _steady(s, 0.02, 200, (G, 0.0, 0.0))
        y = m.cell_centroid[:, 1]
        ue = G / (2 * mu) * y * (H - y)
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
    return errs, observed_orders([1 / 6, 1 / 12, 1 / 24], errs)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--tau", type=float, nargs="+", default=[0.1])
    ap.add_argument("--only", nargs="+", default=["space", "time", "energy", "poiseuille"])
    ap.add_argument("--variants", nargs="+", default=["relaxed"])
    ap.add_argument("--kind", default="prism")
    ap.add_argument("--lam", type=float, default=None, help="lambda = LAM * tau (default: lambda = tau)")
    ap.add_argument("--T", type=float, default=0.25, help="space: end time")
    ap.add_argument("--extra", default="{}", help="more FlowSolver keywords, a dict literal")
    ap.add_argument("--skew", action="store_true", help="skewness-corrected interpolation")
    ap.add_argument("--scale-h", action="store_true", help="space: tau = TAU * h (U = 1)")
    a = ap.parse_args()
    SCALE_H = a.scale_h
    LAM = a.lam
    SKEW = a.skew or None
    EXTRA = eval(a.extra)
    T_SPACE = a.T
    for v in a.variants:
        for tau in (a.tau if v == "relaxed" else [None]):
            for what in a.only:
                f = {"space": space, "time": timeo, "energy": energy, "poiseuille": poiseuille}[what]
                r = f(v, tau) if what == "poiseuille" else f(v, tau, a.kind)
                print(f"{v} tau={tau} {what} {a.kind}: " + " | ".join(np.array2string(np.asarray(x), precision=3, floatmode="maxprec", formatter={"float_kind": lambda v: f"{v:.3g}"}) for x in r), flush=True)
