"""Lagrangian bubble phase (section II.A): cloud (struct of arrays), forces eqs 4-10, RK
sub-cycling with force averages, cell search and interpolation to bubbles, and the
bubble-only direct integration.

    from ufvm.bubbles import BubbleCloud, advance, CellTracker, MeshFieldSampler
"""

from ufvm.bubbles.cloud import ACTIVE, LOST, REMOVED_OUTLET, STUCK_WALL, BubbleCloud
from ufvm.bubbles.forces import DRAG, FORCE_NAMES, LIFT, BubblePhysics
from ufvm.bubbles.integrate import INTEGRATORS, advance, advance_analytic
from ufvm.bubbles.interp import INTERPOLATION, MeshFieldSampler, interp_gaussian, interp_linear
from ufvm.bubbles.search import WALL_ACTIONS, CellTracker
from ufvm.bubbles.direct import run_direct

__all__ = ["ACTIVE", "LOST", "REMOVED_OUTLET", "STUCK_WALL", "BubbleCloud", "DRAG", "LIFT", "FORCE_NAMES",
           "BubblePhysics", "INTEGRATORS", "advance", "advance_analytic", "INTERPOLATION", "MeshFieldSampler",
           "interp_gaussian", "interp_linear", "WALL_ACTIONS", "CellTracker", "run_direct"]
