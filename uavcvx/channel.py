"""Channel gains, SINR, rates, user rates and objectives (vectorised NumPy, exact formulas).

Array conventions (SI units):

* ``trajectory`` q : shape (M, N, 2) [m]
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



def sq_distances(users, trajectory):
    """Squared horizontal distances ``||q_m[n] - w_k||^2``, shape (M, K, N) [m^2]."""
    q = np.asarray(trajectory, dtype=float)
    w = np.asarray(users, dtype=float)
    diff = q[:, None, :, :] - w[None, :, None, :]  # (M, K, N, 2)
    return np.einsum("mknd,mknd->mkn", diff, diff)


def gains(scenario, trajectory):
    """Channel power gains ``h_km[n] = g(H, ||q_m[n] - w_k||^2)`` of the scenario's channel
    (free space: ``beta0 / (H^2 + d^2)``), shape (M, K, N)."""
    return scenario.channel.gain(scenario.altitude, sq_distances(scenario.users, trajectory))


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
