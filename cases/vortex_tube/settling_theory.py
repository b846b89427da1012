"""Settling radius of the force balance (eqs 19-23) in the vortex the precursor actually made,
beside the one-way runs and the paper's Table VI.

Why: the one-way r_s of the study is set by the vortex (its u_theta(r) and omega(r) near the
core) and by the bubble forces.  The theory of ufvm.analytic.settling, applied (a) to the
paper's Gaussian vortex (Gamma_0 of Table V, r_c = 1.145 cm, eqs 16-18) and (b) to the
azimuthally averaged profile of our precursor at injection and of our one-way run at its
last checkpoint, separates the two: if (b) matches our one-way runs, a difference to the
paper comes from the vortex the jet made, not from the bubble model.

    python cases/vortex_tube/settling_theory.py [--runs runs/vortex_tube-full-2d-jet]
    python cases/vortex_tube/settling_theory.py --from-profiles   # the theory again, from the
                                                                  # profiles stored in the JSON

Writes results/vortex_tube/settling_theory.csv and .json (with the commit) and prints a table.
The vortex is translating; in its frame the image-induced velocity cancels the translation
near the core, so the axisymmetric part about the eq-28 centroid (omega averaged in annuli,
u_theta from the enclosed circulation) is the steady vortex the balance needs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from ufvm import study
from ufvm.analytic.flows import GaussianVortex
from ufvm.analytic.settling import NoSettlingPoint, TabulatedVortex, settling_location
from ufvm.provenance import git_commit, git_dirty

DR = 0.5e-3  # [m] annulus width of the measured profile (cells are 1.25 mm)
R_PROFILE = 2.5  # [r_c] profile extent (bubbles settle inside 0.5 r_c)


def measured_profile(cfg, sim, state, centre):
    """(r, |u_theta|, |omega|) about ``centre`` of a checkpoint state loaded into ``sim`` (a
    Simulation of the study's case, built once per strength): omega the azimuthal
    mean in annuli of DR, u_theta(r) = Gamma(r) / (2 pi r) with Gamma(r) = 2 pi int omega r dr
    (the mean of u_theta on a circle is its circulation over 2 pi r, whatever the frame: the
    lab-frame cell velocities would carry the tube's translation into sparse inner annuli)."""
    from ufvm.diagnostics.vortex import radial_profile
    from ufvm.diagnostics.vortex import vorticity as _vorticity

    sim.set_state(state)
    x, V = sim.mesh.cell_centroid, sim.mesh.cell_volume
    om = _vorticity(sim.solver)[:, 2]
    r_max = R_PROFILE * cfg["core_radius"]
    n_r = int(round(r_max / DR))
    r, omm = radial_profile(x, om, centre, r_max, n_r=n_r, volume=V)
    ok = np.isfinite(r) & np.isfinite(omm)
    r, omm = np.r_[0.0, r[ok]], np.r_[omm[ok][0], omm[ok]]
    sgn = np.sign(np.sum(omm[:4]))  # clockwise: omega < 0
    omm = sgn * omm
    gam = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (omm[1:] * r[1:] + omm[:-1] * r[:-1]) * np.diff(r))])
    with np.errstate(invalid="ignore", divide="ignore"):
        ut = np.where(r > 0, gam / (2 * np.pi * np.where(r > 0, r, 1.0)), 0.0)
    return r, ut, omm


def theory_rs(vortex, d_um, bub, fluid, rc):
    try:
        s = settling_location(vortex, d_um * 1e-6, rho_b=study.RHO_B, rho_l=fluid["rho"], mu_l=fluid["mu"],
                              drag=bub["drag"], lift=bub["lift"], c_am=bub["C_AM"], c_l=bub["C_L"],
                              r_max=R_PROFILE * rc * 0.98)
        return s.r_s / rc, s.theta_s
    except NoSettlingPoint:
        return float("nan"), float("nan")


def _from_profiles(a):
    """The theory columns again, from the measured profiles a full run stored in
    settling_theory.json (the study's run folders are not part of a checkout)."""
    cfg = study.load_study(a.study, quick=a.quick or None)
    rc = cfg["core_radius"]
    out = Path(a.out)
    old = json.loads((out / "settling_theory.json").read_text())
    prof = old["profiles"]
    rows = []
    for r0 in old["rows"]:
        C = r0["C"]
        tag = study._ctag(C)
        bub = study.make_case(cfg, C, "one-way", [500])["bubbles"]
        fluid = study.make_case(cfg, C)["fluid"]
        vortices = {"paper_gaussian": GaussianVortex(gamma0=study.GAMMA_PAPER[round(C, 1)], rc=rc)}
        for key, name in (("inject", "measured_inject"), ("end", "measured_end")):
            p = prof.get(f"{tag}_{key}")
            if p is not None:
                vortices[name] = TabulatedVortex(np.array(p["r"]), np.array(p["u_theta"]), np.array(p["omega"]), rc)
        row = dict(r0)
        for name, v in vortices.items():
            row[f"rs_{name}"], row[f"theta_{name}"] = theory_rs(v, r0["d_um"], bub, fluid, rc)
        rows.append(row)
    keys = ["C", "d_um"] + [f"{q}_{n}" for n in ("paper_gaussian", "measured_inject", "measured_end") for q in ("rs", "theta")] \
        + ["case", "rs_paper_one_way", "rs_run_one_way"]
    study._write_csv(out / "settling_theory.csv", keys, [[r.get(k, float("nan")) for k in keys] for r in rows])
    study._write_json(out / "settling_theory.json", {
        "rows": rows, "profiles": prof, "commit": git_commit(), "dirty": git_dirty(untracked=False),
        "runs": old.get("runs"), "profiles_from_commit": old.get("profiles_from_commit", old.get("commit")),
        "command": "python cases/vortex_tube/settling_theory.py --from-profiles"})
    print(f"wrote {out / 'settling_theory.csv'} from the profiles of commit {old.get('commit')}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", default=str(ROOT / "cases/vortex_tube/study.toml"))
    ap.add_argument("--runs", default=None, help="run folders (default: the study's)")
    ap.add_argument("--out", default=str(ROOT / "results/vortex_tube"))
    ap.add_argument("--quick", action="store_true", help="the reduced study (tiny mesh; pipeline check)")
    ap.add_argument("--from-profiles", action="store_true",
                    help="recompute the theory from the profiles stored in OUT/settling_theory.json "
                         "(no run folders needed)")
    a = ap.parse_args(argv)
    if a.from_profiles:
        return _from_profiles(a)
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation

    cfg = study.load_study(a.study, quick=a.quick or None)
    runs = Path(a.runs or cfg["runs"])
    rc = cfg["core_radius"]
    sf = Path(a.out) / "summary.json"
    if not sf.is_file():
        raise SystemExit(f"{sf}: no study summary (run `ufvm study {a.study}` first)")
    summ = json.loads(sf.read_text())  # case numbers, the paper's and our one-way r_s
    rows, prof = [], {}
    for C in cfg["strengths"]:
        tag = study._ctag(C)
        bub = study.make_case(cfg, C, "one-way", [500])["bubbles"]
        fluid = study.make_case(cfg, C)["fluid"]
        vortices = {"paper_gaussian": GaussianVortex(gamma0=study.GAMMA_PAPER[round(C, 1)], rc=rc)}
        pre = runs / f"pre_{tag}"
        if not (pre / "done.json").is_file():
            print(f"{pre}: precursor not finished, skipped", flush=True)
            continue
        sim = Simulation(study.make_case(cfg, C))
        tr = np.genfromtxt(pre / "track.csv", delimiter=",", names=True)
        st, _ = checkpoint.read(checkpoint.latest(pre / "inject"))
        r, ut, om = measured_profile(cfg, sim, st, (tr["xc"][-1], tr["yc"][-1]))
        vortices["measured_inject"] = TabulatedVortex(r, ut, om, rc)
        prof[f"{tag}_inject"] = {"r": r, "u_theta": ut, "omega": om, "t": float(st["t"]) if "t" in st else None}
        one = runs / f"{tag}_one-way"
        last = checkpoint.latest(one / "checkpoints") if (one / "checkpoints").is_dir() else None
        if last is not None:
            st1, _ = checkpoint.read(last)
            tr1 = np.genfromtxt(one / "track.csv", delimiter=",", names=True) if (one / "track.csv").is_file() else None
            cen = (tr1["xc"][-1], tr1["yc"][-1]) if tr1 is not None else None
            if cen is not None:
                r1, ut1, om1 = measured_profile(cfg, sim, st1, cen)
                vortices["measured_end"] = TabulatedVortex(r1, ut1, om1, rc)
                prof[f"{tag}_end"] = {"r": r1, "u_theta": ut1, "omega": om1, "X_over_hjet": float(cen[0] / study.H_JET)}
        for d in cfg["diameters_um"]:
            row = {"C": C, "d_um": d}
            for name, v in vortices.items():
                rs, th = theory_rs(v, d, bub, fluid, rc)
                row[f"rs_{name}"], row[f"theta_{name}"] = rs, th
            mine = next((c for c in summ.get("cases", []) if c["C"] == C and int(c["d_um"]) == int(d)), {})
            row["case"] = mine.get("case", "")
            row["rs_paper_one_way"] = mine.get("paper_rs_oneway", float("nan"))
            row["rs_run_one_way"] = mine.get("rs_one-way") if mine.get("rs_one-way") is not None else float("nan")
            rows.append(row)
    keys = list(rows[0].keys())
    out = Path(a.out)
    study._write_csv(out / "settling_theory.csv", keys, [[r.get(k, float("nan")) for k in keys] for r in rows])
    study._write_json(out / "settling_theory.json", {"rows": rows, "profiles": prof, "commit": git_commit(),
                                                     "dirty": git_dirty(untracked=False), "runs": str(runs),
                                                     "command": "python cases/vortex_tube/settling_theory.py"})
    print("| case | C | d_b | theory, paper vortex | paper one-way | theory, ours at injection | theory, ours at end | our one-way run |")
    print("|---|---|---|---|---|---|---|---|")
    f = lambda v, n=3: "" if v is None or not np.isfinite(v) else f"{v:.{n}f}"  # noqa: E731
    for r in rows:
        print(f"| {r['case']} | {r['C']} | {r['d_um']} | {f(r['rs_paper_gaussian'])} | {f(r['rs_paper_one_way'], 2)} | "
              f"{f(r['rs_measured_inject'])} | {f(r.get('rs_measured_end'))} | {f(r['rs_run_one_way'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
