"""Taylor-Green verification matrix of the flow solver (issue #3; not a paper case).

The default solver (``face_interp = "auto"``, every other option at its default) on four
periodic meshes of [0, 2 pi]^2, one cell thick: uniform hex, split-box prisms, Frontal-Delaunay
prisms (meshes/taylor_green_box.py) and tetrahedra, and (``--kinds gdelaunay,gtet``) the
Delaunay prisms and tetrahedra graded by x -> x + 0.25 sin x in x and y (cell size ratio 1.67,
``ufvm.flow.verification.graded``); four tests per mesh, each against an exact solution:

  space     standing viscous TG, nu = 0.05, T = 0.25, dt = 0.1/N (the tests' set-up)
  time      one mesh, nu = 0.02, T = 1, dt = T/8, T/16, T/32 against the dt = T/128 run
  moving    the vortex carried by U0 = (1, 0.5): nu = 0.05, T = 3, CFL 0.25 on 2 pi/N
  inviscid  nu = 0, T = 2, CFL 0.5 on 2 pi/N: velocity error and E(T)/E0 - 1

Run:   python cases/taylor_green/run_convergence.py [--tests space,time,moving,inviscid]
       [--kinds hex,prism,delaunay,tet,gdelaunay,gtet] [--cell-velocity faces --out DIR]
       (about 4 min on one core for the four default kinds)
Writes results/taylor_green/{verification.csv, verification.json, verification.png, README.md}.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: refinement levels per mesh kind (N columns per side; "time" uses the middle one)
LEVELS = {"hex": (8, 16, 32), "prism": (12, 24, 48), "delaunay": (16, 32, 64), "tet": (12, 24, 48),
          "gdelaunay": (16, 32, 64), "gtet": (12, 24, 48)}
LABEL = {"hex": "hex", "prism": "split-box prisms", "delaunay": "Delaunay prisms", "tet": "tetrahedra",
         "gdelaunay": "graded Delaunay prisms", "gtet": "graded tetrahedra"}


def make_mesh(kind, N, tmp):
    from ufvm.flow.verification import tg_delaunay_mesh, tg_graded_delaunay_mesh, tg_graded_tet_mesh, tg_mesh

    if kind == "gdelaunay":
        return tg_graded_delaunay_mesh(N, tmp)
    if kind == "gtet":
        return tg_graded_tet_mesh(N)
    return tg_delaunay_mesh(N, tmp) if kind == "delaunay" else tg_mesh(N, kind)


def run(tests, kinds, kw=None):
    from ufvm.flow import FlowSolver
    from ufvm.flow.verification import l2, observed_orders, run_tg, run_tg_advected

    kw = dict(kw or {})
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds:
            Ns = LEVELS[kind]
            meshes = {N: make_mesh(kind, N, tmp) for N in Ns}
            s_ = FlowSolver(meshes[Ns[0]], 1.0, 0.0, {}, **kw)
            scheme = s_.face_interp if s_.cell_velocity == "a8" else f"{s_.face_interp}/{s_.cell_velocity}"
            for test in tests:
                t0 = time.perf_counter()
                extra = {}
                if test == "space":
                    x = [1 / N for N in Ns]
                    e = [run_tg(meshes[N], 0.05, 0.1 / N, 0.25, **kw) for N in Ns]
                elif test == "time":
                    m = meshes[Ns[1]]
                    ref = run_tg(m, 0.02, 1 / 128, 1.0, return_solver=True, **kw)[1].u
                    x = [1 / 8, 1 / 16, 1 / 32]
                    e = [l2(run_tg(m, 0.02, 1 / n, 1.0, return_solver=True, **kw)[1].u, ref, m.cell_volume) for n in (8, 16, 32)]
                elif test == "moving":
                    x = [1 / N for N in Ns]
                    e = [run_tg_advected(meshes[N], 0.05, 3.0, h=2 * np.pi / N, **kw) for N in Ns]
                elif test == "inviscid":
                    x = [1 / N for N in Ns]
                    e, dE = [], []
                    for N in Ns:
                        n = int(np.ceil(2.0 / (0.5 * 2 * np.pi / N)))
                        err, s, _ = run_tg(meshes[N], 0.0, 2.0 / n, 2.0, return_solver=True, **kw)
                        s0 = FlowSolver(meshes[N], 1.0, 0.0, {}, **kw)
                        s0.set_initial("taylor_green")
                        e.append(err)
                        dE.append(s.kinetic_energy() / s0.kinetic_energy() - 1.0)
                    extra = {"energy_change": dE}
                else:
                    raise SystemExit(f"unknown test {test!r} (space, time, moving, inviscid)")
                o = observed_orders(x, e).tolist()
                row = dict(kind=kind, mesh=LABEL[kind], scheme=scheme, test=test, levels=list(Ns) if test != "time" else [Ns[1]],
                           refinement=x, errors=e, orders=o, seconds=time.perf_counter() - t0, **extra)
                rows.append(row)
                print(f"{LABEL[kind]:17s} {test:8s} ({scheme}): errors " + " ".join(f"{v:.3g}" for v in e)
                      + "  orders " + " ".join(f"{v:.2f}" for v in o)
                      + (("  E/E0-1 " + " ".join(f"{v:.3g}" for v in extra["energy_change"])) if extra else ""), flush=True)
    return rows


def write(rows, out, argv):
    from ufvm.provenance import git_commit

    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit(short=False, root=ROOT)
    cmd = "python cases/taylor_green/run_convergence.py " + " ".join(argv)
    (out / "verification.json").write_text(json.dumps(dict(command=cmd.strip(), git_commit=commit, rows=rows), indent=2))
    with open(out / "verification.csv", "w") as f:
        f.write("mesh,scheme,test,level,refinement,error,order_to_next,energy_change\n")
        for r in rows:
            for i, (x, e) in enumerate(zip(r["refinement"], r["errors"])):
                o = r["orders"][i] if i < len(r["orders"]) else ""
                dE = r.get("energy_change", [""] * 3)[i]
                f.write(f"{r['mesh']},{r['scheme']},{r['test']},{i},{x:.6g},{e:.6g},{o if o == '' else f'{o:.4f}'},{dE if dE == '' else f'{dE:.6g}'}\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    tests = [t for t in ("space", "time", "moving", "inviscid") if any(r["test"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tests), figsize=(4.2 * len(tests), 3.8), squeeze=False)
    for ax, t in zip(axes[0], tests):
        for r in (r for r in rows if r["test"] == t):
            ax.loglog(r["refinement"], r["errors"], "o-", label=f"{r['mesh']} ({r['scheme']})")
        xs = np.array(sorted({x for r in rows if r["test"] == t for x in r["refinement"]}))
        e0 = max(r["errors"][-1] for r in rows if r["test"] == t)
        ax.loglog(xs, e0 * (xs / xs[0]) ** 2, "k--", lw=0.8, label="slope 2")
        ax.loglog(xs, e0 * (xs / xs[0]) ** 1, "k:", lw=0.8, label="slope 1")
        ax.set_xlabel("dt / T" if t == "time" else "1 / N")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_ylabel("L2 velocity error")
        ax.set_title(t)
        ax.legend(fontsize=6)
    fig.suptitle(f"Taylor-Green verification, default solver ({commit[:7]})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "verification.png", dpi=120)
    lines = ["# Taylor-Green verification matrix of the flow solver", "",
             f"Made by `{cmd.strip()}` at commit `{commit[:7]}` (the default solver: "
             "`face_interp = \"auto\"` picks the scheme column).  Set-ups: see the script's docstring.", "",
             "![verification](verification.png)", "",
             "| mesh | scheme | test | errors | observed orders | E(T)/E0 - 1 |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['scheme']} | {r['test']} | " + ", ".join(f"{v:.3g}" for v in r["errors"]) + " | "
                     + ", ".join(f"{v:.2f}" for v in r["orders"]) + " | "
                     + (", ".join(f"{v:.3g}" for v in r["energy_change"]) if "energy_change" in r else "") + " |")
    (out / "README.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", default="space,time,moving,inviscid")
    ap.add_argument("--kinds", default="hex,prism,delaunay,tet")
    ap.add_argument("--cell-velocity", default=None, help="FlowSolver cell_velocity (default: the solver's)")
    ap.add_argument("--out", default=str(ROOT / "results" / "taylor_green"))
    argv = sys.argv[1:] if argv is None else argv
    a = ap.parse_args(argv)
    rows = run(a.tests.split(","), a.kinds.split(","), {} if a.cell_velocity is None else {"cell_velocity": a.cell_velocity})
    write(rows, pathlib.Path(a.out), argv)


if __name__ == "__main__":
    main()
