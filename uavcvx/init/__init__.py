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
    "hover_tour_trajectory", "hover_above_user_trajectory", "START_CHOICES",
]

#: Named single initial trajectories accepted by ``init=``.
INITS = ("circle", "kmeans", "kmeans_noga", "kmeans_circles", "hover_tour", "static", "hover")
#: Everything ``init=`` accepts by name: the single starts, the raced portfolio of several
#: (:mod:`uavcvx.portfolio`) and "best" (every single start run to the end, the best kept).
START_CHOICES = INITS + ("portfolio", "best")


def initial_trajectory(scenario, init="kmeans", rng=None):
    """Initial trajectory by name (see :data:`INITS`) or from a user array (M, N, 2) [m]."""
    if isinstance(init, str):
        if init == "circle":
            return circular_trajectory(scenario, rng)
        if init == "kmeans":
            return kmeans_trajectory(scenario, rng, use_ga=True)
        if init == "kmeans_noga":
            return kmeans_trajectory(scenario, rng, use_ga=False)
        if init == "static":
            return static_trajectory(scenario, rng)
        if init == "hover":
            return hover_trajectory_users(scenario, rng)
        if init == "kmeans_circles":
            return kmeans_circle_trajectory(scenario, rng)
        if init == "hover_tour":
            return hover_tour_trajectory(scenario, rng)
        raise OptionsError(f"init: expected one of {', '.join(INITS)} or an array, got {init!r}")
    try:
        q = np.array(init, dtype=float)
    except (TypeError, ValueError):
        raise OptionsError(f"init: expected a name or an (M, N, 2) array, got {type(init).__name__}") from None
    want = (scenario.n_uavs, scenario.n_slots, 2)
    if q.shape != want:
        raise OptionsError(f"init: trajectory array must have shape {want}, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise OptionsError("init: trajectory array has non-finite entries")
    return q
