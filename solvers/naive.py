"""The naive reference for the benchmarks: [23]'s SCA trajectory and power subproblems written
the way straightforward implementations write them, with Python loops over UAVs, users and
slots building scalar CVXPY expressions, and the whole problem rebuilt and recompiled at every
call. It solves the same subproblems as :class:`uavcvx.SCATrajectoryBlock` and
:class:`uavcvx.SCAPowerBlock` (same internal units, same solver and settings), so a BCD run
with these blocks follows the same path; only the modelling cost differs.

Not part of the package: it exists so that speed-ups are ratios measured side by side.
"""
from __future__ import annotations

import math
import time

import cvxpy as cp
import numpy as np

from uavcvx.blocks.base import BlockResult
from uavcvx.blocks.power import power_lower_bound
from uavcvx.blocks.trajectory import FEAS_MARGIN, POWER_FLOOR, trajectory_lower_bound
from uavcvx.derivatives import Internal
from uavcvx.gateway import solve_cvxpy
from uavcvx.units import LENGTH_SCALE, LOG2E

LN2 = math.log(2.0)


def _solve_model(block, lb_k, cons, t0, backend, options):
    """Add the objective, build the problem and solve it: ``(attempt, build time, failure)``,
    ``failure`` being the BlockResult to return when nothing was found (else None)."""
    lbs = [cp.Constant(0.0) if isinstance(lb, int) else lb for lb in lb_k]
    obj, extra = block.objective.cvxpy(cp.hstack(lbs))
    problem = cp.Problem(obj, cons + extra)
    build = time.perf_counter() - t0
    att = solve_cvxpy(problem, backend, **(options or {}))
    if att.found:
        return att, build, None
    return att, build, BlockResult(block.block, backend, att.status, False, build_time=build,
                                   solve_time=att.solve_time,
                                   extras={"error": att.error, "wall_time": att.wall_time})


def _found(block, value, lower_bound, att, build, backend):
    return value, BlockResult(block.block, backend, att.status, True,
                              objective=block.objective.value(lower_bound), build_time=build,
                              solve_time=att.solve_time, iterations=att.iterations,
                              extras={"wall_time": att.wall_time})


class NaiveTrajectoryBlock:
    """[23] eq. (28), one scalar expression at a time, rebuilt at every call."""

    block = "trajectory"

    def __init__(self, scenario, objective="min"):
        self.scenario, self.objective, self.iu = scenario, scenario.objective(objective), Internal.of(scenario)

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        m_, k_, n_ = sc.n_uavs, sc.n_users, sc.n_slots
        qr = iu.q_in(trajectory)
        p = np.maximum(np.asarray(power, dtype=float) / sc.p_max, POWER_FLOOR)
        a = np.asarray(schedule, dtype=float)
        w = iu.users
        h2, gain = iu.h2, iu.gain
        q = [cp.Variable((n_, 2)) for _ in range(m_)]
        cons = []
        lb_k = [0 for _ in range(k_)]
        slack = {}
        for n in range(n_):
            for k in range(k_):
                if not np.any(a[:, k, n] > 0):
                    continue
                # the all-UAV term, by its tangent in u_j = ||q_j - w_k||^2
                ur = [float(np.sum((qr[j, n] - w[k]) ** 2)) for j in range(m_)]
                sj = [p[j, n] * gain / (h2 + ur[j]) for j in range(m_)]
                big = sum(sj)
                rhat = LOG2E * math.log1p(big)
                for j in range(m_):
                    coef = LOG2E * sj[j] / (h2 + ur[j]) / (1.0 + big)
                    rhat = rhat - coef * (cp.sum_squares(q[j][n] - w[k]) - ur[j])
                for m in range(m_):
                    if a[m, k, n] <= 0:
                        continue
                    zs = []
                    for j in range(m_):
                        if j == m:
                            continue
                        if (j, k, n) not in slack:
                            s = cp.Variable()
                            z = cp.Variable()
                            d = qr[j, n] - w[k]
                            cons.append(s <= ur[j] + 2 * d @ (q[j][n] - qr[j, n]))
                            cons.append(cp.log(h2 + s) >= math.log(p[j, n] * gain) - z)
                            slack[(j, k, n)] = z
                        zs.append(slack[(j, k, n)])
                    term = rhat
                    if zs:
                        term = term - LOG2E * cp.log_sum_exp(cp.hstack(zs + [0.0]))
                    lb_k[k] = lb_k[k] + a[m, k, n] / n_ * term
        smax = iu.max_step * (1 - FEAS_MARGIN)
        rad = float(radius) / LENGTH_SCALE
        for m in range(m_):
            for n in range(n_ - 1):
                cons.append(cp.norm(q[m][n + 1] - q[m][n], 2) <= smax)
            cons.append(q[m][0] == q[m][n_ - 1])
            for n in range(n_):
                cons.append(cp.norm(q[m][n] - qr[m, n], 2) <= rad)
        d2 = (iu.d_min * (1 + FEAS_MARGIN)) ** 2
        for i in range(m_):
            for j in range(i + 1, m_):
                for n in range(n_):
                    dd = qr[i, n] - qr[j, n]
                    cons.append(-float(dd @ dd) + 2 * dd @ (q[i][n] - q[j][n]) >= d2)
        att, build, failure = _solve_model(self, lb_k, cons, t0, backend, options)
        if failure is not None:
            return None, failure
        qn = np.stack([v.value for v in q])
        qn[:, -1] = qn[:, 0]
        q_m = iu.q_out(qn)
        return _found(self, q_m, trajectory_lower_bound(sc, q_m, trajectory, power, a), att, build, backend)


class NaivePowerBlock:
    """[23] eq. (34), one scalar expression at a time, rebuilt at every call."""

    block = "power"

    def __init__(self, scenario, objective="min"):
        self.scenario, self.objective, self.iu = scenario, scenario.objective(objective), Internal.of(scenario)

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        m_, k_, n_ = sc.n_uavs, sc.n_users, sc.n_slots
        qx = iu.q_in(trajectory)
        pr = np.clip(np.asarray(power, dtype=float) / sc.p_max, 0.0, 1.0)
        a = np.asarray(schedule, dtype=float)
        w = iu.users
        g = np.empty((m_, k_, n_))
        for j in range(m_):
            for k in range(k_):
                for n in range(n_):
                    g[j, k, n] = iu.gain / (iu.h2 + float(np.sum((qx[j, n] - w[k]) ** 2)))
        p = [[cp.Variable() for _ in range(n_)] for _ in range(m_)]
        lb_k = [0 for _ in range(k_)]
        for k in range(k_):
            for n in range(n_):
                for m in range(m_):
                    if a[m, k, n] <= 0:
                        continue
                    sig = cp.log(1 + sum(g[j, k, n] * p[j][n] for j in range(m_))) / LN2
                    dr = 1.0 + sum(g[j, k, n] * pr[j, n] for j in range(m_) if j != m)
                    tangent = math.log2(dr) + sum(g[j, k, n] / (dr * LN2) * (p[j][n] - pr[j, n])
                                                  for j in range(m_) if j != m)
                    lb_k[k] = lb_k[k] + a[m, k, n] / n_ * (sig - tangent)
        r = float(radius)
        cons = []
        for m in range(m_):
            for n in range(n_):
                cons += [p[m][n] >= max(0.0, pr[m, n] - r), p[m][n] <= min(1.0, pr[m, n] + r)]
        att, build, failure = _solve_model(self, lb_k, cons, t0, backend, options)
        if failure is not None:
            return None, failure
        p_new = np.clip(np.array([[v.value for v in row] for row in p], dtype=float), 0.0, 1.0) * sc.p_max
        return _found(self, p_new, power_lower_bound(sc, trajectory, p_new, power, a), att, build, backend)
