"""The graded Taylor-Green studies against the former script's graded rows (issue 15): every
error, observed order and E(T)/E0 - 1 of ``study_graded*.toml`` beside the committed
``--kinds gdelaunay,gtet`` rows of results/taylor_green/cell_velocity_faces/verification.json
(``cases/taylor_green/run_convergence.py --cell-velocity faces`` at a2d7740), with the largest
relative difference per mesh and test.  It runs no flow.

    ufvm study cases/taylor_green/study_graded.toml --set case.solver.cell_velocity=faces
    (and study_graded_time / study_graded_moving / study_graded_inviscid, the same --set)
    python cases/taylor_green/compare_graded.py [--space DIR] [--time DIR] [--moving DIR]
        [--inviscid DIR] [--against verification.json]

DIR: a study's results folder (default results/taylor_green_graded_<test>); the time test is
made from the final states of the time study's runs (its study.runs as summary.json says it
ran), |u(dt) - u(T/128)| for dt = T/8, T/16, T/32, as cases/taylor_green/analysis.py does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ufvm.flow.verification import observed_orders

ROOT = Path(__file__).resolve().parents[2]
TESTS = ("space", "time", "moving", "inviscid")
KINDS = ("graded Delaunay prisms", "graded tetrahedra")


def l2(a, b, vol) -> float:
    d = np.asarray(a) - np.asarray(b)
    return float(np.sqrt(np.sum((d * d).sum(1) * vol) / np.sum(vol)))


def orders(x, e) -> list[float]:
    return observed_orders(x, e).tolist()


def _schemes(res, runs) -> list[str]:
    return sorted({str(res.case(r)["solver"].get("cell_velocity")) for r in runs})


def level_rows(res, test: str) -> list[dict]:
    """Per mesh kind of a space / moving / inviscid study: 1/N, errors, orders (E(T)/E0 - 1)."""
    rows = []
    for mesh in KINDS:
        runs = sorted((r for r in res.runs if r["values"]["param.mesh"] == mesh),
                      key=lambda r: -r["values"]["param.refinement"])
        if not runs:
            continue
        x = [r["values"]["param.refinement"] for r in runs]
        e = [r["metrics"]["error"] for r in runs]
        row = dict(mesh=mesh, test=test, runs=[r["name"] for r in runs], refinement=x, errors=e,
                   orders=orders(x, e), cell_velocity=_schemes(res, runs))
        if test == "inviscid":
            row["energy_change"] = [r["metrics"]["energy_change"] for r in runs]
        rows.append(row)
    return rows


def time_rows(res) -> list[dict]:
    """The time test from the time study's final states (the smallest dt the reference)."""
    from ufvm.case.loader import load_case_mesh
    from ufvm.io import checkpoint

    rows = []
    for mesh in KINDS:
        runs = sorted((p for p in res.plans.values() if p["values"]["param.mesh"] == mesh),
                      key=lambda p: -p["values"]["time.dt"])
        finals = [checkpoint.latest(Path(res.cfg["runs"]) / p["name"] / "final") for p in runs]
        if len(runs) < 2 or any(f is None for f in finals):
            continue
        case = res.case(runs[0])
        m = load_case_mesh(case)
        u = [checkpoint.read(f)[0]["flow"]["u"] for f in finals]
        x = [p["values"]["time.dt"] / float(case["time"]["end"]) for p in runs[:-1]]
        e = [l2(ui, u[-1], m.cell_volume) for ui in u[:-1]]
        rows.append(dict(mesh=mesh, test="time", runs=[p["name"] for p in runs], refinement=x, errors=e,
                         orders=orders(x, e), cell_velocity=_schemes(res, runs)))
    return rows


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b) / np.abs(b))) if a.size else 0.0


def compare(rows: list[dict], former: list[dict]) -> list[dict]:
    """Each row beside the former script's row of the same mesh and test."""
    out = []
    for r in rows:
        f = next((f for f in former if f["mesh"] == r["mesh"] and f["test"] == r["test"]), None)
        if f is None:
            continue
        d = dict(mesh=r["mesh"], test=r["test"], cell_velocity=r["cell_velocity"], errors=r["errors"],
                 orders=r["orders"], former_errors=f["errors"], former_orders=f["orders"],
                 same_refinement=bool(np.allclose(r["refinement"], f["refinement"], rtol=1e-12, atol=0)),
                 rel_error=rel(r["errors"], f["errors"]), rel_order=rel(r["orders"], f["orders"]))
        if "energy_change" in r:
            d.update(energy_change=r["energy_change"], former_energy_change=f["energy_change"],
                     rel_energy_change=rel(r["energy_change"], f["energy_change"]))
        out.append(d)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for t in TESTS:
        ap.add_argument(f"--{t}", default=f"results/taylor_green_graded_{t}", help=f"the {t} study's results folder")
    ap.add_argument("--against", default=str(ROOT / "results/taylor_green/cell_velocity_faces/verification.json"))
    ap.add_argument("--json", default=None, help="write the comparison here")
    a = ap.parse_args(argv)
    from ufvm.study.analysis import load_results

    rows = []
    for t in TESTS:
        res = load_results(getattr(a, t), f"cases/taylor_green/study_graded{'' if t == 'space' else '_' + t}.toml")
        rows += time_rows(res) if t == "time" else level_rows(res, t)
    former = json.loads(Path(a.against).read_text())
    cmp = compare(rows, former["rows"])
    print(f"against {a.against} ({former.get('git_commit', '?')[:7]}: {former.get('command', '?')})")
    for d in cmp:
        print(f"{d['mesh']:22s} {d['test']:8s} cell_velocity {','.join(d['cell_velocity'])}: errors "
              + " ".join(f"{v:.6g}" for v in d["errors"]) + "  orders " + " ".join(f"{v:.4f}" for v in d["orders"])
              + f"  | rel. diff: errors {d['rel_error']:.2g}, orders {d['rel_order']:.2g}"
              + (f", E(T)/E0-1 {d['rel_energy_change']:.2g}" if "rel_energy_change" in d else "")
              + ("" if d["same_refinement"] else "  REFINEMENTS DIFFER"))
    missing = [(k, t) for k in KINDS for t in TESTS if not any(d["mesh"] == k and d["test"] == t for d in cmp)]
    if missing:
        print("not compared (no results): " + ", ".join(f"{k} {t}" for k, t in missing))
    if a.json:
        Path(a.json).write_text(json.dumps(dict(against=a.against, rows=cmp), indent=2) + "\n")


if __name__ == "__main__":
    main()
