"""Channel gains, SINR, rates, user rates and objectives (vectorised NumPy, exact formulas).

Array conventions (SI units):

* ``trajectory`` q : shape (M, N, 2) [m]; with a variable altitude, positions (M, N, 3) [m]
  whose last column is the altitude h_m[n]
* ``power`` p : shape (M, N) [W]
* ``schedule`` alpha : shape (M, K, N), entries in [0, 1]
* per-link arrays (gains, SINR, rates): shape (M, K, N)
"""
from __future__ import annotations

import numpy as np

from .objectives import OBJECTIVES, get_objective

__all__ = [
    "OBJECTIVES", "gains", "sinr", "rates", "user_rates", "objective_value", "evaluate",
]



def split_positions(scenario, trajectory):
    """``(q (M, N, 2) [m], h)``: the horizontal trajectory and the altitude, ``h`` being the
    third column (M, N) of 3-D positions or the scenario's fixed altitude (a float).

    Raises ScenarioError for 2-D positions when the scenario's altitude is variable."""
    q = np.asarray(trajectory, dtype=float)
    if q.shape[-1] == 3:
        return q[..., :2], q[..., 2]
    if scenario.variable_altitude:
        from .errors import ScenarioError

        raise ScenarioError("altitude: this scenario's altitude is variable; give positions of shape "
                            "(M, N, 3) whose last column is the altitude [m]")
    return q, scenario.altitude


def with_altitude(scenario, trajectory, altitude):
    """Positions (M, N, 3) from a horizontal trajectory (M, N, 2) [m] and an altitude [m]
    (a number or an (M, N) array)."""
    q = np.asarray(trajectory, dtype=float)[..., :2]
    h = np.broadcast_to(np.asarray(altitude, dtype=float), q.shape[:-1])
    return np.concatenate([q, h[..., None]], axis=-1)


def sq_distances(users, trajectory):
    """Squared horizontal distances ``||q_m[n] - w_k||^2``, shape (M, K, N) [m^2]."""
    q = np.asarray(trajectory, dtype=float)[..., :2]
    w = np.asarray(users, dtype=float)
    diff = q[:, None, :, :] - w[None, :, None, :]  # (M, K, N, 2)
    return np.einsum("mknd,mknd->mkn", diff, diff)


def gains(scenario, trajectory):
    """Channel power gains ``h_km[n] = g(H, ||q_m[n] - w_k||^2)`` of the scenario's channel
    (free space: ``beta0 / (H^2 + d^2)``), shape (M, K, N). ``trajectory`` may hold 3-D
    positions (M, N, 3), the altitude being their last column."""
    q, h = split_positions(scenario, trajectory)
    if np.ndim(h):
        h = h[:, None, :]
    return scenario.channel.gain(h, sq_distances(scenario.users, q))


def received_snr(scenario, trajectory, power):
    """Received SNR of each link ``p_m[n] h_km[n] / sigma^2``, shape (M, K, N)."""
    p = np.asarray(power, dtype=float)
    return p[:, None, :] * gains(scenario, trajectory) / scenario.noise


def sinr(scenario, trajectory, power):
    """SINR ``gamma_km[n]`` with co-channel interference from every other UAV, shape (M, K, N)."""
    s = received_snr(scenario, trajectory, power)
    interference = s.sum(axis=0, keepdims=True) - s
    return s / (interference + 1.0)


def rates(scenario, trajectory, power):
    """Achievable rates ``r_km[n] = log2(1 + gamma_km[n])`` [bps/Hz], shape (M, K, N).

    Computed as ``log2(1 + sum_j s_j) - log2(1 + sum_{j != m} s_j)``, which equals
    ``log2(1 + gamma)`` and is accurate when the interference is tiny.
    """
    s = received_snr(scenario, trajectory, power)
    total = s.sum(axis=0, keepdims=True)
    return np.log2(1.0 + total) - np.log2(1.0 + (total - s))


def user_rates(scenario, trajectory, power, schedule):
    """Average rates ``R_k = (1/N) sum_n sum_m alpha_km[n] r_km[n]`` [bps/Hz], shape (K,)."""
    a = np.asarray(schedule, dtype=float)
    return np.einsum("mkn,mkn->k", a, rates(scenario, trajectory, power)) / scenario.n_slots


def objective_value(name, user_rate, weights=None):
    """Value of objective ``name`` (see :mod:`uavcvx.objectives`) for user rates of shape (K,).

    ``weights`` (K,) are the user weights of the weighted objectives (default all ones).
    ``pf`` is ``sum_k log R_k`` (natural log); it is ``-inf`` when some user gets rate zero.
    """
    return get_objective(name, weights).value(user_rate)


def evaluate(scenario, trajectory, power, schedule, objective="min"):
    """``(user_rates, objective value)`` of a design, recomputed from the arrays."""
    r = user_rates(scenario, trajectory, power, schedule)
    return r, scenario.objective(objective).value(r)
