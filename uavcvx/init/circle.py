"""Circle-packing initial trajectories ([23] Sec. III-E)."""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import minimize

from ..scenario import as_rng
from .common import MARGIN

__all__ = ["PACKING_RADII", "circle_packing", "circular_trajectory"]

#: Radius of M equal circles in an optimal packing inside the unit circle (best known, M <= 10).
PACKING_RADII = {
    1: 1.0,
    2: 0.5,
    3: 2 * math.sqrt(3) - 3,
    4: math.sqrt(2) - 1,
    5: 0.370191908,
    6: 1.0 / 3.0,
    7: 1.0 / 3.0,
    8: 0.302593388,
    9: 0.276768653,
    10: 0.262258924,
}


def _ring(count, radius, phase=0.0):
    ang = phase + 2 * np.pi * np.arange(count) / count
    return radius * np.column_stack([np.cos(ang), np.sin(ang)])


def _packing_radius(centres):
    """Largest equal radius for circles at ``centres`` inside the unit circle."""
    c = np.asarray(centres)
    r = 1.0 - np.max(np.linalg.norm(c, axis=1))
    if len(c) > 1:
        d = np.linalg.norm(c[:, None] - c[None, :], axis=2)
        d[np.diag_indices(len(c))] = np.inf
        r = min(r, 0.5 * d.min())
    return float(r)


def _numeric_packing(m, rng, starts=12, deadline=None):
    """Maximise the common radius t of m circles in the unit circle (SLSQP, multistart).

    ``deadline`` (a ``time.perf_counter()`` value): no new start begins after it (the first
    always runs)."""
    iu = np.triu_indices(m, 1)

    def unpack(x):
        return x[:-1].reshape(m, 2), x[-1]

    ii, jj = iu
    npair = len(ii)

    def jac_inside(x):  # d/dx of (1 - t)^2 - |c_i|^2, (m, 2m + 1)
        c, t = unpack(x)
        out = np.zeros((m, 2 * m + 1))
        out[np.arange(m), 2 * np.arange(m)] = -2 * c[:, 0]
        out[np.arange(m), 2 * np.arange(m) + 1] = -2 * c[:, 1]
        out[:, -1] = -2 * (1 - t)
        return out

    def jac_apart(x):  # d/dx of |c_i - c_j|^2 - 4 t^2 over the pairs i < j, (m (m - 1) / 2, 2m + 1)
        c, t = unpack(x)
        diff = 2 * (c[ii] - c[jj])
        out = np.zeros((npair, 2 * m + 1))
        rows = np.arange(npair)
        out[rows, 2 * ii], out[rows, 2 * ii + 1] = diff[:, 0], diff[:, 1]
        out[rows, 2 * jj], out[rows, 2 * jj + 1] = -diff[:, 0], -diff[:, 1]
        out[:, -1] = -8 * t
        return out

    last = np.r_[np.zeros(2 * m), -1.0][None, :]
    cons = [
        {"type": "ineq", "fun": lambda x: (1 - unpack(x)[1]) ** 2 - np.sum(unpack(x)[0] ** 2, axis=1),
         "jac": jac_inside},
        {"type": "ineq", "fun": lambda x: 1 - unpack(x)[1] - 0.0, "jac": lambda x: last},
        {"type": "ineq", "fun": lambda x: (
            np.sum((unpack(x)[0][:, None] - unpack(x)[0][None]) ** 2, axis=2)[iu] - 4 * unpack(x)[1] ** 2),
         "jac": jac_apart},
    ]
    best_c, best_r = None, -1.0
    for i in range(starts):
        if i and deadline is not None and time.perf_counter() >= deadline:
            break
        c0 = rng.uniform(-0.7, 0.7, size=(m, 2))
        x0 = np.concatenate([c0.ravel(), [0.05]])
        res = minimize(lambda x: -x[-1], x0, jac=lambda x: np.r_[np.zeros(2 * m), -1.0],
                       constraints=cons, method="SLSQP", options={"maxiter": 500, "ftol": 1e-12})
        c = unpack(res.x)[0]
        c = c / max(1.0, np.max(np.linalg.norm(c, axis=1)))
        r = _packing_radius(c)
        if r > best_r:
            best_c, best_r = c, r
    return best_c, best_r


def _hex_fallback(m):
    """A feasible (not optimal) packing: the m hexagonal-lattice points nearest the origin."""
    k = int(math.ceil(math.sqrt(m))) + 2
    pts = np.array([(i + 0.5 * (j % 2), j * math.sqrt(3) / 2) for i in range(-k, k + 1)
                    for j in range(-k, k + 1)])
    pts = pts - pts[np.argmin(np.linalg.norm(pts, axis=1))]
    pts = pts[np.argsort(np.linalg.norm(pts, axis=1), kind="stable")][:m]
    # unit spacing; circles of radius 1/2; scale into the unit circle
    scale = 1.0 / (np.max(np.linalg.norm(pts, axis=1)) + 0.5)
    return pts * scale


def circle_packing(m, rng=None, deadline=None):
    """Centres (shape (m, 2)) and radius of m equal circles packed in the unit circle.

    Tabulated constructions for m <= 9, a numerical packing for m >= 10 (checked against the
    best-known radius for m = 10), and a hexagonal-lattice packing if the numerical one is worse.
    ``deadline`` (a ``time.perf_counter()`` value) cuts the numerical packing's multistart short.
    """
    if m < 1:
        raise ValueError("circle_packing: m must be >= 1")
    if m == 1:
        return np.zeros((1, 2)), 1.0
    if m <= 6:
        r = PACKING_RADII[m]
        return _ring(m, 1 - r), r
    if m <= 9:
        r = PACKING_RADII[m]
        return np.vstack([np.zeros((1, 2)), _ring(m - 1, 1 - r)]), r
    gen = as_rng(0 if rng is None else rng)
    c_num, r_num = _numeric_packing(m, gen, deadline=deadline)
    c_hex = _hex_fallback(m)
    r_hex = _packing_radius(c_hex)
    if r_num >= r_hex:
        return c_num, r_num
    return c_hex, r_hex


def circular_trajectory(scenario, rng=None, deadline=None):
    """Initial circular trajectories from circle packing, shape (M, N, 2) [m].

    Following [23] III-E: pack M circles in the circle of radius r_u about the users' centre,
    fly circles of radius ``r_trj = min(r_cp / 2, V_max T / (2 pi))`` about the packing centres,
    all UAVs in phase; the container radius grows until the centres are d_min apart. The radius
    is capped further so that the chord flown per slot never exceeds S_max. ``deadline``: see
    :func:`circle_packing`.
    """
    m, n = scenario.n_uavs, scenario.n_slots
    unit_c, unit_r = circle_packing(m, rng, deadline)
    radius = scenario.user_radius
    if m > 1:
        d = np.linalg.norm(unit_c[:, None] - unit_c[None], axis=2)
        d[np.diag_indices(m)] = np.inf
        need = scenario.d_min * (1 + 10 * MARGIN) / d.min()
        radius = max(radius, need)
    centres = scenario.centre + radius * unit_c
    r_cp = radius * unit_r
    chord_cap = scenario.max_step * (1 - MARGIN) / (2 * math.sin(math.pi / (n - 1)))
    r_trj = min(r_cp / 2, scenario.v_max * scenario.period / (2 * math.pi), chord_cap)
    theta = 2 * np.pi * np.arange(n) / (n - 1)
    ring = r_trj * np.column_stack([np.cos(theta), np.sin(theta)])
    q = centres[:, None, :] + ring[None, :, :]
    q[:, -1] = q[:, 0]
    return q
