"""The power block for fixed schedule and trajectory.

* :class:`SCAPowerBlock` (backend "clarabel"; assembled directly as a Clarabel cone program by
  default, or as the equivalent CVXPY model with ``model="cvxpy"``): [23] eq. (34), the
  interference log replaced by
  its tangent (an upper bound), so the user-rate surrogate is a concave lower bound, tight at
  the expansion point ``P^r``, with a box trust region ``|p - p^r| <= Delta_p``:

  .. math::
      R^{lb}_k(P) = \\tfrac1N \\sum_n a_k[n] \\log_2\\big(1 + \\textstyle\\sum_j p_j[n] g_{kj}[n]\\big)
      - \\tfrac1N \\sum_{m,n} \\alpha_{km}[n] \\Big(\\log_2 D^r_{km}[n]
      + \\textstyle\\sum_{j \\ne m} D_{kj}[n] (p_j[n] - p^r_j[n])\\Big)

* :class:`QPPowerBlock` (backend "osqp"): the exact rates linearised at ``P^r`` with a proximal
  term, box bounds and the same trust region, as a QP for OSQP.
* the direct non-convex form lives in :mod:`uavcvx.blocks.nonconvex`.

Powers in and out are in watts; internally normalised by p_max.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..derivatives import Internal, RateModel
from ..errors import OptionsError
from ..status import Status
from ..gateway import call_backend, solve_cvxpy
from ..profiles import less_time_spent
from ..units import LOG2E
from .base import BlockResult, OSQPWorkspace
from .cone import ConeProgram, Variables, solve_clarabel
from .trajectory_model import check_model

__all__ = ["SCAPowerBlock", "QPPowerBlock", "power_lower_bound"]


def _tangent_terms(iu, q, pr, a):
    """Coefficients of the tangent of the interference logs at ``pr``: (Cp (K, MN), ck (K,))."""
    ref = RateModel(iu, q, pr, a)
    n = iu.n_slots
    beta = np.sum(a / ref.Dm, axis=0)                       # (K, N)
    coef = ref.g * (beta[None] - a / ref.Dm) * (LOG2E / n)  # (M, K, N): d/dp_jn of interference
    k = a.shape[1]
    cp_mat = np.transpose(coef, (1, 0, 2)).reshape(k, -1)
    ck = np.einsum("mkn,mkn->k", a, LOG2E * np.log(ref.Dm) - LOG2E * (ref.Dm - 1) / ref.Dm) / n
    return ref, cp_mat, ck


def power_lower_bound(scenario, trajectory, power, ref_power, schedule):
    """The SCA lower bound of the user rates in the power about ``ref_power`` [bps/Hz], (K,)."""
    iu = Internal.of(scenario)
    q = iu.q_in(trajectory)
    p = np.asarray(power, dtype=float) / scenario.p_max
    pr = np.asarray(ref_power, dtype=float) / scenario.p_max
    a = np.asarray(schedule, dtype=float)
    ref, cp_mat, ck = _tangent_terms(iu, q, pr, a)
    sig = LOG2E * np.log1p(np.einsum("mn,mkn->kn", p, ref.g))
    return np.sum(ref.a * sig, axis=1) / iu.n_slots - cp_mat @ p.ravel() - ck


def power_program(objective, gsel, wsig, cp_mat, ck, lo, hi):
    """The SCA power subproblem as a :class:`~uavcvx.blocks.cone.ConeProgram`.

    Variables: ``p`` (M N, normalised power), ``y`` (one per served user-slot,
    ``y <= log(1 + gsel p)`` as exponential cones), then the objective's own
    (:meth:`uavcvx.objectives.Objective.cone_variables`). ``R^lb = wsig y - cp_mat p - ck``.

    Parameters
    ----------
    objective : Objective
    gsel : sparse (S, M N), channel gains of each served user-slot (normalised by the noise)
    wsig : sparse (K, S), weight of each user-slot's signal log in each user rate [bps/Hz]
    cp_mat : ndarray (K, M N), ck : ndarray (K,), the tangent of the interference logs
    lo, hi : ndarray (M N,), the box (bounds and trust region) of ``p``
    """
    k, mn = cp_mat.shape
    ns = gsel.shape[0]
    x = Variables()
    x.add("p", mn)
    x.add("y", ns)
    objective.cone_variables(x, k)
    prog = ConeProgram(x)
    lb = x.put("y", sp.csr_matrix(wsig)) - x.put("p", sp.csr_matrix(cp_mat))
    obj_rows, obj_exp, cost = objective.cone_rows(x, lb, -ck)
    rows = [x.eye("p"), -x.eye("p")]
    consts = [-lo, hi]
    if obj_rows is not None:
        rows.append(obj_rows[0])
        consts.append(obj_rows[1])
    prog.linear("nonneg", sp.vstack(rows), np.concatenate(consts))
    # y <= log(1 + g p):  (y, 1, 1 + g p) in the exponential cone
    prog.cones("exp", [(x.eye("y"), 0.0), (x.zeros(ns), 1.0), (x.put("p", gsel), 1.0)])
    if obj_exp is not None:
        prog.cones("exp", obj_exp)
    prog.c[:] = cost
    return prog


class SCAPowerBlock:
    """Convex SCA power subproblem ([23] eq. (34)), solved by Clarabel (or SCS).

    Only the signal terms of user-slots with positive schedule weight are kept (exact: the
    others are multiplied by zero).

    Parameters
    ----------
    scenario : Scenario
    objective : str or Objective (:mod:`uavcvx.objectives`)
    model : {"direct", "cvxpy"}
        "direct" (default): :func:`power_program` passed to Clarabel without CVXPY (a call where
        that fails is solved through the CVXPY model, and ``extras["direct_status"]`` says so);
        "cvxpy": the same program as a CVXPY problem, built at each call (the reference; SCS
        always uses it).
    """

    block = "power"

    def __init__(self, scenario, objective="min", model="direct"):
        self.scenario = scenario
        self.objective = scenario.objective(objective)
        self.iu = Internal.of(scenario)
        self.model = check_model(model)

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        """One SCA step about ``power`` (the expansion point).

        Parameters
        ----------
        trajectory : ndarray (M, N, 2) [m]
        power : ndarray (M, N) [W], the expansion point
        schedule : ndarray (M, K, N)
        radius : float, trust radius as a fraction of p_max (box)
        backend : {"clarabel", "scs"}
        """
        if backend not in ("clarabel", "scs"):
            raise OptionsError(f"backend: the SCA power block takes clarabel or scs, got {backend!r}")
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        q = iu.q_in(trajectory)
        pr = np.clip(np.asarray(power, dtype=float) / sc.p_max, 0.0, 1.0)
        a = np.asarray(schedule, dtype=float)
        ref, cp_mat, ck = _tangent_terms(iu, q, pr, a)
        act_k, act_n = np.nonzero(ref.a > 0)
        ns = len(act_k)
        rows = np.repeat(np.arange(ns), m)
        jj = np.tile(np.arange(m), ns)
        cols = jj * n + np.repeat(act_n, m)
        vals = ref.g[jj, np.repeat(act_k, m), np.repeat(act_n, m)]
        gsel = sp.csr_matrix((vals, (rows, cols)), shape=(ns, m * n))
        wsig = sp.csr_matrix((ref.a[act_k, act_n] * (LOG2E / n), (act_k, np.arange(ns))), shape=(k, ns))
        r = float(radius)
        lo, hi = np.maximum(0.0, pr.ravel() - r), np.minimum(1.0, pr.ravel() + r)
        direct_status = None
        if self.model == "direct" and backend == "clarabel":
            info = {}

            def run():
                prog = power_program(self.objective, gsel, wsig, cp_mat, ck, lo, hi)
                tb = time.perf_counter()
                xs, status, iters, raw = solve_clarabel(prog, less_time_spent(options, t0), info=info)
                info.update(raw_status=raw, solve=time.perf_counter() - tb)
                return (None if xs is None else prog.x.get("p", xs)), status, iters

            xp, att = call_backend("clarabel", run)
            build = time.perf_counter() - t0 - info.get("solve", att.wall_time)
            extras = {"raw_status": info.get("raw_status", att.raw_status), "error": att.error,
                      "wall_time": att.wall_time, "direct": True}
            if "unequilibrated_after" in info:
                extras["unequilibrated_after"] = info["unequilibrated_after"]
            if xp is not None:
                return self._step(xp, trajectory, power, a, "clarabel", att, build,
                                  info.get("solve", att.solve_time), extras)
            direct_status = att.status
            if att.status in (Status.TIME_LIMIT, Status.INTERRUPTED):  # no CVXPY retry: out of time
                return None, BlockResult(self.block, "clarabel", att.status, False, build_time=build,
                                         solve_time=info.get("solve", att.solve_time), extras=extras)
        import cvxpy as cp

        p = cp.Variable(m * n, name="power")
        lb = wsig @ cp.log(1 + gsel @ p) - cp_mat @ p - ck
        cons = [p >= lo, p <= hi]
        obj, extra = self.objective.cvxpy(lb)
        problem = cp.Problem(obj, cons + extra)
        build = time.perf_counter() - t0
        att = solve_cvxpy(problem, backend, **(less_time_spent(options, t0) or {}))
        extras = att.extras()
        if direct_status is not None:
            extras["direct_status"] = direct_status
        if not att.found:
            return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras=extras)
        return self._step(p.value, trajectory, power, a, backend, att, build, att.solve_time, extras)

    def _step(self, pv, trajectory, power, a, backend, att, build, solve_time, extras):
        """The new power (M, N) [W] from the solver's normalised (M N,) vector, and its BlockResult."""
        sc = self.scenario
        p_new = np.clip(np.asarray(pv, dtype=float).reshape(sc.n_uavs, sc.n_slots), 0.0, 1.0) * sc.p_max
        lbv = power_lower_bound(sc, trajectory, p_new, power, a)
        return p_new, BlockResult(self.block, backend, att.status, True,
                                  objective=self.objective.value(lbv), build_time=build,
                                  solve_time=solve_time, iterations=att.iterations, extras=extras)


class QPPowerBlock:
    """Linearised power step as a QP for OSQP (box bounds, trust region, proximal term)."""

    block = "power"
    #: the backend this block always uses, whatever the driver's backend
    own_backend = "osqp"

    def __init__(self, scenario, objective="min"):
        self.scenario = scenario
        self.objective = scenario.objective(objective)
        self.iu = Internal.of(scenario)
        self._workspace = OSQPWorkspace()

    def solve(self, trajectory, power, schedule, radius, backend="osqp", options=None):
        """One linearised QP step about ``power``; same contract as :class:`SCAPowerBlock`."""
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        q = iu.q_in(trajectory)
        pr = np.clip(np.asarray(power, dtype=float) / sc.p_max, 0.0, 1.0)
        a = np.asarray(schedule, dtype=float)
        rm = RateModel(iu, q, pr, a)
        rates = rm.user_rates()
        g = rm.grad_p().reshape(k, m * n)
        nq = m * n
        epi = self.objective.epigraph
        nv = nq + (1 if epi else 0)
        r = float(radius)
        lo_box = np.maximum(0.0, pr.ravel() - r) - pr.ravel()
        hi_box = np.minimum(1.0, pr.ravel() + r) - pr.ravel()
        if epi:
            gg = np.hstack([-g, self.objective.scales(k)[:, None]])
            kk, cc = np.meshgrid(np.arange(k), np.arange(nv), indexing="ij")
            A = sp.vstack([sp.csr_matrix((gg.ravel(), (kk.ravel(), cc.ravel())), shape=(k, nv)),
                           sp.hstack([sp.eye(nq), sp.csr_matrix((nq, 1))])], format="csc")
            lo = np.r_[np.full(k, -np.inf), lo_box]
            hi = np.r_[rates, hi_box]
            qv = np.r_[np.zeros(nq), -1.0]
        else:
            A = sp.eye(nq, format="csc")
            lo, hi = lo_box, hi_box
            qv = -self.objective.linearise(g, rates)
        rho = max(float(np.max(np.abs(g))), 1e-8) / max(r, 1e-12)
        Pm = sp.diags(np.r_[np.full(nq, rho), np.zeros(nv - nq)], format="csc")
        build = time.perf_counter() - t0

        def run():
            return self._workspace.solve(Pm, qv, A, lo, hi, options)

        x, att = call_backend("osqp", run)
        if x is None:
            return None, BlockResult(self.block, "osqp", att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras={"error": att.error})
        p_new = np.clip(pr + x[:nq].reshape(m, n), 0.0, 1.0)
        pred = rates + g @ (p_new - pr).ravel()
        return p_new * sc.p_max, BlockResult(self.block, "osqp", att.status, True,
                                             objective=self.objective.value(pred),
                                             build_time=build, solve_time=att.solve_time,
                                             iterations=att.iterations)
