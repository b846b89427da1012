"""Settling radius of the force balance (eqs 19-23) in the vortex the precursor actually made,
beside the one-way runs and the paper's Table VI.

Why: the one-way r_s of the study is set by the vortex (its u_theta(r) and omega(r) near the
core) and by the bubble forces.  The theory of ufvm.analytic.settling, applied (a) to the
paper's Gaussian vortex (Gamma_0 of Table V, r_c = 1.145 cm, eqs 16-18) and (b) to the
azimuthally averaged profile of our precursor at injection and of our one-way run at its
last checkpoint, separates the two: if (b) matches our one-way runs, a difference to the
paper comes from the vortex the jet made, not from the bubble model.

    python cases/vortex_tube/settling_theory.py [--runs runs/vortex_tube]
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

from ufvm.analytic.flows import GaussianVortex
from ufvm.analytic.settling import NoSettlingPoint, TabulatedVortex, settling_location
from ufvm.provenance import git_commit, git_dirty
from ufvm.study import sweep
from ufvm.study.metrics_vortex_tube import H_JET, RC_PAPER, write_csv

GAMMA_PAPER = {1.0: 0.0159, 1.3: 0.0207, 1.6: 0.0254}


def centre_at(track, t: float) -> tuple[float, float]:
    """The vortex centre (xc, yc) of a ``track.csv`` table at time ``t``, linear between the two
    rows about it; a ``t`` outside the track is an error (a checkpoint the track does not cover)."""
    tt = np.asarray(track["t"], dtype=float)
    if not (tt[0] - 1e-12 <= t <= tt[-1] + 1e-12):
        raise ValueError(f"t = {t} outside the track ({tt[0]} .. {tt[-1]})")
    return float(np.interp(t, tt, track["xc"])), float(np.interp(t, tt, track["yc"]))


def _ctag(C: float) -> str:
    return f"C{C:.1f}"


class Study:
    """The study file's strengths (C from the run labels), sizes and run cases."""

    def __init__(self, path, quick=None):
        self.cfg = sweep.load_study(path, quick=quick)
        self.runs = {r["name"]: r for r in sweep.plan(self.cfg)}
        ax = next(x for x in self.cfg["sweep"] if x["name"] == "strength")
        self.strengths = [float(lab[1:]) for lab in ax["labels"]]
        one = self.case(self.strengths[0], "one-way")
        self.diameters_um = [int(round(i["diameter"] * 1e6)) for i in one["bubbles"]["inject"]]
        self.rho_b = one["bubbles"]["inject"][0]["density"]

    def case(self, C, run="pre"):
        """The case of the precursor (run = "pre") or of the run "<C>_<run>" of strength C."""
        return sweep.make_case(self.cfg, self.runs[f"pre_{_ctag(C)}" if run == "pre" else f"{_ctag(C)}_{run}"])


def _write_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=1, sort_keys=True, default=lambda v: np.asarray(v).tolist()) + "\n")


def _cases(out: Path) -> list:
    """Our Table VI rows: analysis.py's tables.json, or the former engine's summary.json."""
    for f in (out / "tables.json", out / "summary.json"):
        if f.is_file():
            c = json.loads(f.read_text()).get("cases")
            if c is not None:
                return c
    raise SystemExit(f"{out}: no tables.json / summary.json with the cases (run the study first)")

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
    r_max = R_PROFILE * RC_PAPER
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


def theory_rs(vortex, d_um, bub, fluid, rc, rho_b=1.2):
    try:
        s = settling_location(vortex, d_um * 1e-6, rho_b=rho_b, rho_l=fluid["rho"], mu_l=fluid["mu"],
                              drag=bub["drag"], lift=bub["lift"], c_am=bub["C_AM"], c_l=bub["C_L"],
                              r_max=R_PROFILE * rc * 0.98)
        return s.r_s / rc, s.theta_s
    except NoSettlingPoint:
        return float("nan"), float("nan")


def _from_profiles(a):
    """The theory columns again, from the measured profiles a full run stored in
    settling_theory.json (the study's run folders are not part of a checkout)."""
    S = Study(a.study, quick=a.quick or None)
    rc = RC_PAPER
    out = Path(a.out)
    old = json.loads((out / "settling_theory.json").read_text())
    prof = old["profiles"]
    rows = []
    for r0 in old["rows"]:
        C = r0["C"]
        tag = _ctag(C)
        bub = S.case(C, "one-way")["bubbles"]
        fluid = S.case(C)["fluid"]
        vortices = {"paper_gaussian": GaussianVortex(gamma0=GAMMA_PAPER[round(C, 1)], rc=rc)}
        for key, name in (("inject", "measured_inject"), ("end", "measured_end")):
            p = prof.get(f"{tag}_{key}")
            if p is not None:
                vortices[name] = TabulatedVortex(np.array(p["r"]), np.array(p["u_theta"]), np.array(p["omega"]), rc)
        row = dict(r0)
        for name, v in vortices.items():
            row[f"rs_{name}"], row[f"theta_{name}"] = theory_rs(v, r0["d_um"], bub, fluid, rc, S.rho_b)
        rows.append(row)
    keys = ["C", "d_um"] + [f"{q}_{n}" for n in ("paper_gaussian", "measured_inject", "measured_end") for q in ("rs", "theta")] \
        + ["case", "rs_paper_one_way", "rs_run_one_way"]
    write_csv(out / "settling_theory.csv", keys, [[r.get(k, float("nan")) for k in keys] for r in rows])
    _write_json(out / "settling_theory.json", {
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

    S = Study(a.study, quick=a.quick or None)
    runs = Path(a.runs or S.cfg["runs"])
    rc = RC_PAPER
    cases = _cases(Path(a.out))  # case numbers, the paper's and our one-way r_s
    rows, prof = [], {}
    for C in S.strengths:
        tag = _ctag(C)
        bub = S.case(C, "one-way")["bubbles"]
        fluid = S.case(C)["fluid"]
        vortices = {"paper_gaussian": GaussianVortex(gamma0=GAMMA_PAPER[round(C, 1)], rc=rc)}
        pre = runs / f"pre_{tag}"
        if not (pre / "done.json").is_file():
            print(f"{pre}: precursor not finished, skipped", flush=True)
            continue
        sim = Simulation(S.case(C))
        tr = np.genfromtxt(pre / "track.csv", delimiter=",", names=True)
        # the precursor's final state (final/; inject/ in the former engine's run folders)
        st, _ = checkpoint.read(checkpoint.latest(pre / ("final" if (pre / "final").is_dir() else "inject")))
        r, ut, om = measured_profile(S.cfg, sim, st, (tr["xc"][-1], tr["yc"][-1]))
        vortices["measured_inject"] = TabulatedVortex(r, ut, om, rc)
        prof[f"{tag}_inject"] = {"r": r, "u_theta": ut, "omega": om, "t": float(st["t"]) if "t" in st else None}
        one = runs / f"{tag}_one-way"
        last = checkpoint.latest(one / "checkpoints") if (one / "checkpoints").is_dir() else None
        if last is not None:
            st1, _ = checkpoint.read(last)
            tr1 = np.genfromtxt(one / "track.csv", delimiter=",", names=True) if (one / "track.csv").is_file() else None
            # the centre at the checkpoint's time, not the track's last row (the track runs on
            # past the newest periodic checkpoint: 6 mm at C = 1.0)
            cen = centre_at(tr1, float(st1["t"])) if tr1 is not None and "t" in st1 else None
            if cen is not None:
                r1, ut1, om1 = measured_profile(S.cfg, sim, st1, cen)
                vortices["measured_end"] = TabulatedVortex(r1, ut1, om1, rc)
                prof[f"{tag}_end"] = {"r": r1, "u_theta": ut1, "omega": om1, "X_over_hjet": float(cen[0] / H_JET)}
        for d in S.diameters_um:
            row = {"C": C, "d_um": d}
            for name, v in vortices.items():
                rs, th = theory_rs(v, d, bub, fluid, rc, S.rho_b)
                row[f"rs_{name}"], row[f"theta_{name}"] = rs, th
            mine = next((c for c in cases if c["C"] == C and int(c["d_um"]) == int(d)), {})
            row["case"] = mine.get("case", "")
            row["rs_paper_one_way"] = mine.get("paper_rs_oneway", float("nan"))
            row["rs_run_one_way"] = mine.get("rs_one-way") if mine.get("rs_one-way") is not None else float("nan")
            rows.append(row)
    keys = list(rows[0].keys())
    out = Path(a.out)
    write_csv(out / "settling_theory.csv", keys, [[r.get(k, float("nan")) for k in keys] for r in rows])
    _write_json(out / "settling_theory.json", {"rows": rows, "profiles": prof, "commit": git_commit(),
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
