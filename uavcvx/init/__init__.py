"""Initial trajectories: circle packing ([23]), K-means + GA tours (seed), static deployments."""
from __future__ import annotations

import numpy as np

from ..errors import OptionsError
from .circle import PACKING_RADII, circle_packing, circular_trajectory
from .common import separate
from .kmeans_ga import (ga_tour, hover_above_user_trajectory, hover_tour_trajectory,
                        hover_trajectory_users, kmeans_circle_trajectory, kmeans_clusters,
                        kmeans_trajectory, static_positions, static_trajectory, tour_length)

__all__ = [
    "INITS", "initial_trajectory", "circular_trajectory", "circle_packing", "PACKING_RADII",
    "kmeans_trajectory", "kmeans_clusters", "ga_tour", "tour_length", "static_trajectory",
    "static_positions", "hover_trajectory_users", "separate", "kmeans_circle_trajectory",
    "hover_tour_trajectory", "hover_above_user_trajectory", "START_CHOICES", "initial_altitude",
    "ALTITUDE_LEVELS",
]

#: Named single initial trajectories accepted by ``init=``.
INITS = ("circle", "kmeans", "kmeans_noga", "kmeans_circles", "hover_tour", "static", "hover")
#: Everything ``init=`` accepts by name: the single starts, the raced portfolio of several
#: (:mod:`uavcvx.portfolio`) and "best" (every single start run to the end, the best kept).
START_CHOICES = INITS + ("portfolio", "best")


#: Constant altitudes tried for a start: evenly spaced from h_min to h_max.
ALTITUDE_LEVELS = 8


def initial_altitude(scenario, trajectory, objective="min", levels=ALTITUDE_LEVELS):
    """The start altitude [m] of a variable-altitude scenario for a horizontal start
    ``trajectory`` (M, N, 2) [m]: of ``levels`` constant altitudes evenly spaced in
    [h_min, h_max], the one whose exact objective is best, with the schedule optimised for it
    at full power (the lowest of equals). For one UAV under free space that is h_min."""
    from ..blocks.scheduling import ScheduleBlock
    from ..channel import user_rates, with_altitude

    q = np.asarray(trajectory, dtype=float)[..., :2]
    block = ScheduleBlock(scenario, objective)
    p = np.full(q.shape[:2], scenario.p_max)
    obj = scenario.objective(objective)
    best, best_h = -np.inf, scenario.h_min
    for h in np.linspace(scenario.h_min, scenario.h_max, int(levels)):
        pos = with_altitude(scenario, q, h)
        a, res = block.solve(pos, p)
        if a is None:
            continue
        v = obj.value(user_rates(scenario, pos, p, a))
        if v > best:
            best, best_h = v, float(h)
    return best_h


def initial_trajectory(scenario, init="kmeans", rng=None, deadline=None):
    """Initial trajectory by name (see :data:`INITS`) or from a user array (M, N, 2) [m]; with a
    variable altitude an (M, N, 3) array of positions (altitude last) is accepted as well.

    ``deadline`` (a ``time.perf_counter()`` value, optional) bounds the two searches inside the
    constructions: the GA's generations (``kmeans``, ``hover_tour``) and the numerical circle
    packing's restarts (``circle``, M >= 10); past it they return their best so far. Without
    one, or before it, the start is the same."""
    if isinstance(init, str):
        if init == "circle":
            return circular_trajectory(scenario, rng, deadline)
        if init == "kmeans":
            return kmeans_trajectory(scenario, rng, use_ga=True, deadline=deadline)
        if init == "kmeans_noga":
            return kmeans_trajectory(scenario, rng, use_ga=False)
        if init == "static":
            return static_trajectory(scenario, rng)
        if init == "hover":
            return hover_trajectory_users(scenario, rng)
        if init == "kmeans_circles":
            return kmeans_circle_trajectory(scenario, rng)
        if init == "hover_tour":
            return hover_tour_trajectory(scenario, rng, deadline)
        raise OptionsError(f"init: expected one of {', '.join(INITS)} or an array, got {init!r}")
    try:
        q = np.array(init, dtype=float)
    except (TypeError, ValueError):
        raise OptionsError(f"init: expected a name or an (M, N, 2) array, got {type(init).__name__}") from None
    want = (scenario.n_uavs, scenario.n_slots, 2)
    if q.shape != want and not (scenario.variable_altitude and q.shape == want[:2] + (3,)):
        raise OptionsError(f"init: trajectory array must have shape {want}"
                           + (" or (M, N, 3)" if scenario.variable_altitude else "") + f", got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise OptionsError("init: trajectory array has non-finite entries")
    return q
