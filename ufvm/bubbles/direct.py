"""Bubble-only "direct integration" (section III.B, Figs 6-7): the equations of motion
(eqs 1-10) integrated with the liquid taken from an exact solution at the bubble position,
the paper's reference trajectory for mesh-based runs.

    from ufvm.analytic.flows import RankineVortex
    from ufvm.bubbles.direct import run_direct, rankine_reference_cloud
    flow = RankineVortex()
    traj = run_direct(flow, rankine_reference_cloud(flow), t_end=0.05, dt_b=2e-6, record_every=100)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ufvm import constants as C
from ufvm.analytic.flows import AnalyticFlow, RankineVortex
from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.forces import BubblePhysics
from ufvm.bubbles.integrate import advance, advance_analytic


@dataclass
class Trajectories:
    t: np.ndarray  # (m,) record times
    x: np.ndarray  # (m, n, 3) positions
    u: np.ndarray  # (m, n, 3) velocities
    status: np.ndarray  # (m, n)

    def write_csv(self, path) -> None:
        """One row per record and bubble: t, bubble, x, y, z, u, v, w, status."""
        with open(path, "w") as fh:
            fh.write("t,bubble,x,y,z,u,v,w,status\n")
            for k in range(self.t.size):
                for b in range(self.x.shape[1]):
                    x, u = self.x[k, b], self.u[k, b]
                    fh.write(f"{self.t[k]:.9g},{b},{x[0]:.9g},{x[1]:.9g},{x[2]:.9g},{u[0]:.9g},{u[1]:.9g},"
                             f"{u[2]:.9g},{int(self.status[k, b])}\n")


def run_direct(flow, cloud: BubbleCloud, t_end: float, dt_b: float | None = 2e-6, record_every: int = 100,
               scheme: str = "rk3", physics: BubblePhysics | None = None, t0: float = 0.0,
               cfl: float | None = None, record_dt: float | None = None) -> Trajectories:
    """Integrate ``cloud`` (in place) in ``flow`` from t0 to t_end, recording every
    ``record_every`` sub-steps of size dt_b (or every ``record_dt`` seconds when dt_b is None:
    adaptive steps).  ``flow`` is an AnalyticFlow (integrated inside numba) or any
    ``fields_at(x, t)`` callback."""
    if physics is None:
        physics = BubblePhysics(rho_l=getattr(flow, "rho_l", C.RHO_WATER), mu_l=getattr(flow, "mu_l", C.MU_WATER))
    interval = record_dt if dt_b is None else dt_b * record_every
    if interval is None:
        raise ValueError("adaptive run_direct needs record_dt")
    n_rec = int(np.ceil((t_end - t0) / interval - 1e-9))
    times = [t0]
    xs, us, st = [cloud.x.copy()], [cloud.u.copy()], [cloud.status.copy()]
    kw = {} if cfl is None else {"cfl": cfl}
    for k in range(n_rec):
        ta = t0 + k * interval
        tb = min(t_end, t0 + (k + 1) * interval)
        if isinstance(flow, AnalyticFlow):
            advance_analytic(cloud, flow, ta, tb, dt_b=dt_b, scheme=scheme, physics=physics, **kw)
        else:
            advance(cloud, flow, ta, tb, dt_b=dt_b, scheme=scheme, physics=physics, **kw)
        times.append(tb)
        xs.append(cloud.x.copy())
        us.append(cloud.u.copy())
        st.append(cloud.status.copy())
    return Trajectories(np.array(times), np.array(xs), np.array(us), np.array(st))


def rankine_reference_cloud(flow: RankineVortex | None = None) -> BubbleCloud:
    """The section III.B bubble: d_b = 100 um, rho_b = 1 kg/m^3, released at r_0/r_c = 0.95
    (theta = 0) with the local liquid velocity."""
    flow = flow or RankineVortex()
    x0 = flow.point(C.RANKINE_R0_OVER_RC * flow.rc, 0.0)[None, :]
    u0 = flow.velocity(x0)
    return BubbleCloud.create(x0, u0, d=C.RANKINE_D_B, rho=C.RANKINE_RHO_B)


def physics_from_case(case: dict) -> BubblePhysics:
    """BubblePhysics from a validated case dict ([fluid], [physics], [bubbles])."""
    b = case["bubbles"]
    return BubblePhysics(rho_l=case["fluid"]["rho"], mu_l=case["fluid"]["mu"], g=tuple(case["physics"]["gravity"]),
                         c_am=b["C_AM"], drag=b["drag"], lift=b["lift"], c_l=b["C_L"])


def cloud_from_case(case: dict, flow) -> BubbleCloud:
    """Bubbles of the [[bubbles.inject]] tables released at t = 0 (count copies each,
    ``spread`` a random offset in the x-y plane; velocity "fluid" = the liquid there)."""
    rng = np.random.default_rng(case["bubbles"].get("seed", 0))
    xs, us, ds, rs = [], [], [], []
    for inj in case["bubbles"]["inject"]:
        if inj.get("time", 0.0) > 0.0:
            raise NotImplementedError("run_case releases bubbles at t = 0 only")
        for _ in range(inj["count"]):
            x = np.array(inj["position"], dtype=float)
            if inj["spread"] > 0:
                a, r = rng.uniform(0, 2 * np.pi), inj["spread"] * np.sqrt(rng.uniform())
                x[:2] += r * np.array([np.cos(a), np.sin(a)])
            u = flow(x[None], 0.0)[0][0] if inj["velocity"] == "fluid" else np.asarray(inj["velocity"], float)
            xs.append(x)
            us.append(u)
            ds.append(inj["diameter"])
            rs.append(inj["density"])
    return BubbleCloud.create(np.array(xs), np.array(us), d=np.array(ds), rho=np.array(rs))


def run_case(case: dict, record_dt: float | None = None) -> Trajectories:
    """Bubble-only run of a case with ``flow.mode = "analytic"`` (e.g. cases/gaussian_direct)."""
    from ufvm.analytic.flows import make_flow

    if case["flow"]["mode"] != "analytic":
        raise ValueError("run_case needs flow.mode = \"analytic\"")
    an = case["flow"]["analytic"]
    flow = make_flow(an["name"], an["params"], rho_l=case["fluid"]["rho"], mu_l=case["fluid"]["mu"])
    cloud = cloud_from_case(case, flow)
    b = case["bubbles"]
    dt_b = None if (b["adaptive"] and b["dt"] is None) else b["dt"]
    interval = record_dt or case["time"]["dt"] or case["time"]["end"] / 100
    if dt_b is None:
        return run_direct(flow, cloud, case["time"]["end"], dt_b=None, scheme=b["integrator"],
                          physics=physics_from_case(case), record_dt=interval)
    every = max(1, int(round(interval / dt_b)))
    return run_direct(flow, cloud, case["time"]["end"], dt_b=dt_b, record_every=every, scheme=b["integrator"],
                      physics=physics_from_case(case))


@dataclass
class RestState:
    r: np.ndarray  # (n,) radius reached [m]
    theta: np.ndarray  # (n,) polar angle from +x, counter-clockwise [rad]
    settled: np.ndarray  # (n,) bool: at rest before t_max
    t_settled: np.ndarray  # (n,) time the rest criterion was first met [s] (nan if never)


def integrate_to_rest(flow: AnalyticFlow, d, x0, u0, rho_b: float = C.RHO_AIR, chunk: float = 1.0,
                      t_max: float = 300.0, rest_tol: float = 1e-9, r_escape: float = 6.0) -> RestState:
    """Integrate bubbles of diameters ``d`` from ``x0`` / ``u0`` in the steady vortex ``flow``
    (RK3, adaptive sub-steps) in chunks of ``chunk`` seconds until each is at rest: it moved
    less than ``rest_tol`` r_c over the last chunk and its speed is below ``rest_tol`` u_c.
    Stops at ``t_max`` or once every bubble is at rest or beyond ``r_escape`` r_c: a bubble
    not at rest then has found no settling point (the direct-integration side of the settling
    theory check, cases/gaussian_direct/settling_sweep.py)."""
    c = BubbleCloud.create(np.atleast_2d(x0), np.atleast_2d(u0), d=d, rho=rho_b)
    n = c.n
    u_scale = getattr(flow, "u_c", None) or float(np.abs(flow.velocity(np.atleast_2d(x0))).max()) or 1.0
    settled = np.zeros(n, bool)
    t_at = np.full(n, np.nan)
    t = 0.0
    xprev = c.x.copy()
    while t < t_max and not settled.all():
        advance_analytic(c, flow, t, t + chunk)
        t += chunk
        r, _ = flow.polar(c.x)
        moved = np.linalg.norm(c.x - xprev, axis=1) / flow.rc
        speed = np.linalg.norm(c.u, axis=1) / u_scale
        now = (moved < rest_tol) & (speed < rest_tol) & (c.status == 0) & ~settled
        t_at[now] = t
        settled |= now
        xprev = c.x.copy()
        if np.all(settled | (r > r_escape * flow.rc) | (c.status != 0)):
            break
    r, th = flow.polar(c.x)
    return RestState(r, th, settled, t_at)
