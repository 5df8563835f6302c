"""The scheduling block: exact for fixed trajectory and power ([23] eq. (17)).

.. math::
    \\max_{\\alpha}\\ f\\big(R_1, \\dots, R_K\\big), \\quad
    R_k = \\tfrac1N \\textstyle\\sum_n \\sum_m \\alpha_{km}[n] r_{km}[n], \\quad
    \\sum_k \\alpha_{km}[n] \\le 1,\\ \\sum_m \\alpha_{km}[n] \\le 1,\\ 0 \\le \\alpha \\le 1

with ``f`` the scenario's objective (:mod:`uavcvx.objectives`): an epigraph kind (min, weighted
min) is an LP, a linear kind (mean, weighted sum) splits into one assignment problem per slot,
whose optimum is integral, and ``sum log`` (proportional fairness) is convex.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment

from .. import channel
from ..gateway import solve_cvxpy
from ..errors import OptionsError
from ..profiles import profile
from ..status import Status
from .base import BlockResult

__all__ = ["ScheduleBlock", "maxmin_lp", "maxmin_colgen", "greedy_schedule", "optimize_schedule", "integer_schedule", "binary_schedule",
           "subslot_timetable", "clean_schedule"]

_LP_SOLVERS = ("highs", "colgen", "highs-cvxpy", "clarabel")

#: Above this many links (M K N) the epigraph schedule LP is solved by column generation
#: (:func:`maxmin_colgen`) instead of as one LP (:func:`maxmin_lp`) under ``solver="auto"``.
#: Measured side by side (``solvers/bench_schedule.py``, ``solvers/README.md``), cold / warm:
#: M = 10, K = 100, N = 400 6.9 / 1.1 s against 28.3 / 3.6 s; M = 10, K = 50, N = 400 3.2 /
#: 0.83 s against 17.1 / 3.2 s; M = 5, K = 20, N = 400 0.36 / 0.11 s against 6.9 / 0.15 s;
#: M = 3, K = 6, N = 180 0.02 / 0.014 s against 0.12 / 0.007 s. The same optima; below this
#: size the one LP stays, so results there are unchanged (the two give different optimal
#: vertices of the degenerate LP, hence different BCD paths).
COLGEN_MIN_LINKS = 50_000


#: Largest M K N for which the scheduling problem is built once with a rates parameter.
DPP_MAX_LINKS = 15000


def clean_schedule(a):
    """Clip to [0, 1] and rescale so both sum constraints hold exactly, shape (M, K, N)."""
    a = np.clip(np.nan_to_num(np.asarray(a, dtype=float), nan=0.0), 0.0, 1.0)
    s = a.sum(axis=1, keepdims=True)  # over users, per (m, n)
    a = np.where(s > 1.0, a / np.maximum(s, 1e-300), a)
    s = a.sum(axis=0, keepdims=True)  # over UAVs, per (k, n)
    a = np.where(s > 1.0, a / np.maximum(s, 1e-300), a)
    return a


class ScheduleBlock:
    """The scheduling problem for one scenario and objective, built once, re-solved on new rates.

    Parameters
    ----------
    scenario : Scenario
    objective : str or Objective (:mod:`uavcvx.objectives`)
    solver : {"auto", "highs", "colgen", "highs-cvxpy", "clarabel", "assignment"}
        "auto": the objective's choice (:meth:`~uavcvx.objectives.Objective.schedule_solver`):
        the per-slot assignment for the linear kinds (exact and integral), HiGHS for the
        epigraph kinds (by column generation above :data:`COLGEN_MIN_LINKS` links), Clarabel
        for "pf" (exponential cones). "colgen": the epigraph LP by column generation over
        per-slot matchings (:func:`maxmin_colgen`), warm-started from the previous solve's
        matchings. "highs": the epigraph LP
        assembled directly for HiGHS (highspy; :func:`maxmin_lp`), with only the links that
        carry rate, warm-started from the previous solve's optimal basis (between BCD
        iterations only the rates change: at M = 5, K = 20, N = 400 simplex took 135
        iterations and 0.08 s warm against 16 639 and 2.06 s cold); "highs-cvxpy": the same LP
        through CVXPY (the reference).

    Notes
    -----
    Up to ``DPP_MAX_LINKS`` links (M K N) the CVXPY problem takes the rates as a single
    ``cp.Parameter`` of shape (K, M N) and is DPP-compliant, so later solves only assign
    ``rates.value`` (no recompilation). CVXPY's one-off compilation of that parametrised
    problem needs memory that grows faster than linearly in M K N (12.3 GB at M = 5, K = 20,
    N = 400), so above that size the problem is rebuilt with the rates as constant data at
    every solve (the same LP).
    """

    def __init__(self, scenario, objective="min", solver="auto"):
        obj = scenario.objective(objective)
        if solver not in ("auto", "assignment") + _LP_SOLVERS:
            raise OptionsError(f"schedule solver: expected auto, assignment, highs or clarabel, got {solver!r}")
        if solver == "assignment" and obj.assignment_weights(scenario.n_users) is None:
            raise OptionsError(f"schedule solver: 'assignment' is exact only for linear objectives "
                               f"(mean, weighted-sum), not {obj.name!r}")
        if obj.kind == "log" and solver in ("highs", "highs-cvxpy", "colgen"):
            raise OptionsError(f"schedule solver: {solver!r} solves LPs only; objective {obj.name!r} needs clarabel")
        if solver == "colgen" and not obj.epigraph:
            raise OptionsError(f"schedule solver: 'colgen' solves the epigraph LP (min, weighted-min), "
                               f"not {obj.name!r}")
        if solver == "auto":
            solver = obj.schedule_solver()
            if solver == "highs" and obj.epigraph and scenario.n_links > COLGEN_MIN_LINKS:
                solver = "colgen"
        if solver == "highs" and not obj.epigraph:  # the direct LP is the epigraph form
            solver = "highs-cvxpy"
        self.scenario = scenario
        self.objective = obj
        self.solver = solver
        self._problem = None
        self._basis = None  # the direct HiGHS LP's last optimal basis (a warm start)
        self._pool = None   # column generation's last matchings (a warm start)
        self.build_time = 0.0
        #: wall time [s] of the last CVXPY solve (compilation included), None before the first:
        #: the prediction by which a time-limited solve that cannot finish is not started
        self.last_cvxpy_seconds = None

    # ---------------------------------------------------------------- model
    @property
    def parametrized(self):
        sc = self.scenario
        return sc.n_links <= DPP_MAX_LINKS

    def _build(self, rates=None):
        """Build the problem: with a rates parameter, or (``rates`` given) with constant rates."""
        import cvxpy as cp

        t0 = time.perf_counter()
        sc = self.scenario
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        self._rates = cp.Parameter((k, m * n), nonneg=True, name="rates") if rates is None else rates
        self._alpha = cp.Variable((k, m * n), nonneg=True, name="alpha")
        # column m*N + n of alpha holds alpha_{k m}[n]
        per_slot = sp.kron(np.ones((m, 1)), sp.eye(n), format="csc")  # (M N, N): sums over m
        # rates are passed scaled to max 1 and the 1/N is dropped: the argmax is unchanged and
        # Clarabel is far more reliable on the log objective in this scaling
        user_rate = cp.sum(cp.multiply(self._rates, self._alpha), axis=1)
        cons = [cp.sum(self._alpha, axis=0) <= 1, self._alpha @ per_slot <= 1]
        obj, extra = self.objective.cvxpy(user_rate)
        self._problem = cp.Problem(obj, cons + extra)
        assert self._problem.is_dcp(dpp=rates is None)
        self.build_time = time.perf_counter() - t0

    # ---------------------------------------------------------------- solve
    def solve_rates(self, rate_array, time_limit=None):
        """Optimal schedule (M, K, N) for given link rates (M, K, N) [bps/Hz], and a BlockResult.

        ``time_limit`` [s] bounds the solve: the direct HiGHS LP and column generation stop at
        it; through CVXPY it is the solver's own limit, and since CVXPY's compilation cannot be
        cut short, a solve whose predecessor in this block took longer than ``time_limit``
        (compilation included) is not started (status "time_limit", raw status "NotStarted").
        """
        r = np.maximum(np.asarray(rate_array, dtype=float), 0.0)
        if self.solver == "assignment":
            return self._solve_assignment(r)
        if self.solver == "highs":
            return self._solve_highs(r, time_limit)
        if self.solver == "colgen":
            return self._solve_colgen(r, time_limit)
        return self._solve_cvxpy(r, time_limit)

    def solve(self, trajectory, power, time_limit=None):
        """Optimal schedule for a trajectory (M, N, 2) [m] and power (M, N) [W]."""
        return self.solve_rates(channel.rates(self.scenario, trajectory, power), time_limit)

    def _solve_highs(self, r, time_limit=None):
        m, k, n = r.shape
        a, info = maxmin_lp(r, self.objective.scales(k), time_limit=time_limit, basis=self._basis)
        if "basis" in info:  # the next solve (new rates, same links) starts from this vertex
            self._basis = info["basis"]
        extras = {"raw_status": info["raw_status"], "error": info.get("error", ""),
                  "links": info["links"], "warm_start": info.get("warm_start", False)}
        if a is None:
            return None, BlockResult("schedule", "highs", status=info["status"], found=False,
                                     build_time=info["build_time"], solve_time=info["solve_time"],
                                     extras=extras)
        a = clean_schedule(a)
        ur = np.einsum("mkn,mkn->k", a, r) / n
        return a, BlockResult("schedule", "highs", status=info["status"], found=True,
                              objective=self.objective.value(ur), build_time=info["build_time"],
                              solve_time=info["solve_time"], iterations=info["iterations"],
                              extras=extras)

    def _solve_colgen(self, r, time_limit=None):
        m, k, n = r.shape
        t0 = time.perf_counter()
        a, info = maxmin_colgen(r, self.objective.scales(k), time_limit=time_limit, pool=self._pool)
        if info["status"] is Status.ITERATION_LIMIT:  # a tail (nearly identical slots): the one LP
            left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
            if left is None or left > 0:
                a_lp, res = self._solve_highs(r, left)
                if a_lp is not None:
                    res.extras["colgen"] = {"raw_status": info["raw_status"], "iterations": info["iterations"],
                                            "gap": info["gap"], "solve_time": info["solve_time"]}
                    self._pool = info["pool"]
                    return a_lp, res
        extras = {"raw_status": info["raw_status"], "error": info.get("error", ""), "links": info["links"],
                  "warm_start": bool(self._pool), "gap": info["gap"]}
        if a is None:
            return None, BlockResult("schedule", "colgen", status=info["status"], found=False,
                                     build_time=info["build_time"], solve_time=info["solve_time"], extras=extras)
        self._pool = info["pool"]
        a = clean_schedule(a)
        ur = np.einsum("mkn,mkn->k", a, r) / n
        return a, BlockResult("schedule", "colgen", status=info["status"], found=True,
                              objective=self.objective.value(ur), build_time=info["build_time"],
                              solve_time=info["solve_time"], iterations=info["iterations"], extras=extras)

    def _solve_assignment(self, r):
        t0 = time.perf_counter()
        m, k, n = r.shape
        c = self.objective.assignment_weights(k)
        wr = r * c[None, :, None]
        a = np.zeros_like(r)
        for t in range(n):
            rows, cols = linear_sum_assignment(wr[:, :, t], maximize=True)
            a[rows, cols, t] = 1.0
        a[r <= 0] = 0.0
        dt = time.perf_counter() - t0
        ur = np.einsum("mkn,mkn->k", a, r) / n
        return a, BlockResult("schedule", "assignment", objective=self.objective.value(ur),
                              build_time=0.0, solve_time=dt)

    def _solve_cvxpy(self, r, time_limit=None):
        if time_limit is not None and self.last_cvxpy_seconds is not None and self.last_cvxpy_seconds > time_limit:
            return None, BlockResult("schedule", self.solver, status=Status.TIME_LIMIT, found=False,
                                     extras={"raw_status": "NotStarted", "error": "",
                                             "predicted_seconds": self.last_cvxpy_seconds})
        t0 = time.perf_counter()
        first = self._problem is None
        m, k, n = r.shape
        rr = r.transpose(1, 0, 2).reshape(k, m * n)
        rr = rr / max(float(rr.max()), 1e-300)
        if not self.parametrized:
            self._build(rates=rr)
        else:
            if first:
                self._build()
            self._rates.value = rr
        build = time.perf_counter() - t0
        backend = "highs" if self.solver == "highs-cvxpy" else self.solver
        limit = {}
        if time_limit is not None and float(time_limit) - build < float(profile(backend).get("time_limit", np.inf)):
            limit = {"time_limit": max(float(time_limit) - build, 0.01)}
        att = solve_cvxpy(self._problem, backend, **limit)
        self.last_cvxpy_seconds = time.perf_counter() - t0
        extras = {"raw_status": att.raw_status, "error": att.error, "wall_time": att.wall_time}
        if not att.found:
            return None, BlockResult("schedule", self.solver, status=att.status, found=False,
                                     build_time=build, solve_time=att.solve_time, extras=extras)
        a = clean_schedule(np.asarray(self._alpha.value).reshape(k, m, n).transpose(1, 0, 2))
        a[r <= 0] = 0.0
        ur = np.einsum("mkn,mkn->k", a, r) / n
        return a, BlockResult("schedule", self.solver, status=att.status, found=True,
                              objective=self.objective.value(ur),
                              build_time=build, solve_time=att.solve_time,
                              iterations=att.iterations, extras=extras)


#: Above this many links (LP columns) a cold start of the direct LP is solved by HiGHS's
#: interior-point method with crossover (a vertex, as simplex gives, and a basis for the next
#: warm start) instead of HiGHS's default (dual simplex). Measured
#: at one BCD point each (2 cores, loaded): M = 5, K = 20, N = 400 (40 000 links) simplex 2.5 s,
#: IPM 5.9 s; M = 10, K = 50, N = 400 (200 000 links) simplex over 120 s (its time limit), IPM
#: with crossover 21.6 s, without 26.3 s.
HIGHS_IPM_MIN_LINKS = 50_000

#: A warm start may run at most this share of the simplex iterations of the cold solve its
#: basis descends from (and at least :data:`WARM_MIN_ITERATIONS`); one that runs longer is
#: abandoned and the LP solved cold. Most warm starts take a few hundred iterations, but after a
#: large trajectory step one can take more than a cold start does, and each of its iterations
#: costs more: at M = 5, K = 20, N = 400 (40 000 links, after a coarse run cut to 3
#: iterations) one took 39 921 iterations and 33 s where the cold solve took 13 976 and 3 s; at
#: N = 100, 4545 and 8455 iterations (0.58 and 0.65 s) against about 1750 (0.15 s) cold. An
#: iteration count, not a time, so that the schedule (and the BCD's path) does not depend on the
#: machine's speed.
WARM_ITERATION_SHARE = 1.0
WARM_MIN_ITERATIONS = 500


def maxmin_lp(r, scales, time_limit=None, options=None, basis=None):
    from ..gateway import HIGHS_LOCK

    with HIGHS_LOCK:
        return _maxmin_lp(r, scales, time_limit, options, basis)


def _maxmin_lp(r, scales, time_limit=None, options=None, basis=None):
    """The epigraph schedule LP ``max eta s.t. sum_{m,n} r_mkn a_mkn >= c_k eta N``, the per-UAV
    and per-user slot sums at most 1, ``0 <= a <= 1``, posed directly for HiGHS.

    Only links with a positive rate are variables: a link of zero rate adds nothing to any
    user's rate and only uses up capacity, so fixing it at zero keeps an optimum (exact). The
    rates are scaled to a largest value of 1 (the argmax is unchanged).

    Parameters
    ----------
    r : ndarray (M, K, N), link rates [bps/Hz], non-negative
    scales : ndarray (K,), the objective's ``c_k`` (ones for max-min, the weights for weighted-min)
    time_limit : float [s] or None, HiGHS's own time limit (the ``[highs]`` profile's by default)
    options : dict, further HiGHS options (the ``[highs]`` profile by default)
    basis : the ``info["basis"]`` of an earlier solve of an LP of the same shape (same links),
        or None; simplex then starts from it (a warm start: between BCD iterations only the
        rates change), for at most :data:`WARM_ITERATION_SHARE` of its cold solve's iterations
        before the LP is solved cold instead (``info["warm_start"]`` is then "abandoned")

    Returns
    -------
    schedule : ndarray (M, K, N) or None
    info : dict with ``status`` (:data:`uavcvx.status.HIGHS_STATUS`), ``raw_status``,
        ``iterations``, ``links`` (variables), ``build_time`` and ``solve_time`` [s],
        ``warm_start`` (True, False or "abandoned"), and ``basis`` when optimal
    """
    import highspy

    from ..gateway import silence_highs_banner
    from ..profiles import profile
    from ..status import HIGHS_STATUS, map_status

    t0 = time.perf_counter()
    m, k, n = r.shape
    live = np.flatnonzero(r.ravel() > 0)            # flat (m, k, n) indices of links with rate
    mm, kk, nn = np.unravel_index(live, r.shape)
    nl = live.size
    top = float(r.max()) if nl else 1.0
    val = r.ravel()[live] / top
    # rows: K user-rate rows, then M N per-UAV slot sums, then K N per-user slot sums
    rows = np.concatenate([kk, k + mm * n + nn, k + m * n + kk * n + nn])
    cols = np.tile(np.arange(nl), 3)
    vals = np.concatenate([val, np.ones(nl), np.ones(nl)])
    c = np.asarray(scales, dtype=float)
    rows = np.concatenate([rows, np.arange(k)])      # the eta column: -c_k in the rate rows
    cols = np.concatenate([cols, np.full(k, nl)])
    vals = np.concatenate([vals, -c])
    n_rows = k + m * n + k * n
    a_mat = sp.csc_matrix((vals, (rows, cols)), shape=(n_rows, nl + 1))
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = nl + 1, n_rows
    lp.col_cost_ = np.r_[np.zeros(nl), 1.0]
    lp.col_lower_ = np.zeros(nl + 1)
    lp.col_upper_ = np.r_[np.ones(nl), highspy.kHighsInf]
    lp.row_lower_ = np.r_[np.zeros(k), np.full(m * n + k * n, -highspy.kHighsInf)]
    lp.row_upper_ = np.r_[np.full(k, highspy.kHighsInf), np.ones(m * n + k * n)]
    lp.sense_ = highspy.ObjSense.kMaximize
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a_mat.indptr
    lp.a_matrix_.index_ = a_mat.indices
    lp.a_matrix_.value_ = a_mat.data
    silence_highs_banner()
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    opts = dict(profile("highs"))
    usable_basis = basis is not None and basis[0] == (nl, k + m * n + k * n)
    if nl > HIGHS_IPM_MIN_LINKS and not usable_basis:  # a cold start of a large LP
        # presolve finds nothing to remove in this LP and, at 800 000 links, takes over a second
        # that HiGHS's time limit does not see
        opts.update(solver="ipm", run_crossover="on", presolve="off")
    opts.update(options or {})
    if time_limit is not None:  # counted from the call: the assembly above is inside it
        left = float(time_limit) - (time.perf_counter() - t0)
        opts["time_limit"] = max(min(float(opts.get("time_limit", np.inf)), left), 1e-3)
    for key, v in opts.items():
        h.setOptionValue(key, v)
    h.passModel(lp)
    warm = False
    if usable_basis and opts.get("solver") != "ipm":
        try:
            warm = h.setBasis(basis[1]) == highspy.HighsStatus.kOk
        except Exception:  # noqa: BLE001 - a basis HiGHS refuses: start cold
            warm = False
    # the simplex iterations of the cold solve the basis descends from (None: none recorded, or
    # that solve was an interior-point one, whose count says nothing of simplex's)
    cold_its = basis[2] if warm and len(basis) > 2 else None
    limited = cold_its is not None and "simplex_iteration_limit" not in (options or {})
    if limited:
        h.setOptionValue("simplex_iteration_limit",
                         int(max(WARM_MIN_ITERATIONS, WARM_ITERATION_SHARE * cold_its)))
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    try:
        h.run()
    except Exception as exc:  # noqa: BLE001 - a backend failure is a status, not a crash
        return None, {"status": Status.ERROR, "raw_status": "exception", "error": str(exc),
                      "iterations": -1, "links": nl, "build_time": build,
                      "solve_time": time.perf_counter() - t1}
    solve_time = time.perf_counter() - t1
    raw = h.getModelStatus().name
    status = map_status(HIGHS_STATUS, raw)
    info = h.getInfo()
    its = int(info.simplex_iteration_count) + int(info.ipm_iteration_count)
    if limited and raw == "kIterationLimit":  # a warm start gone astray: solve cold
        left = None if time_limit is None else float(time_limit) - (time.perf_counter() - t0)
        if left is None or left > 0:
            a, out = _maxmin_lp(r, scales, left, options, None)
            out.update(iterations=out["iterations"] + its, solve_time=out["solve_time"] + solve_time,
                       build_time=out["build_time"] + build, warm_start="abandoned")
            return a, out
    out = {"status": status, "raw_status": raw, "iterations": its, "links": nl, "build_time": build,
           "solve_time": solve_time, "warm_start": warm}
    if status is Status.OPTIMAL:
        if warm:
            cold = cold_its
        else:
            cold = its if int(info.ipm_iteration_count) == 0 else None
        try:  # with the iterations of the cold solve it descends from (the next warm start's limit)
            out["basis"] = ((nl, n_rows), h.getBasis(), cold)
        except Exception:  # noqa: BLE001
            pass
    sol = h.getSolution()
    if status is not Status.OPTIMAL or not sol.value_valid:
        return None, out
    x = np.asarray(sol.col_value)[:nl]
    if not np.all(np.isfinite(x)):
        out["error"] = "non-finite point"
        return None, out
    a = np.zeros(r.size)
    a[live] = np.clip(x, 0.0, 1.0)
    return a.reshape(r.shape), out


#: Relative gap between the master LP's value and the Lagrangian bound at which
#: :func:`maxmin_colgen` stops (HiGHS's own optimality tolerance is 1e-7).
COLGEN_TOL = 1e-7
#: Most pricing rounds of :func:`maxmin_colgen`; a block whose column generation reaches it
#: solves the one LP instead (:meth:`ScheduleBlock.solve_rates`).
COLGEN_MAX_ROUNDS = 200


def _price(r, y):
    """One pricing round: per slot, the maximum-weight matching of UAVs to users under the
    weights ``y_k r_mkn``. Returns ``(values (N,), [(uavs, users) per slot])``, links of zero
    rate left out of each matching."""
    m, k, n = r.shape
    w = r * y[None, :, None]
    vals = np.empty(n)
    cols = []
    for t in range(n):
        rows, users = linear_sum_assignment(w[:, :, t], maximize=True)
        keep = r[rows, users, t] > 0
        rows, users = rows[keep], users[keep]
        vals[t] = float(w[rows, users, t].sum())
        cols.append((rows, users))
    return vals, cols


def maxmin_colgen(r, scales, time_limit=None, pool=None, tol=COLGEN_TOL, max_rounds=None):
    """The epigraph schedule LP of :func:`maxmin_lp`, solved exactly by column generation.

    In each slot the feasible schedules (per-UAV and per-user sums at most 1) form the
    bipartite matching polytope, whose vertices are the matchings of UAVs to users. The master
    LP (HiGHS) chooses, per slot, a convex combination (weights ``lambda``, summing to at most
    one) of the matchings generated so far, to maximise ``eta`` with ``sum_j lambda_j rho_kj >=
    c_k eta`` for every user (``rho_kj`` the rate matching ``j`` gives user ``k``): K + N rows,
    whatever M. Its duals ``y_k`` price new matchings, one maximum-weight matching per slot under
    the weights ``y_k r_mkn`` (:func:`scipy.optimize.linear_sum_assignment`); those of positive
    reduced cost join the master. With ``sum_k c_k y_k = 1`` the sum over the slots of those
    matchings' weights is an upper bound on the LP optimum (the Lagrangian dual), and the
    master's value a lower bound: the loop stops when they agree to ``tol`` (relative) or no
    matching prices out. The optimum is the LP's (the two are the same program).

    Parameters
    ----------
    r : ndarray (M, K, N), link rates [bps/Hz], non-negative
    scales : ndarray (K,), the objective's ``c_k``
    time_limit : float [s] or None; when it runs out the current master solution is returned
        (feasible, status time_limit, its gap in ``info``)
    pool : the ``info["pool"]`` of an earlier call for the same scenario size: its matchings
        start the master (with today's rates), so the earlier schedule is feasible from the
        first round (a warm start; the result is never below that schedule)
    tol, max_rounds : the stopping rule (``max_rounds`` default :data:`COLGEN_MAX_ROUNDS`)

    Returns
    -------
    schedule : ndarray (M, K, N) or None
    info : dict with ``status``, ``raw_status``, ``iterations`` (pricing rounds), ``links``
        (columns of the master), ``gap`` (relative), ``build_time``, ``solve_time`` [s] and
        ``pool`` (the matchings in use at the end)
    """
    import highspy

    from ..gateway import silence_highs_banner
    from ..status import COLGEN_STATUS, map_status

    t0 = time.perf_counter()
    max_rounds = COLGEN_MAX_ROUNDS if max_rounds is None else int(max_rounds)
    m, k, n = r.shape
    r = np.maximum(np.asarray(r, dtype=float), 0.0)
    top = float(r.max())
    c = np.asarray(scales, dtype=float)
    empty = {"iterations": 0, "links": 0, "gap": 0.0, "build_time": 0.0, "pool": []}
    if top <= 0:  # nobody can be served: the empty schedule is optimal
        return np.zeros_like(r), {"status": Status.OPTIMAL, "raw_status": "no rate", "solve_time": 0.0, **empty}
    r = r / top
    # slots with the same rates (hovering) are one class: one convexity row of capacity
    # ``count``, one matching search; identical slots would otherwise make the master's duals
    # degenerate and the loop tail off (measured: a hovering start at M = 10, K = 50 was still
    # 48 % from the bound after 60 rounds)
    flat = np.ascontiguousarray(r.transpose(2, 0, 1).reshape(n, m * k))
    _, first, group, count = np.unique(flat, axis=0, return_index=True, return_inverse=True, return_counts=True)
    group = np.asarray(group).ravel()
    g = len(first)
    rg = r[:, :, first]                                                       # (M, K, G)
    silence_highs_banner()
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    inf = highspy.kHighsInf
    none_i, none_f = np.array([], dtype=np.int32), np.array([], dtype=float)
    h.addRows(k, np.zeros(k), np.full(k, inf), 0, none_i, none_i, none_f)      # user rows >= 0
    h.addRows(g, np.full(g, -inf), count.astype(float), 0, none_i, none_i, none_f)  # class rows <= count
    h.addCol(-1.0, 0.0, inf, k, np.arange(k, dtype=np.int32), -c)              # eta (minimise -eta)
    cols = []  # (class, uavs, users) of every master column after eta
    seen = set()

    def add(new):
        starts, idx, val = [], [], []
        nz = 0
        for cl, uavs, users in new:
            order = np.argsort(users, kind="stable")
            uavs, users = uavs[order], users[order]
            key = (cl, uavs.tobytes(), users.tobytes())
            if key in seen:
                continue
            seen.add(key)
            starts.append(nz)
            idx.extend(users.tolist())
            idx.append(k + cl)
            val.extend(rg[uavs, users, cl].tolist())
            val.append(1.0)
            nz += len(users) + 1
            cols.append((cl, uavs, users))
        nc = len(starts)
        if nc:
            h.addCols(nc, np.zeros(nc), np.zeros(nc), np.full(nc, inf), nz, np.asarray(starts, dtype=np.int32),
                      np.asarray(idx, dtype=np.int32), np.asarray(val, dtype=float))

    if pool:
        add([(int(group[int(t)]), np.asarray(u, dtype=int), np.asarray(w, dtype=int)) for t, u, w in pool if int(t) < n])
    y = 1.0 / c
    y = y / float(c @ y)
    _, start = _price(rg, y)
    add([(cl, u, w) for cl, (u, w) in enumerate(start)])
    build = time.perf_counter() - t0
    deadline = None if time_limit is None else t0 + float(time_limit)
    lb, ub, rounds, raw = 0.0, np.inf, 0, "round limit"
    lam = None  # the last optimal master solution's weights, one per column then
    while True:
        if deadline is not None:
            h.setOptionValue("time_limit", max(deadline - time.perf_counter(), 1e-3))
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            raw = h.getModelStatus().name
            break
        sol = h.getSolution()
        lam = np.asarray(sol.col_value, dtype=float)[1:len(cols) + 1].copy()
        lb = float(sol.col_value[0])
        duals = np.asarray(sol.row_dual)
        yk = np.maximum(duals[:k], 0.0)
        scale = float(c @ yk)
        if scale <= 0:
            raw = "no dual weights"
            break
        vals, priced = _price(rg, yk / scale)
        ub = min(ub, float(count @ vals))
        rounds += 1
        if ub - lb <= tol * max(ub, 1e-300):
            raw = "optimal"
            break
        reduced = (vals - np.maximum(-duals[k:], 0.0) / scale) * count
        new = np.flatnonzero(reduced > tol * max(ub, 1e-300) / g)
        if not len(new):
            raw = "optimal"  # nothing prices out: the master's optimum is the LP's
            break
        if rounds >= max_rounds or (deadline is not None and time.perf_counter() >= deadline):
            raw = "round limit" if rounds >= max_rounds else "time limit"
            break
        add([(int(cl), *priced[cl]) for cl in new])
    solve_time = time.perf_counter() - t0 - build
    status = map_status(COLGEN_STATUS, raw)
    info = {"raw_status": raw, "status": status, "iterations": rounds, "links": len(cols), "build_time": build,
            "solve_time": solve_time, "classes": g,
            "gap": float((ub - lb) / ub) if np.isfinite(ub) and ub > 0 else float("nan")}
    if lam is None or status is Status.ERROR or not np.all(np.isfinite(lam)):
        return None, {**info, "pool": []}  # no master solution to keep
    # a class's matchings are laid out one after another over its slots (their weights, in
    # slots, placed end to end on [0, count)): each slot takes the one or two matchings over
    # it, as a vertex of the per-slot LP would, not the same mixture in every slot, which
    # leaves the power and trajectory steps nothing to tune per slot (measured: static
    # deployments 8-10 % lower at M = 3, K = 50 with the mixture)
    a = np.zeros((m, k, n))
    slots = [np.flatnonzero(group == cl) for cl in range(g)]
    filled = np.zeros(g)
    used = []
    for lv, (cl, uavs, users) in zip(lam, cols):
        if lv <= 0:
            continue
        lo, hi = filled[cl], filled[cl] + lv
        filled[cl] = hi
        for i in range(int(np.floor(lo)), min(int(np.ceil(hi)), count[cl])):
            share = min(hi, i + 1.0) - max(lo, float(i))
            if share > 0:
                a[uavs, users, slots[cl][i]] += share
        used.append((int(first[cl]), uavs, users))  # kept by a slot of its class
    return a, {**info, "pool": used}


def greedy_schedule(r, objective, rounds=60, step=0.5, deadline=None):
    """A feasible schedule without an LP: the stand-in when the exact schedule cannot be had in
    time (a large LP cut short by ``time_limit``).

    A linear objective takes its exact per-slot assignment. Otherwise multiplicative weights on
    the max-min LP's dual: each round gives user k the weight ``y_k / c_k`` (``c_k`` the
    objective's scales) and takes in every slot a maximum-weight assignment of UAVs to users;
    the weights of the users that round served well shrink (``y_k *= exp(-step R_k / (c_k w))``,
    ``w`` the round's largest ``R_k / c_k``). The schedule is the mean of the rounds' assignments,
    feasible as a mean of feasible ones. Cost: ``rounds`` x N assignments of size M x K.

    Parameters
    ----------
    r : ndarray (M, K, N), link rates [bps/Hz], non-negative
    objective : Objective
    rounds : int
    step : float, the weights' learning rate
    deadline : float, optional, a ``time.perf_counter()`` value: no round begins after it
        (the first always runs)

    Returns
    -------
    schedule : ndarray (M, K, N) in [0, 1], per slot at most 1 per UAV and per user
    """
    r = np.maximum(np.asarray(r, dtype=float), 0.0)
    m, k, n = r.shape
    lin = objective.assignment_weights(k)

    def assign(weights):
        a = np.zeros_like(r)
        wr = r * weights[None, :, None]
        for t in range(n):
            rows, cols = linear_sum_assignment(wr[:, :, t], maximize=True)
            keep = r[rows, cols, t] > 0
            a[rows[keep], cols[keep], t] = 1.0
        return a

    if lin is not None:
        return assign(np.asarray(lin, dtype=float))
    c = np.asarray(objective.scales(k), dtype=float)
    y = np.ones(k)
    total = np.zeros_like(r)
    done = 0
    for _ in range(int(rounds)):
        if done and deadline is not None and time.perf_counter() >= deadline:
            break
        a = assign(y / c)
        total += a
        done += 1
        got = np.einsum("mkn,mkn->k", a, r) / c
        y = y * np.exp(-step * got / max(float(got.max()), 1e-300))
        y /= y.max()
    return total / done


def optimize_schedule(scenario, trajectory, power=None, objective="min", solver="auto"):
    """Exact schedule for a given trajectory (M, N, 2) [m] and power (M, N) [W] (default p_max).

    A one-shot convenience around :class:`ScheduleBlock`; reuse a block for repeated solves.

    Returns
    -------
    schedule : ndarray, shape (M, K, N)
    result : BlockResult
    """
    q = np.asarray(trajectory, dtype=float)
    if power is None:
        power = np.full(q.shape[:2], scenario.p_max)
    return ScheduleBlock(scenario, objective, solver).solve(q, power)


def integer_schedule(scenario, trajectory, power=None, objective="min"):
    """The exact 0/1 schedule (MILP with boolean alpha, HiGHS), for measuring the integrality gap.

    Supports the epigraph and linear objectives (proportional fairness with binaries is an MINLP).
    """
    import cvxpy as cp

    obj = scenario.objective(objective)
    if obj.kind == "log":
        raise OptionsError(f"integer_schedule: objective {obj.name!r} with binaries is an MINLP; "
                           "use an epigraph or linear objective")
    q = np.asarray(trajectory, dtype=float)
    if power is None:
        power = np.full(q.shape[:2], scenario.p_max)
    r = np.maximum(channel.rates(scenario, q, power), 0.0)
    m, k, n = r.shape
    t0 = time.perf_counter()
    a = cp.Variable((k, m * n), boolean=True)
    rr = r.transpose(1, 0, 2).reshape(k, m * n)
    per_slot = sp.kron(np.ones((m, 1)), sp.eye(n), format="csc")
    ur = cp.sum(cp.multiply(rr, a), axis=1) / n
    cons = [cp.sum(a, axis=0) <= 1, a @ per_slot <= 1]
    form, extra = obj.cvxpy(ur)
    prob = cp.Problem(form, cons + extra)
    t1 = time.perf_counter()
    att = solve_cvxpy(prob, "highs")
    if not att.found:
        return None, BlockResult("schedule", "highs-milp", status=att.status, found=False,
                                 build_time=t1 - t0, solve_time=att.solve_time)
    sched = np.round(np.asarray(a.value)).reshape(k, m, n).transpose(1, 0, 2)
    val = obj.value(np.einsum("mkn,mkn->k", sched, r) / n)
    return sched, BlockResult("schedule", "highs-milp", status=att.status, objective=val,
                              build_time=t1 - t0, solve_time=att.solve_time)


def binary_schedule(schedule, tau=100):
    """Binary reconstruction of a relaxed schedule ([23] III-F).

    Each slot is split into ``tau`` sub-slots and user k of UAV m gets ``c_km[n]`` of them, with
    ``c = round(tau * alpha)`` corrected so that, in every slot, each UAV uses at most ``tau``
    sub-slots and each user is given at most ``tau`` sub-slots in all. Such counts always admit a
    sub-slot timetable in which no UAV serves two users and no user hears two UAVs at once
    (König's edge-colouring theorem for bipartite multigraphs); :func:`subslot_timetable` builds it.

    Returns
    -------
    counts : ndarray of int, shape (M, K, N)
        Sub-slots per link; ``counts / tau`` is the reconstructed schedule.
    """
    a = clean_schedule(schedule)
    tau = int(tau)
    if tau < 1:
        raise OptionsError(f"tau: expected a positive integer, got {tau}")
    target = tau * a
    c = np.rint(target).astype(int)
    m, k, n = c.shape
    for t in range(n):
        for axis in (1, 0):  # UAV sums (over users), then user sums (over UAVs)
            while True:
                sums = c[:, :, t].sum(axis=axis)
                over = np.flatnonzero(sums > tau)
                if len(over) == 0:
                    break
                i = over[0]
                excess = (c[:, :, t] - target[:, :, t])
                line = excess[i, :] if axis == 1 else excess[:, i]
                cand = np.flatnonzero((c[i, :, t] if axis == 1 else c[:, i, t]) > 0)
                j = cand[np.argmax(line[cand])]
                if axis == 1:
                    c[i, j, t] -= 1
                else:
                    c[j, i, t] -= 1
    return c


def subslot_timetable(counts_slot, tau):
    """A conflict-free sub-slot timetable for one slot's counts (M, K).

    Returns an int array (tau, M): the user UAV m serves in each sub-slot (-1 for none), such that
    UAV m serves user k in exactly ``counts_slot[m, k]`` sub-slots and no user is served by two
    UAVs in the same sub-slot. Built by bipartite edge colouring with alternating-path swaps.
    """
    c = np.asarray(counts_slot, dtype=int)
    m, k = c.shape
    if c.sum(axis=1).max(initial=0) > tau or c.sum(axis=0).max(initial=0) > tau:
        raise OptionsError("subslot_timetable: a UAV or a user has more than tau sub-slots")
    uav_col = -np.ones((m, tau), dtype=int)   # uav_col[i, colour] = user
    user_col = -np.ones((k, tau), dtype=int)  # user_col[j, colour] = uav
    for i in range(m):
        for j in range(k):
            for _ in range(c[i, j]):
                a = int(np.flatnonzero(uav_col[i] < 0)[0])   # colour free at UAV i
                b = int(np.flatnonzero(user_col[j] < 0)[0])  # colour free at user j
                if user_col[j, a] >= 0:
                    # swap colours a/b along the alternating path starting at user j
                    col, other = a, b
                    edges = []
                    side_user = True
                    node = j
                    while True:
                        if side_user:
                            nxt = user_col[node, col]
                            if nxt < 0:
                                break
                            edges.append((nxt, node, col))
                            node, side_user = nxt, False
                        else:
                            nxt = uav_col[node, col]
                            if nxt < 0:
                                break
                            edges.append((node, nxt, col))
                            node, side_user = nxt, True
                        col = other if col == a else a
                    for (u, w, cc) in edges:
                        uav_col[u, cc] = -1
                        user_col[w, cc] = -1
                    for (u, w, cc) in edges:
                        nc = b if cc == a else a
                        uav_col[u, nc] = w
                        user_col[w, nc] = u
                uav_col[i, a] = j
                user_col[j, a] = i
    return uav_col.T.copy()
