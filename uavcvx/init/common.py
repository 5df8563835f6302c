"""Helpers shared by the initial trajectories."""
from __future__ import annotations

import numpy as np

#: Relative margin by which initial trajectories stay inside the speed and collision limits.
MARGIN = 1e-7


def separate(points, d_min, rng, max_rounds=2_000):
    """Move points (shape (M, 2) [m]) apart until every pair is at least ``d_min`` apart.

    Each round pushes every too-close pair apart symmetrically along its connecting line (a
    random direction for coincident points). If that has not settled after ``max_rounds``
    rounds (it can cycle when several points start on top of each other), the points are put
    on a circle about their centroid, in their angular order, with neighbours just over
    ``d_min`` apart: a feasible arrangement always comes back for finite ``d_min``.
    """
    pts = np.array(points, dtype=float, copy=True)
    m = pts.shape[0]
    if m < 2 or d_min <= 0:
        return pts
    target = d_min * (1.0 + 10 * MARGIN)
    for _ in range(max_rounds):
        moved = False
        for i in range(m):
            for j in range(i + 1, m):
                d = pts[j] - pts[i]
                dist = float(np.hypot(*d))
                if dist >= target:
                    continue
                if dist < 1e-9 * max(target, 1.0):
                    ang = rng.uniform(0, 2 * np.pi)
                    u = np.array([np.cos(ang), np.sin(ang)])
                else:
                    u = d / dist
                push = 0.5 * (target - dist) * 1.0001
                pts[i] -= push * u
                pts[j] += push * u
                moved = True
        if not moved:
            return pts
    return _on_circle(np.asarray(points, dtype=float), target * (1.0 + 10 * MARGIN))


def _on_circle(points, spacing):
    m = points.shape[0]
    c = points.mean(axis=0)
    d = points - c
    order = np.argsort(np.arctan2(d[:, 1], d[:, 0]) + 1e-12 * np.arange(m))
    radius = spacing / (2.0 * np.sin(np.pi / m)) if m > 2 else spacing / 2.0
    out = np.empty_like(points)
    ang = 2 * np.pi * np.arange(m) / m
    out[order] = c + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return out


def hover_trajectory(points, n_slots):
    """Each UAV hovering at its point for all slots: shape (M, N, 2)."""
    pts = np.asarray(points, dtype=float)
    return np.repeat(pts[:, None, :], n_slots, axis=1)


def min_separation(trajectory):
    """Smallest distance between two UAVs over all slots [m] (inf for M = 1)."""
    q = np.asarray(trajectory, dtype=float)
    m = q.shape[0]
    best = np.inf
    for i in range(m):
        for j in range(i + 1, m):
            best = min(best, float(np.min(np.linalg.norm(q[i] - q[j], axis=1))))
    return best
