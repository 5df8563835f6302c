"""Independent feasibility check of a design, computed from the arrays alone.

Nothing here is shared with the solvers: distances, steps and sums are recomputed directly.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["CheckReport", "check", "TOLERANCE"]

#: Relative tolerance of every check (relative to S_max, d_min, p_max, or 1 for the schedule).
TOLERANCE = 1e-6


@dataclass
class CheckReport:
    """Largest violation of each constraint (0 when satisfied) and the overall ``ok`` flag.

    Units: periodicity, speed, collision, altitude and climb in metres, power in watts,
    schedule dimensionless. With a variable altitude, periodicity covers the altitude too and
    the separation is measured in 3-D, ``||(q_m, h_m) - (q_j, h_j)|| >= d_min``.
    """

    ok: bool
    shapes_ok: bool
    finite: bool
    periodicity: float
    speed: float
    collision: float
    power_min: float
    power_max: float
    schedule_min: float
    schedule_max: float
    uav_sum: float
    user_sum: float
    message: str = ""
    altitude: float = 0.0
    climb: float = 0.0

    def to_dict(self):
        return asdict(self)

    def __str__(self):
        if self.ok:
            return "feasible"
        return "INFEASIBLE: " + self.message


def check(scenario, solution=None, *, trajectory=None, power=None, schedule=None, tol=TOLERANCE):
    """Check a solution (or explicit arrays) against every constraint of the scenario.

    Parameters
    ----------
    scenario : Scenario
    solution : Solution, optional; otherwise pass ``trajectory`` (M, N, 2) [m] (or, with a
        variable altitude, positions (M, N, 3) [m], the altitude last), ``power`` (M, N) [W] and
        ``schedule`` (M, K, N).
    tol : float, relative tolerance.

    Returns
    -------
    CheckReport
    """
    if solution is not None:
        trajectory, power, schedule = solution.positions, solution.power, solution.schedule
    m, k, n = scenario.n_uavs, scenario.n_users, scenario.n_slots
    dim = 3 if scenario.variable_altitude else 2
    pos = np.asarray(trajectory, dtype=float)
    p = np.asarray(power, dtype=float)
    a = np.asarray(schedule, dtype=float)
    shapes_ok = pos.shape == (m, n, dim) and p.shape == (m, n) and a.shape == (m, k, n)
    if not shapes_ok:
        msg = (f"shapes: trajectory {pos.shape} (want {(m, n, dim)}), power {p.shape} (want {(m, n)}), "
               f"schedule {a.shape} (want {(m, k, n)})")
        nan = float("nan")
        return CheckReport(False, False, False, nan, nan, nan, nan, nan, nan, nan, nan, nan, msg)
    finite = bool(np.all(np.isfinite(pos)) and np.all(np.isfinite(p)) and np.all(np.isfinite(a)))
    q = pos[..., :2]
    periodic = float(np.max(np.sqrt(np.sum((pos[:, 0] - pos[:, -1]) ** 2, axis=-1)))) if finite else np.inf
    steps = np.sqrt(np.sum((q[:, 1:] - q[:, :-1]) ** 2, axis=-1))
    speed = max(float(np.max(steps)) - scenario.max_step, 0.0) if finite else np.inf
    collision = 0.0
    if m > 1 and scenario.d_min > 0:
        closest = np.inf
        for i in range(m):
            for j in range(i + 1, m):
                closest = min(closest, float(np.min(np.sqrt(np.sum((pos[i] - pos[j]) ** 2, axis=-1)))))
        collision = max(scenario.d_min - closest, 0.0) if finite else np.inf
    alt = climb = 0.0
    if dim == 3:
        h = pos[..., 2]
        alt = max(scenario.h_min - float(np.min(h)), float(np.max(h)) - scenario.h_max, 0.0) if finite else np.inf
        climb = max(float(np.max(np.abs(np.diff(h, axis=1)))) - scenario.max_climb, 0.0) if finite else np.inf
    pmin = max(-float(np.min(p)), 0.0)
    pmax = max(float(np.max(p)) - scenario.p_max, 0.0)
    amin = max(-float(np.min(a)), 0.0)
    amax = max(float(np.max(a)) - 1.0, 0.0)
    uav_sum = max(float(np.max(a.sum(axis=1))) - 1.0, 0.0)
    user_sum = max(float(np.max(a.sum(axis=0))) - 1.0, 0.0)
    limits = {
        "periodicity": (periodic, tol * max(scenario.max_step, 1.0)),
        "speed": (speed, tol * scenario.max_step),
        "collision": (collision, tol * max(scenario.d_min, 1.0)),
        "power_min": (pmin, tol * scenario.p_max),
        "power_max": (pmax, tol * scenario.p_max),
        "schedule_min": (amin, tol),
        "schedule_max": (amax, tol),
        "uav_sum": (uav_sum, tol),
        "user_sum": (user_sum, tol),
        "altitude": (alt, tol * max(scenario.h_max, 1.0)),
        "climb": (climb, tol * scenario.max_climb),
    }
    bad = [f"{name} violated by {v:.3g} (tolerance {lim:.3g})" for name, (v, lim) in limits.items()
           if not (v <= lim)]
    if not finite:
        bad.insert(0, "non-finite values")
    return CheckReport(not bad and finite, True, finite, periodic, speed, collision, pmin, pmax,
                       amin, amax, uav_sum, user_sum, "; ".join(bad), alt, climb)
