"""Direct non-convex blocks (the seed paper's approach), solved by IPOPT (through CasADi,
:mod:`uavcvx.blocks.ipopt`) or SciPy ``trust-constr``.

For a fixed schedule the exact user rates are optimised over the trajectory, the power, or both:

.. math::
    \\max\\ f\\big(R_1(Q, P), \\dots, R_K(Q, P)\\big) \\ \\text{s.t.}\\
    \\|q_m[n+1] - q_m[n]\\|^2 \\le S_{max}^2,\\ \\|q_m[n] - q_j[n]\\|^2 \\ge d_{min}^2,\\
    q_m[1] = q_m[N],\\ 0 \\le p \\le P_{max}

The epigraph objectives through an epigraph variable (``R_k - c_k eta >= 0``), the smooth ones
(linear, log) directly, with their gradient and curvature from :mod:`uavcvx.objectives`.
Periodicity is a ``LinearConstraint``, speed and collision are ``NonlinearConstraint`` s with
sparse analytic Jacobians, and every Hessian is exact and sparse: rates depend on one slot's
positions and powers only, so their Hessians are block diagonal over slots; for ``pf`` the
objective Hessian is applied as a ``LinearOperator`` (block-diagonal part plus a low-rank term),
never formed densely. In the joint trajectory-and-power solve the trajectory-power cross terms of
the Hessian are omitted (the q-q and p-p blocks are exact); the gradients are exact throughout.
"""
from __future__ import annotations

import threading
import time
from contextlib import contextmanager

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.optimize import LinearConstraint, NonlinearConstraint, OptimizeResult, minimize
from scipy.sparse.linalg import LinearOperator

from .. import channel, interrupt
from ..status import TRUST_CONSTR_STATUS, Status, map_status
from ..derivatives import Internal, RateModel, blocks_to_sparse_p, blocks_to_sparse_q
from ..gateway import call_backend
from ..profiles import less_time_spent, profile
from ..quiet import quiet_warnings
from .base import BlockResult, back_to_feasible

__all__ = ["NonconvexProblem", "NonconvexTrajectoryBlock", "NonconvexPowerBlock",
           "NonconvexJointBlock", "NonconvexFullBlock", "FULL_MAX_LINKS", "NLP_SOLVERS", "DEFAULT_NLP_SOLVER", "check_nlp_solver",
           "AUGMENTED_ORDERING", "FACTORISATION_MARGIN", "augmented_system_ordering"]

#: SuperLU's settings for the augmented systems ``[[I, A^T], [A, 0]]`` that trust-constr's
#: projections factorise at every iteration (``A`` the constraints' Jacobian): the minimum-degree
#: ordering of ``A^T + A``, with SuperLU's partial pivoting. SciPy's ``factorized`` takes
#: SuperLU's default, COLAMD, a column ordering blind to the system's symmetric structure; with
#: the dense epigraph rows of the max-min objective, one factorisation of a 7-UAV, 36-user,
#: 400-slot trajectory NLP (a 53 252-row system) took 54 s with it against 3.9-4.8 s with this
#: one (at M = 5, K = 20, N = 400 and a variable altitude: 1.15 s against 0.36 s; at M = 2,
#: K = 6, N = 180, where the probe below keeps COLAMD: 4 ms against 15 ms). SuperLU's symmetric
#: mode (diagonal pivots preferred, threshold 0.1) made the first of those 53 252-row systems
#: faster still (0.31 s) but later ones of the same run slower (11.7 s each): not used.
AUGMENTED_ORDERING = {"permc_spec": "MMD_AT_PLUS_A"}
#: SuperLU's own default settings (COLAMD, partial pivoting), the alternative on small systems.
DEFAULT_ORDERING = {}
#: A run's first factorisation that takes less than this [s] with :data:`AUGMENTED_ORDERING` is
#: repeated with :data:`DEFAULT_ORDERING`, and the run keeps the one with the smaller factors
#: (its Jacobian's sparsity, so the systems' pattern, is the same at every iteration).
PROBE_SECONDS = 0.02
#: Inside a run with a deadline, a factorisation is started only if this many times the run's
#: longest factorisation so far still fits before it. The systems of one run share their
#: pattern but not their values, and SuperLU's pivoting follows the values: in a 7-UAV, 36-user,
#: 400-slot trajectory NLP (a variable altitude) the first took 3.9 s and the second 7.8 s,
#: which ran a 20 s limit to 23.5 s when the second was predicted from the first alone.
FACTORISATION_MARGIN = 2.0
_ordering = {"lock": threading.Lock(), "users": 0, "saved": None}
_run = threading.local()  # this thread's trust-constr run: deadline, longest factorisation, ordering
#: the longest factorisation [s] timed in this process for each system shape: a block's next
#: trust-constr call factorises systems of the shape its last one did, so its first
#: factorisation is predicted from those (at a 20 s limit, an unpredicted first one of 5.4 s,
#: after 19.7 s, ran the solve to 25.4 s)
_longest_by_shape = {}


class _OutOfTime(Exception):
    """A factorisation that would end after the run's deadline was not started."""


def _factorized(a):
    """``scipy.sparse.linalg.factorized`` with SuperLU under the run's ordering (at its first
    factorisation: :data:`AUGMENTED_ORDERING`, on small systems against :data:`DEFAULT_ORDERING`
    by the size of the factors): a solve function. Inside a trust-constr run with a deadline
    (:func:`augmented_system_ordering`), a factorisation predicted (from the run's previous one)
    to end after it is not started (:data:`FACTORISATION_MARGIN` times the longest so far of the
    run, or of any earlier system of the same shape): :class:`_OutOfTime` ends the run at its
    last iterate."""
    run = getattr(_run, "state", None) or {"deadline": np.inf, "longest": 0.0, "ordering": None}
    shape = tuple(a.shape)
    longest = max(run["longest"], _longest_by_shape.get(shape, 0.0))
    if time.perf_counter() + FACTORISATION_MARGIN * longest > run["deadline"]:
        raise _OutOfTime
    a = sp.csc_matrix(a)
    t0 = time.perf_counter()
    if run["ordering"] is not None:
        lu = sla.splu(a, **run["ordering"])
    else:
        lu, run["ordering"] = sla.splu(a, **AUGMENTED_ORDERING), AUGMENTED_ORDERING
        if time.perf_counter() - t0 < PROBE_SECONDS:
            other = sla.splu(a, **DEFAULT_ORDERING)
            if other.L.nnz + other.U.nnz < lu.L.nnz + lu.U.nnz:
                lu, run["ordering"] = other, DEFAULT_ORDERING
    took = time.perf_counter() - t0
    run["longest"] = max(run["longest"], took)
    _longest_by_shape[shape] = max(_longest_by_shape.get(shape, 0.0), took)
    return lu.solve


@contextmanager
def augmented_system_ordering(deadline=np.inf):
    """Within it, ``scipy.sparse.linalg.factorized`` (which trust-constr's projections call; no
    option reaches it) factorises with :data:`AUGMENTED_ORDERING`. The same LU with partial
    pivoting under another ordering: the solves agree to rounding. Counted across threads, so
    the original is back once the last user leaves. ``deadline`` (a ``time.perf_counter()``
    value) holds for this thread's factorisations (see :func:`_factorized`)."""
    _run.state = {"deadline": float(deadline), "longest": 0.0, "ordering": None}
    with _ordering["lock"]:
        if _ordering["users"] == 0:
            _ordering["saved"] = sla.factorized
            sla.factorized = _factorized
        _ordering["users"] += 1
    try:
        yield
    finally:
        _run.state = None
        with _ordering["lock"]:
            _ordering["users"] -= 1
            if _ordering["users"] == 0:
                sla.factorized = _ordering["saved"]
                _ordering["saved"] = None


#: Relative margin inside the speed and collision limits for the NLP (its constraints are met
#: only to the solver's tolerance).
NLP_MARGIN = 1e-4

#: One unit of constraint value in the NLP, as a fraction of the constraint's natural size
#: (the squared step limit, the squared separation, the starting minimum rate). trust-constr's
#: interior-point method starts every slack at max(1, -1.5 c(x0)), so with this scaling a
#: feasible start begins at most 0.1% outside its constraints instead of being pulled far from
#: them.
SLACK_UNIT = 1e-3


def _squared_norms(dmat, lo, hi, comps=2):
    """``lo <= ||(dmat x)_i||^2 <= hi`` for each run of ``comps`` consecutive rows of ``dmat``,
    with its sparse Jacobian and exact (constant-structure) Hessian.

    The constraint is posed as ``||(dmat x)_i||^2 / scale`` within ``[lo, hi] / scale``, with
    ``scale`` a small fraction (:data:`SLACK_UNIT`) of the finite bound.
    """
    scale = SLACK_UNIT * float(hi if np.isfinite(hi) else lo)
    dmat = dmat / np.sqrt(scale)
    lo, hi = lo / scale, hi / scale
    count = dmat.shape[0] // comps
    rows = np.repeat(np.arange(count), comps)
    cols = np.arange(comps * count)

    def fun(x):
        return np.sum((dmat @ x).reshape(count, comps) ** 2, axis=1)

    def jac(x):
        return sp.csr_matrix((2 * (dmat @ x), (rows, cols)), shape=(count, comps * count)) @ dmat

    def hess(x, v):
        return dmat.T @ sp.diags(np.repeat(2.0 * np.asarray(v), comps)) @ dmat

    return NonlinearConstraint(fun, lo, hi, jac=jac, hess=hess)



def stop_reason(deadline):
    """Why an NLP solver should stop at this iteration: Status.INTERRUPTED after Ctrl-C,
    Status.TIME_LIMIT once ``deadline`` (a ``time.perf_counter()`` value) has passed, else None."""
    if interrupt.requested():
        return Status.INTERRUPTED
    if time.perf_counter() > deadline:
        return Status.TIME_LIMIT
    return None


class NonconvexProblem:
    """The exact-rate NLP over the trajectory and/or the power, for a fixed schedule.

    Parameters
    ----------
    scenario : Scenario
    objective : str or Objective (:mod:`uavcvx.objectives`)
    schedule : ndarray (M, K, N)
    trajectory : ndarray (M, N, 2) [m], the current trajectory (fixed if not optimised)
    power : ndarray (M, N) [W], the current power (fixed if not optimised)
    variables : tuple of "q", "p" and "a" (the schedule; IPOPT only, :class:`NonconvexFullBlock`)
    """

    def __init__(self, scenario, objective, schedule, trajectory, power, variables=("q",)):
        self.sc = scenario
        self.objective = scenario.objective(objective)
        self.iu = Internal.of(scenario)
        self.a = np.asarray(schedule, dtype=float)
        self.q0 = self.iu.q_in(trajectory)
        self.p0 = np.clip(np.asarray(power, dtype=float) / scenario.p_max, 0.0, 1.0)
        self.use_q = "q" in variables
        self.use_p = "p" in variables
        self.use_a = "a" in variables
        m, n = scenario.n_uavs, scenario.n_slots
        self.dim = self.q0.shape[-1]  # 2, or 3 with the altitude
        self.nq = self.dim * m * n if self.use_q else 0
        self.np_ = m * n if self.use_p else 0
        #: schedule variables (M K N, after the positions and powers) of the full block
        self.na = self.a.size if self.use_a else 0
        self.epi = self.objective.epigraph
        self.size = self.nq + self.np_ + self.na + (1 if self.epi else 0)
        self._cache_x = None
        r0 = self.objective.value(self.rates(self.pack(eta=0.0))) if self.epi else 1.0
        #: the epigraph start, just below the current minimum rate, and the rate constraints'
        #: scale (one unit of slack = SLACK_UNIT of that rate)
        self.eta0 = r0 * (1.0 - SLACK_UNIT)
        self.rate_scale = 1.0 / (SLACK_UNIT * max(r0, 1e-9))

    # ------------------------------------------------------------------ packing
    def pack(self, q=None, p=None, eta=None):
        parts = []
        if self.use_q:
            parts.append((self.q0 if q is None else q).ravel())
        if self.use_p:
            parts.append((self.p0 if p is None else p).ravel())
        if self.use_a:
            parts.append(self.a.ravel())
        if self.epi:
            parts.append([eta if eta is not None else 0.0])
        return np.concatenate(parts)

    def unpack_schedule(self, x):
        """The schedule (M, K, N) of ``x``: its schedule variables (the full block), or the
        fixed one."""
        if not self.use_a:
            return self.a
        lo = self.nq + self.np_
        return np.asarray(x[lo:lo + self.na], dtype=float).reshape(self.a.shape)

    def unpack(self, x):
        m, n = self.sc.n_uavs, self.sc.n_slots
        q = x[:self.nq].reshape(m, n, self.dim) if self.use_q else self.q0
        p = x[self.nq:self.nq + self.np_].reshape(m, n) if self.use_p else self.p0
        eta = x[-1] if self.epi else None
        return q, p, eta

    def model(self, x):
        if self._cache_x is None or not np.array_equal(x, self._cache_x):
            q, p, _ = self.unpack(x)
            self._cache_model = RateModel(self.iu, q, p, self.a)
            self._cache_x = np.array(x, copy=True)
        return self._cache_model

    # ------------------------------------------------------------------ rates and derivatives
    def rates(self, x):
        return self.model(x).user_rates()

    def rate_jac(self, x):
        """dR_k/dx for the (q, p) part, shape (K, nq + np)."""
        rm = self.model(x)
        k = self.sc.n_users
        parts = []
        if self.use_q:
            parts.append(rm.grad_q().reshape(k, -1))
        if self.use_p:
            parts.append(rm.grad_p().reshape(k, -1))
        return np.hstack(parts)

    def rate_hess(self, x, weights):
        """Hessian of sum_k weights_k R_k in (q, p) as a sparse matrix (q-p cross terms omitted)."""
        rm = self.model(x)
        mats = []
        if self.use_q:
            mats.append(blocks_to_sparse_q(rm.hess_q_blocks(weights)))
        if self.use_p:
            mats.append(blocks_to_sparse_p(rm.hess_p_blocks(weights)))
        h = sp.block_diag(mats, format="csr")
        if self.epi:
            h = sp.block_diag([h, sp.csr_matrix((1, 1))], format="csr")
        return h

    def _pad(self, g):
        return np.concatenate([g, [0.0]]) if self.epi else g

    # ------------------------------------------------------------------ objective
    def fun(self, x):
        if self.epi:
            return -x[-1]
        r = self.rates(x)
        if self.objective.kind == "log":  # the log of a tiny rate, not -inf, inside the solver
            r = np.maximum(r, 1e-300)
        return -self.objective.value(r)

    def grad(self, x):
        if self.epi:
            g = np.zeros(self.size)
            g[-1] = -1.0
            return g
        return self._pad(-self.objective.linearise(self.rate_jac(x), self.rates(x)))

    def hess(self, x):
        """Hessian of ``-f(R(x))``: ``-sum_k f'_k H_k - J' diag(f'') J``; the second term (the
        objective's curvature, zero for the linear kinds) is applied as a low-rank operator."""
        if self.epi:
            return sp.csr_matrix((self.size, self.size))
        r = self.rates(x)
        hb = self.rate_hess(x, self.objective.gradient(r))
        jr = self.objective.curvature_root(self.rate_jac(x), r)
        if jr is None:
            return -hb
        nv = self.nq + self.np_

        def mv(v):
            v = np.ravel(v)
            out = -(hb @ v)
            out[:nv] += jr.T @ (jr @ v[:nv])
            return out

        return LinearOperator((self.size, self.size), matvec=mv, dtype=float)

    # ------------------------------------------------------------------ constraints
    def constraints(self):
        cons = []
        sc, iu = self.sc, self.iu
        m, n, k = sc.n_uavs, sc.n_slots, sc.n_users
        if self.epi:
            f = self.rate_scale

            c_k = self.objective.scales(k)

            def c_rate(x):
                return f * (self.rates(x) - c_k * x[-1])

            def j_rate(x):
                return sp.csr_matrix(f * np.hstack([self.rate_jac(x), -c_k[:, None]]))

            def h_rate(x, v):
                return self.rate_hess(x, f * np.asarray(v))

            cons.append(NonlinearConstraint(c_rate, 0.0, np.inf, jac=j_rate, hess=h_rate))
        if self.use_q:
            nv = self.size
            dim = self.dim
            idx = lambda j, t, d: (j * n + t) * dim + d  # noqa: E731
            # speed: ||q_{n+1} - q_n||^2 <= S^2 (horizontal)
            rows, cols, vals = [], [], []
            r = 0
            for j in range(m):
                for t in range(n - 1):
                    for d in range(2):
                        rows += [2 * r + d, 2 * r + d]
                        cols += [idx(j, t + 1, d), idx(j, t, d)]
                        vals += [1.0, -1.0]
                    r += 1
            dmat = sp.csr_matrix((vals, (rows, cols)), shape=(2 * r, nv))  # step components
            s2 = (iu.max_step * (1 - NLP_MARGIN)) ** 2
            cons.append(_squared_norms(dmat, -np.inf, s2))
            # periodicity
            rows, cols, vals = [], [], []
            for j in range(m):
                for d in range(dim):
                    rows += [dim * j + d] * 2
                    cols += [idx(j, 0, d), idx(j, n - 1, d)]
                    vals += [1.0, -1.0]
            cons.append(LinearConstraint(sp.csr_matrix((vals, (rows, cols)), shape=(dim * m, nv)), 0.0, 0.0))
            if dim == 3:
                # climb |h_{n+1} - h_n| <= max_climb and the altitude range, in units of SLACK_UNIT
                # of their own size (as the other constraints)
                jj, tt = np.meshgrid(np.arange(m), np.arange(n - 1), indexing="ij")
                r_ = np.arange(m * (n - 1))
                climb = iu.max_climb * (1 - NLP_MARGIN)
                f = 1.0 / (SLACK_UNIT * climb)
                cm = sp.csr_matrix((np.r_[np.full(len(r_), f), np.full(len(r_), -f)],
                                    (np.r_[r_, r_], np.r_[idx(jj, tt + 1, 2).ravel(), idx(jj, tt, 2).ravel()])),
                                   shape=(len(r_), nv))
                cons.append(LinearConstraint(cm, -climb * f, climb * f))
                span = iu.h_max - iu.h_min
                f = 1.0 / (SLACK_UNIT * span)
                hc = idx(*np.meshgrid(np.arange(m), np.arange(n), indexing="ij"), 2).ravel()
                hm = sp.csr_matrix((np.full(m * n, f), (np.arange(m * n), hc)), shape=(m * n, nv))
                cons.append(LinearConstraint(hm, (iu.h_min + NLP_MARGIN * span) * f, (iu.h_max - NLP_MARGIN * span) * f))
            # collision
            pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
            if pairs and iu.d_min > 0:
                rows, cols, vals = [], [], []
                r = 0
                for (i, j) in pairs:
                    for t in range(n):
                        for d in range(dim):  # 3-D separation with a variable altitude
                            rows += [dim * r + d, dim * r + d]
                            cols += [idx(i, t, d), idx(j, t, d)]
                            vals += [1.0, -1.0]
                        r += 1
                cmat = sp.csr_matrix((vals, (rows, cols)), shape=(dim * r, nv))
                d2 = (iu.d_min * (1 + NLP_MARGIN)) ** 2
                cons.append(_squared_norms(cmat, d2, np.inf, comps=dim))
        return cons

    def bounds(self):
        """The power limits ``0 <= p <= 1`` (units of P_max) as a scaled ``LinearConstraint``
        (one unit of its slack is SLACK_UNIT of P_max; trust-constr would start the slack of a
        plain bound at a whole P_max), or None without power variables."""
        if not self.use_p:
            return None
        rows = np.arange(self.np_)
        a = sp.csr_matrix((np.full(self.np_, 1.0 / SLACK_UNIT), (rows, self.nq + rows)),
                          shape=(self.np_, self.size))
        return LinearConstraint(a, 0.0, 1.0 / SLACK_UNIT)

    # ------------------------------------------------------------------ solve
    def variable_scale(self):
        """Per-variable scale ``d`` of the solver's variables ``z = x / d``: positions in units of
        the largest step per slot (so trust-constr's spherical trust region measures motion in
        steps), altitudes in units of the largest climb per slot, powers in units of P_max, the epigraph variable in rate units."""
        d = np.ones(self.size)
        d[:self.nq] = self.iu.max_step
        if self.dim == 3:  # altitudes in units of the largest climb per slot
            d[2:self.nq:3] = self.iu.max_climb
        return d

    def solve(self, initial_radius=None, **overrides):
        """Run trust-constr from the current point; returns ``(q [m], p [W], info)``.

        ``initial_radius`` is in the solver's scaled variables (steps for the trajectory).
        ``time_limit`` [s] (an override) ends the run at the first iteration after it, as
        Ctrl-C does (through trust-constr's callback; ``info["stopped"]`` says which)."""
        if self.use_a:
            raise ValueError("trust-constr: the schedule is not a variable of its model (IPOPT only)")
        d = self.variable_scale()
        x0 = self.pack()
        if self.epi:
            x0[-1] = self.eta0
        opts = profile("trust_constr")
        opts["sparse_jacobian"] = True
        limit = overrides.pop("time_limit", None)
        opts.update(overrides)
        deadline = np.inf if limit is None else time.perf_counter() + float(limit)
        stopped, last = [], {"x": x0 / d, "state": None}

        def stop_check(xk, state):  # True ends trust-constr (its status 3)
            last.update(x=np.array(xk, dtype=float), state=state)
            why = stop_reason(deadline)
            if why is not None:
                stopped.append(why)
            return why is not None
        if initial_radius is not None:
            opts["initial_tr_radius"] = float(initial_radius)
        dm = sp.diags(d)

        def scale_hess(h):
            if isinstance(h, LinearOperator):
                return LinearOperator(h.shape, matvec=lambda v: d * (h @ (d * np.ravel(v))), dtype=float)
            return dm @ h @ dm

        def nonlinear(c):
            return NonlinearConstraint(lambda z: c.fun(d * z), c.lb, c.ub,
                                       jac=lambda z: c.jac(d * z) @ dm,
                                       hess=lambda z, v: scale_hess(c.hess(d * z, v)))

        b = self.bounds()
        cons = [LinearConstraint(c.A @ dm, c.lb, c.ub) if isinstance(c, LinearConstraint) else nonlinear(c)
                for c in self.constraints() + ([b] if b is not None else [])]
        try:
            with quiet_warnings(), augmented_system_ordering(deadline):
                res = minimize(lambda z: self.fun(d * z), x0 / d, method="trust-constr",
                               jac=lambda z: d * self.grad(d * z), hess=lambda z: scale_hess(self.hess(d * z)),
                               constraints=cons, options=opts, callback=stop_check)
        except _OutOfTime:  # as the callback's stop (status 3), one factorisation sooner
            stopped.append(Status.TIME_LIMIT)
            st = last["state"]
            res = OptimizeResult(x=last["x"], status=3, message="time limit (before a factorisation)",
                                 nit=int(getattr(st, "nit", 0)),
                                 optimality=float(getattr(st, "optimality", np.inf)),
                                 constr_violation=float(getattr(st, "constr_violation", np.inf)))
        x = d * res.x
        q, p, _ = self.unpack(x)
        q = q.copy()
        q[:, -1] = q[:, 0]
        info = {"status": int(res.status), "message": str(res.message), "nit": int(res.nit),
                "optimality": float(res.optimality), "constr_violation": float(res.constr_violation),
                "x": x, "stopped": stopped[0] if stopped else None}
        return self.iu.q_out(q), np.clip(p, 0.0, 1.0) * self.sc.p_max, info


#: The NLP solvers of the non-convex blocks: name -> how a call is made. "ipopt" (through
#: CasADi, exact second derivatives by automatic differentiation, :mod:`uavcvx.blocks.ipopt`)
#: and "trust-constr" (SciPy, the project's analytic derivatives).
NLP_SOLVERS = ("ipopt", "trust-constr")
#: The default NLP solver of ``method="nonconvex"`` and of the hybrid polish (see the README:
#: on the sca_baselines and sca_vs_nonconvex grids it is faster and ends higher).
DEFAULT_NLP_SOLVER = "ipopt"
#: IPOPT statuses whose last iterate the block still returns (shortened to a feasible point,
#: then checked by the driver against the exact constraints and objective like any step), as
#: trust-constr's iterate at its iteration limit is (status 0, "inaccurate"): an iteration or
#: time limit, or a stall. The result keeps the status and records ``kept_iterate``.
LAST_ITERATE_KEPT = (Status.ITERATION_LIMIT, Status.TIME_LIMIT, Status.STALLED)


def check_nlp_solver(name):
    """``name`` if it is a known NLP solver that can run here, else OptionsError."""
    from ..errors import OptionsError

    if name not in NLP_SOLVERS:
        raise OptionsError(f"nlp_solver: expected one of {', '.join(NLP_SOLVERS)}, got {name!r}")
    if name == "ipopt":
        from .ipopt import casadi_available

        if not casadi_available():
            raise OptionsError("nlp_solver: 'ipopt' needs CasADi (pip install casadi)")
    return name


def other_nlp_solver(name):
    """The NLP solver a failing ``name`` falls back to (the other one, if it can run here)."""
    alt = "trust-constr" if name == "ipopt" else "ipopt"
    if alt == "ipopt":
        from .ipopt import casadi_available

        if not casadi_available():
            return None
    return alt


class _NonconvexBlock:
    variables: tuple = ()
    block = ""
    #: the NLP solvers that can solve this block
    nlp_solvers = NLP_SOLVERS
    #: the driver's retries with a smaller trust region: none, both NLP solvers adapt their own
    #: steps from the region they are given, and a restart with a smaller one repeats much the
    #: same run; a failing call falls back to the other NLP solver instead
    shrink_retries = 0
    #: a profile table whose IPOPT settings go over ``[ipopt]`` for this block (None: none)
    ipopt_profile = None

    def __init__(self, scenario, objective="min", nlp_solver=DEFAULT_NLP_SOLVER, ipopt_derivatives="ad"):
        self.scenario = scenario
        #: the scenario the NLP is built on: ``scenario`` with its channel's
        #: :meth:`~uavcvx.channels.Channel.smoothed` gain (the same scenario for free space). The
        #: returned point's feasibility and objective are the scenario's own.
        smooth = scenario.channel.smoothed()
        self.nlp_scenario = scenario if smooth is scenario.channel else scenario.replace(channel=smooth)
        self.objective = scenario.objective(objective)
        #: the driver passes this block its own solver (never the SCA backend)
        self.own_backend = check_nlp_solver(nlp_solver or DEFAULT_NLP_SOLVER)
        #: IPOPT's rate derivatives: CasADi's automatic ones, slot-wise ("ad") or of the whole
        #: expression ("ad-whole"), or the analytic ones as callbacks ("analytic";
        #: :data:`uavcvx.blocks.ipopt.DERIVATIVES`)
        from .ipopt import check_derivatives  # (ipopt imports this module)

        self.ipopt_derivatives = check_derivatives(ipopt_derivatives)
        self._ipopt = None  # the compiled IPOPT model, built at the first call

    def _run_ipopt(self, prob, radius, options, started=None, fix_schedule=False):
        """IPOPT on ``prob``; a ``max_wall_time`` in ``options`` counts from ``started``
        (default: now), so building the model (CasADi, the first call of a run) is inside it."""
        from .ipopt import IpoptModel

        started = time.perf_counter() if started is None else started

        options = dict(options or {})
        wall = options.pop("max_wall_time", None)  # a per-call limit: no new model needed
        own = profile(self.ipopt_profile) if self.ipopt_profile else {}
        if options:  # a one-off model with other settings; the cached one stays as it is
            model = IpoptModel(prob, {**own, **options}, derivatives=self.ipopt_derivatives)
        else:
            if self._ipopt is None:
                self._ipopt = IpoptModel(prob, own or None, derivatives=self.ipopt_derivatives)
            model = self._ipopt
        if wall is not None:
            wall = max(float(wall) - (time.perf_counter() - started), 0.0)
        info = model.solve(prob, radius=radius, time_limit=wall, fix_schedule=fix_schedule)
        x = info["x"]
        if prob.use_a:  # the full block: its schedule, clipped to the schedule's exact limits
            from .scheduling import clean_schedule

            info["schedule"] = clean_schedule(prob.unpack_schedule(x))
        q, p, _ = prob.unpack(x)
        q = q.copy()
        q[:, -1] = q[:, 0]
        return prob.iu.q_out(q), np.clip(p, 0.0, 1.0) * self.scenario.p_max, info

    def solve(self, trajectory, power, schedule, radius=None, backend=None, options=None, fix_schedule=False):
        """Solve the block's NLP from the current point with ``backend`` ("ipopt" or
        "trust-constr"; default: the block's own).

        ``fix_schedule`` (the full block only): the schedule held at ``schedule``
        (:meth:`IpoptModel.solve`); see :meth:`NonconvexFullBlock.schedule_fixed`.

        ``radius`` (m for the trajectory, fraction of p_max for the power) is, in the solver's
        scaled variables (steps of V_max delta_t for positions, units of P_max for powers),
        trust-constr's initial trust radius, and the half-width of IPOPT's box about the start.
        Returns the new value (trajectory [m], power [W], or both as a tuple for the joint
        block) and a BlockResult whose ``objective`` is the exact objective at the returned
        point, and whose ``extras`` hold the solver's raw status and, for trust-constr, its
        optimality (KKT) residual and constraint violation.
        """
        backend = backend or self.own_backend
        if backend not in self.nlp_solvers:  # an SCA backend name passed by mistake: refuse loudly
            from ..errors import OptionsError

            raise OptionsError(f"{type(self).__name__}: backend must be an NLP solver "
                               f"({', '.join(self.nlp_solvers)}), got {backend!r}")
        t0 = time.perf_counter()
        prob = NonconvexProblem(self.nlp_scenario, self.objective, schedule, trajectory, power, self.variables)
        if radius is not None and self.variables == ("q",):
            radius = float(radius) / self.scenario.max_step  # metres -> steps (solver units)
        build = time.perf_counter() - t0
        holder = {}

        def run():
            if backend == "ipopt":
                q, p, info = self._run_ipopt(prob, radius, options, started=t0, fix_schedule=fix_schedule)
                status = info["status"]
            else:
                q, p, info = prob.solve(initial_radius=radius, **(less_time_spent(options, t0) or {}))
                info["raw_status"] = info["status"]
                status = info["stopped"] or map_status(TRUST_CONSTR_STATUS, info["status"])
            holder.update(q=q, p=p, info=info)
            return info["x"], status, info["nit"]

        x, att = call_backend(backend, run)
        kept = (x is None and backend == "ipopt" and att.status in LAST_ITERATE_KEPT and "info" in holder
                and np.all(np.isfinite(holder["info"]["x"])))
        if x is None and not kept:
            return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras={"error": att.error})
        q, p, info = holder["q"], holder["p"], holder["info"]
        if kept:
            info["kept_iterate"] = True
        a = info.get("schedule", schedule)
        q, p, frac = back_to_feasible(self.scenario, trajectory, power, q, p, a)
        info["feasible_fraction"] = frac
        if frac < 1.0 and att.status is Status.OPTIMAL:  # stopped outside the feasible set: shortened
            att.status = Status.INACCURATE
        obj = self.objective.value(channel.user_rates(self.scenario, q, p, a))
        extras = {k: v for k, v in info.items() if np.isscalar(v) and k != "status"}
        if self.nlp_scenario is not self.scenario:
            extras["model_gap"] = self.model_gap(trajectory, power, schedule, q, p, a, obj)
        value = {("q",): q, ("p",): p, ("q", "p"): (q, p)}.get(self.variables, (q, p, a))
        return value, BlockResult(self.block, backend, att.status, True, objective=obj,
                                  build_time=build, solve_time=att.solve_time,
                                  iterations=att.iterations, extras=extras)

    def model_gap(self, q0, p0, a0, q, p, a, objective=None):
        """How far the NLP's smoothed objective can misjudge the step from ``(q0, p0, a0)`` to
        ``(q, p, a)``: ``|f(x0) - f_s(x0)| + |f(x) - f_s(x)|``, with ``f`` the objective under the
        scenario's gain and ``f_s`` under the smoothed one (:attr:`nlp_scenario`). A step that
        is optimal for ``f_s`` changes ``f`` by at least minus this much; a decrease within it is
        the smoothing's resolution, not a failed solve (:meth:`uavcvx.bcd.BCDDriver._try_block`
        counts such a step as converged). Zero when the NLP uses the scenario's own gain."""
        if self.nlp_scenario is self.scenario:
            return 0.0
        value = lambda sc, qq, pp, aa: self.objective.value(channel.user_rates(sc, qq, pp, aa))  # noqa: E731
        f = value(self.scenario, q, p, a) if objective is None else objective
        return float(abs(value(self.scenario, q0, p0, a0) - value(self.nlp_scenario, q0, p0, a0))
                     + abs(f - value(self.nlp_scenario, q, p, a)))


class NonconvexTrajectoryBlock(_NonconvexBlock):
    """The trajectory block in its exact non-convex form (IPOPT or trust-constr)."""

    variables = ("q",)
    block = "trajectory"


class NonconvexPowerBlock(_NonconvexBlock):
    """The power block in its exact non-convex form (IPOPT or trust-constr), powers bounded in
    [0, P_max]."""

    variables = ("p",)
    block = "power"


class NonconvexJointBlock(_NonconvexBlock):
    """Trajectory and power together in one NLP (used by the hybrid polish,
    :meth:`uavcvx.bcd.BCDDriver.polish`)."""

    variables = ("q", "p")
    block = "joint"


#: Largest M K N for which the full block (:class:`NonconvexFullBlock`) is used by default
#: (``solve(full_polish=None)``); above it the NLP's schedule variables make the polish heavier
#: than the run it polishes.
FULL_MAX_LINKS = 20_000


class NonconvexFullBlock(_NonconvexBlock):
    """The schedule with the trajectory (and the power) in one NLP, IPOPT only.

    BCD's blocks stop at a point where each block is optimal with the others fixed; with the
    max-min objective such a point need not be stationary for the whole problem (the schedule
    LP's optimum is degenerate: every user's rate is equal, and its multipliers are not unique),
    and one NLP over all the variables from that point goes on. Its value is
    ``(trajectory [m], power [W], schedule (M, K, N))``, the schedule clipped to its limits
    (:func:`~uavcvx.blocks.scheduling.clean_schedule`). The derivatives are CasADi's automatic
    ones: slot-wise ("ad"), or of the whole expression when ``ipopt_derivatives="ad-whole"`` (the
    analytic callbacks have no schedule part, so "analytic" gives "ad" here).
    """

    block = "full"
    nlp_solvers = ("ipopt",)
    #: ``[ipopt_full]`` over ``[ipopt]``: a higher iteration cap (from sca's end points the NLP
    #: climbs far; see solvers/profiles.toml)
    ipopt_profile = "ipopt_full"

    def __init__(self, scenario, objective="min", power=True, ipopt_derivatives="ad"):
        super().__init__(scenario, objective, "ipopt", "ad-whole" if ipopt_derivatives == "ad-whole" else "ad")
        self.variables = ("q", "p", "a") if power else ("q", "a")

    def schedule_fixed(self):
        """This block with the schedule held where it is: the joint trajectory-power block
        (the trajectory block without power variables) solved on this block's compiled IPOPT
        model (:class:`ScheduleFixedView`), so a polish round that falls back to it builds
        no model of its own."""
        return ScheduleFixedView(self)


class ScheduleFixedView:
    """The joint trajectory-power program (trajectory only when the full block has no power
    variables) solved on a :class:`NonconvexFullBlock`'s compiled IPOPT model with the
    schedule fixed: the same program as :class:`NonconvexJointBlock`'s (or
    :class:`NonconvexTrajectoryBlock`'s) with CasADi's automatic derivatives, at the cost of
    a solve only once the full block has been built. Its results are named "joint" (or
    "trajectory") with ``extras["model"] = "full"``; its value is ``(trajectory, power,
    schedule)``, the schedule unchanged."""

    nlp_solvers = ("ipopt",)
    own_backend = "ipopt"

    def __init__(self, full):
        self.full = full
        self.block = "joint" if "p" in full.variables else "trajectory"

    def solve(self, trajectory, power, schedule, radius=None, backend=None, options=None):
        value, res = self.full.solve(trajectory, power, schedule, radius, backend, options, fix_schedule=True)
        res.block = self.block
        res.extras["model"] = "full"
        if value is not None:
            value = (value[0], value[1], schedule)
        return value, res
