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
    "initial_positions",
]

#: Named single initial trajectories accepted by ``init=``.
INITS = ("circle", "kmeans", "kmeans_noga", "kmeans_circles", "hover_tour", "static", "hover")
#: Everything ``init=`` accepts by name: the single starts, the raced portfolio of several
#: (:mod:`uavcvx.portfolio`) and "best" (every single start run to the end, the best kept).
START_CHOICES = INITS + ("portfolio", "best")


def initial_altitude(scenario, trajectory, levels=200):
    """The start altitude [m] of a variable-altitude scenario: the constant altitude that
    maximises ``sum_k log g(h, d_k^2)`` over ``levels`` altitudes in [h_min, h_max], d_k being
    user k's horizontal distance to the nearest point of ``trajectory`` (M, N, 2) [m]. Free space
    gives h_min; the probabilistic-LoS channels an interior altitude."""
    q = np.asarray(trajectory, dtype=float)[..., :2].reshape(-1, 2)
    w = scenario.users
    d2 = np.min(np.sum((w[:, None, :] - q[None, :, :]) ** 2, axis=-1), axis=1)  # (K,)
    h = np.linspace(scenario.h_min, scenario.h_max, levels)
    score = np.sum(np.log(scenario.channel.gain(h[:, None], d2[None, :])), axis=1)
    return float(h[int(np.argmax(score))])


def initial_positions(scenario, init="kmeans", rng=None):
    """:func:`initial_trajectory`, with a variable altitude as 3-D positions (M, N, 3) [m]
    (the altitude of an (M, N, 3) ``init`` array, else :func:`initial_altitude`)."""
    q = initial_trajectory(scenario, init, rng)
    if not scenario.variable_altitude or q.shape[-1] == 3:
        return q
    from ..channel import with_altitude

    return with_altitude(scenario, q, initial_altitude(scenario, q))


def initial_trajectory(scenario, init="kmeans", rng=None):
    """Initial trajectory by name (see :data:`INITS`) or from a user array (M, N, 2) [m]; with a
    variable altitude an (M, N, 3) array of positions (altitude last) is accepted as well."""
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
    if q.shape != want and not (scenario.variable_altitude and q.shape == want[:2] + (3,)):
        raise OptionsError(f"init: trajectory array must have shape {want}"
                           + (" or (M, N, 3)" if scenario.variable_altitude else "") + f", got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise OptionsError("init: trajectory array has non-finite entries")
    return q
