"""The SCA trajectory subproblem ([23] eq. (28)) as a CVXPY model: the readable reference.

The same program as :mod:`.trajectory_direct` (same variables, same cones), built from a
:class:`~.trajectory_model.TrajectoryModelData` with constant data at every call, and solved by
Clarabel or SCS through CVXPY (``model="cvxpy"``; SCS always uses it).
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..gateway import solve_cvxpy
from ..profiles import less_time_spent
from .trajectory_model import FEAS_MARGIN, soc_interference

__all__ = ["formulate", "CvxpyAssembler"]


def formulate(V):
    """``(problem, coords)``: the CVXPY problem of the step and its position variables
    ``[qx, qy]`` (M N each), with ``h`` appended for a variable altitude."""
    import cvxpy as cp

    m, n = V.m, V.n
    mn = m * n
    tile = V.tile
    qx = cp.Variable(mn, name="qx")
    qy = cp.Variable(mn, name="qy")
    s = cp.Variable(mn, name="sq_norm")
    coords = [qx, qy]
    if V.variable:
        h = cp.Variable(mn, name="h")
        coords.append(h)
    cons = [sum(cp.square(c) for c in coords) <= s]
    ref = [V.qrx, V.qry] + ([V.hr] if V.variable else [])
    held, moving = V.held, V.own  # held UAV-slots: pinned; the rows among them only left out (kept_rows)
    if len(held):
        cons += [c[held] == r[held] for c, r in zip(coords, ref)]
    lb = V.c0 - V.fs @ s + V.fx @ qx + V.fy @ qy
    if m > 1:
        w = V.users
        zi = V.zidx
        tz = tile[zi]
        wx = w[V.k_idx[zi], 0]
        wy = w[V.k_idx[zi], 1]
        ww = wx**2 + wy**2
        # linearised ||q_j - w_k||^2 = ||w_k||^2 - ||q^r_j||^2 + 2 q^r_j.q_j - 2 w_k.q_j
        own = 2 * cp.multiply(V.qrx, qx) + 2 * cp.multiply(V.qry, qy) - V.r2
        if V.variable:  # the altitude's part of the linearised h^2 + ||q - w||^2
            own = own + 2 * cp.multiply(V.hr, h)
        lin = ww + tz @ own - 2 * cp.multiply(wx, tz @ qx) - 2 * cp.multiply(wy, tz @ qy)
        if V.bound == "soc":  # the tangent of log(1 + I) at I^r, with e >= p g / (H^2 + lin)
            c_e, we, const_e = soc_interference(V)
            e = cp.Variable(len(zi), name="e")
            cons.append(e >= cp.multiply(c_e, cp.inv_pos(V.h2 + lin)))
            lb = lb - we @ e + const_e
        else:
            slack = cp.Variable(len(zi), name="slack")
            cons.append(slack <= lin)
            z = cp.Variable(len(zi), name="z")
            cons.append(cp.log(V.h2 + slack) >= tz @ V.cz - z)
        if len(V.terms) and V.bound != "soc":
            zfix = V.zfix if V.zfix is not None else [0.0] * len(V.sels)  # held interferers: constants
            rows_t = [sel @ z + zf for sel, zf in zip(V.sels, zfix)] + [np.zeros(len(V.terms))]
            t_all = cp.log_sum_exp(cp.vstack(rows_t), axis=0)  # one per kept link
            lb = lb - V.wt @ t_all
        dn = V.dn
        keep = V.sep
        dn = dn[keep]
        sep = V.gc[keep] + cp.multiply(V.gx[keep], dn @ qx) + cp.multiply(V.gy[keep], dn @ qy)
        if V.variable:
            sep = sep + cp.multiply(V.gh[keep], dn @ h)
        cons.append(sep >= (V.d_min * (1 + FEAS_MARGIN)) ** 2)
    diff = sp.kron(sp.eye(m), sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1],
                                       shape=(n - 1, n)), format="csr")
    diff = diff[V.steps % n + (n - 1) * (V.steps // n)]  # the kept steps' rows
    cons.append(cp.norm(cp.vstack([diff @ qx, diff @ qy]), 2, axis=0) <= V.max_step * (1 - FEAS_MARGIN))
    first = V.first
    if len(first):
        cons += [c[first] == c[first + n - 1] for c in coords]
    cons.append(cp.norm(cp.vstack([c[moving] - r[moving] for c, r in zip(coords, ref)]), 2, axis=0) <= V.radius)
    if V.variable:
        cons += [h[moving] >= V.h_min, h[moving] <= V.h_max,
                 cp.abs(diff @ h) <= V.max_climb * (1 - FEAS_MARGIN)]
    obj, extra = V.objective.cvxpy(lb)
    return cp.Problem(obj, cons + extra), coords


class CvxpyAssembler:
    """The step as a CVXPY problem (``model="cvxpy"``), solved by Clarabel or SCS."""

    name = "cvxpy"
    backends = ("clarabel", "scs")

    def solve(self, data, backend="clarabel", options=None, started=None):
        """Build and solve; ``(x (2 M N,) = (qx, qy) or None, Attempt, extras, build time [s])``.

        ``extras["model_value"]`` is the CVXPY optimum (the surrogate objective). A time limit
        in ``options`` counts from ``started`` (default: now)."""
        tb = time.perf_counter()
        problem, coords = formulate(data)
        build = time.perf_counter() - tb
        att = solve_cvxpy(problem, backend, **(less_time_spent(options, started if started is not None else tb) or {}))
        extras = att.extras()
        if not att.found:
            return None, att, extras, build
        extras["model_value"] = float(problem.value)
        return np.concatenate([np.asarray(c.value) for c in coords]), att, extras, build
