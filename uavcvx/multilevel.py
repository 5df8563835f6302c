"""Coarse to fine: solve on fewer, longer slots first, then refine on the scenario's own slots.

``solve(..., coarsen=f)`` (sca and hybrid) first solves :func:`coarse_scenario` (about N / f
slots of f times the length) with the same start (the start portfolio by default), then
interpolates the coarse trajectory and power onto the N slots (:func:`refine`) and runs the BCD
there from that point, with its schedule optimised again. The coarse BCD iterations cost about
1 / f as much (every block grows with the slots), so the climb from the start and the race of
the portfolio's members happen at a fraction of the price; the fine run then mostly polishes.

Why the refined point is feasible for the fine scenario (``Scenario`` fields as in
:class:`uavcvx.scenario.Scenario`; N fine slots, Nc coarse ones, the first and last point of
each path equal):

* speed: a fine slot covers ``(Nc - 1) / (N - 1)`` of a coarse segment's time, so it is at most
  ``v_max T (Nc - 1) / (Nc (N - 1))`` long, which is at most ``v_max T / N`` when Nc <= N; the
  same holds for the climb of a variable altitude;
* separation: on one coarse segment, two UAVs' positions move linearly, so their difference
  ``r`` moves on a segment of length at most ``2 s`` (``s`` the most a UAV moves in a coarse
  slot, climb included); if ``|r| >= d'`` at both ends, ``|r| >= sqrt(d'^2 - s^2)`` all along.
  The coarse scenario asks for ``d' = sqrt(d_min^2 + s^2)`` (times ``1 + COARSE_MARGIN``), so
  every fine slot keeps ``d_min``;
* power: a convex combination of powers in ``[0, p_max]`` stays there; the schedule is
  solved again on the fine slots.

The fine run is a complete BCD run of its own (its history starts at the refined point); the
coarse run is summarised in ``Solution.options["coarse"]``.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["coarse_scenario", "refine", "coarse_slots", "COARSE_MARGIN", "MIN_COARSE_SLOTS"]

#: Relative margin on the coarse scenario's separation ``d'`` (the fine one then holds with
#: room for the round-off of the interpolation).
COARSE_MARGIN = 1e-3

#: Fewest slots a coarse scenario may have; a ``coarsen`` factor that would leave fewer is not
#: applied (the solve runs on the scenario's own slots, and says so in ``options["coarse"]``).
MIN_COARSE_SLOTS = 20


def coarse_slots(scenario, factor):
    """Slots of the coarse scenario for a ``factor``: ``ceil(N / factor)``."""
    return int(math.ceil(scenario.n_slots / float(factor)))


def coarse_scenario(scenario, factor):
    """The scenario on ``ceil(N / factor)`` slots, with the separation raised so that the
    refined trajectory keeps ``d_min`` (module docstring).

    Parameters
    ----------
    scenario : Scenario, N slots
    factor : int >= 2

    Returns
    -------
    Scenario with ``n_slots`` = :func:`coarse_slots` and ``d_min`` = ``sqrt(d_min^2 + s^2)
    (1 + COARSE_MARGIN)`` [m], ``s`` [m] being the most a UAV moves in one coarse slot
    (``v_max T / Nc``, with the climb ``v_climb T / Nc`` added in quadrature for a variable
    altitude); every other field the same. Raises ScenarioError if that separation cannot be
    kept within the users' reach.
    """
    nc = coarse_slots(scenario, factor)
    step = scenario.v_max * scenario.period / nc
    if scenario.variable_altitude:
        step = math.hypot(step, scenario.v_climb * scenario.period / nc)
    d = scenario.d_min
    d_coarse = math.hypot(d, step) * (1.0 + COARSE_MARGIN) if scenario.n_uavs > 1 and d > 0 else d
    return scenario.replace(n_slots=nc, d_min=d_coarse)


def refine(trajectory, power, n_slots):
    """Interpolate a coarse design onto ``n_slots`` slots, linearly in time over the period.

    Parameters
    ----------
    trajectory : array_like (M, Nc, D) [m], D = 2 (horizontal) or 3 (with the altitude)
    power : array_like (M, Nc) [W]
    n_slots : int, N >= Nc

    Returns
    -------
    trajectory : ndarray (M, N, D) [m]
    power : ndarray (M, N) [W]

    The first and last points stay those of the coarse path (so a closed path stays closed);
    fine point ``i`` sits at time ``i / (N - 1)`` of the period, coarse point ``j`` at
    ``j / (Nc - 1)``.
    """
    q = np.asarray(trajectory, dtype=float)
    p = np.asarray(power, dtype=float)
    m, nc = q.shape[:2]
    if nc > n_slots:
        raise ValueError(f"refine: {nc} coarse slots onto {n_slots} fine ones")
    s = np.linspace(0.0, 1.0, nc)
    t = np.linspace(0.0, 1.0, n_slots)
    # fine point i lies on coarse segment j = idx[i] - 1, at fraction w[i] of it
    idx = np.clip(np.searchsorted(s, t, side="right"), 1, nc - 1)
    w = (t - s[idx - 1]) / (s[idx] - s[idx - 1])
    q_f = q[:, idx - 1] * (1.0 - w)[None, :, None] + q[:, idx] * w[None, :, None]
    p_f = p[:, idx - 1] * (1.0 - w)[None, :] + p[:, idx] * w[None, :]
    q_f[:, -1] = q[:, -1]
    p_f[:, -1] = p[:, -1]
    return q_f, np.clip(p_f, 0.0, None)
