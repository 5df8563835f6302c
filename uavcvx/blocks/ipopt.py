"""The non-convex blocks' NLP posed for IPOPT through CasADi.

The program is that of :class:`uavcvx.blocks.nonconvex.NonconvexProblem` (same variables and
variable scaling, the same constraints in the same order), with the constraints at their
natural size (:data:`CONSTRAINT_UNIT`), written with CasADi ``SX`` expressions so
that CasADi's automatic differentiation gives IPOPT exact sparse first and second derivatives,
including the trajectory-power cross terms of the joint block. By default
(``derivatives="ad"``) CasADi differentiates one slot's rate contribution and maps it over the
slots (:mod:`uavcvx.blocks.ipopt_derivatives`); ``"ad-whole"`` differentiates the whole NLP
expression (the same derivatives to round-off; the reference form, 8-26 times slower to
build); ``"analytic"`` takes the package's own (:mod:`uavcvx.blocks.ipopt_analytic`).

The channel gain is the scenario's own :meth:`uavcvx.channels.Channel.gain`, evaluated on CasADi
symbols (its NumPy calls dispatch to CasADi), so no formula is written twice.

Variables (scaled as trust-constr's, ``z = x / d``): positions in units of the largest step per
slot, altitudes in units of the largest climb per slot, powers in units of P_max, and the
epigraph variable in rate units; for the log kind (pf), after them, K lifted rate variables
``v_k`` [bps/Hz] with the objective ``-sum_k log v_k``
(:func:`~uavcvx.blocks.ipopt_derivatives.n_lifted`: the same optimum, and a Hessian with the
rates' sparsity instead of the dense curvature of ``sum_k log R_k``). The constraints ``g(z)``,
in this order:

========================  =========================  ================================
rows                      constraint                 bounds (scaled)
========================  =========================  ================================
K (epigraph kinds)        ``f (R_k - c_k eta)``       ``[0, inf)``
K (log kind)              ``R_k - v_k``               ``[0, inf)``
M (N - 1) (trajectory)    ``||q[n+1] - q[n]||^2 / s`` ``(-inf, S^2 / s]``
dim M                     ``q[1] - q[N]``             ``0``
M (N - 1) (3-D)           ``(h[n+1] - h[n]) / c``     ``[-climb / c, climb / c]``
N (M choose 2)            ``||q_i - q_j||^2 / s'``    ``[d_min^2 / s', inf)``
M N (schedule variable)   ``sum_k a_mkn``             ``(-inf, 1]``
K N (same, M > 1)         ``sum_m a_mkn``             ``(-inf, 1]``
========================  =========================  ================================

The schedule is a variable only in the full block (:class:`~uavcvx.blocks.nonconvex.NonconvexFullBlock`,
automatic derivatives only), in ``[0, 1]`` (variable bounds), after the positions and powers.

The altitude range, the power range ``[0, P_max]``, the trust region (a box of ``radius``
about the start, in the scaled variables) and ``v_k >= LIFT_FLOOR`` are variable bounds.

Otherwise the model depends on the schedule only through parameters, so one compiled solver serves every
BCD iteration of a run (:class:`IpoptModel` is cached on the block).

A time limit per call (what is left of the solve's ``time_limit``) and Ctrl-C reach IPOPT
through CasADi's iteration callback (:class:`_StopCheck`), checked at every IPOPT iteration,
so neither needs a new compiled solver.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..profiles import profile
from .nonconvex import NLP_MARGIN, SLACK_UNIT, stop_reason
from ..status import IPOPT_STATUS, map_status
from ..units import LENGTH_SCALE
from .ipopt_derivatives import LIFT_FLOOR, link_gains_sx, link_rates_sx, n_lifted

__all__ = ["IpoptModel", "casadi_available", "model_rates", "CONSTRAINT_UNIT", "DERIVATIVES",
           "check_derivatives"]

#: Where the IPOPT model's rate derivatives come from (:class:`IpoptModel`'s ``derivatives``):
#: CasADi's automatic differentiation of one slot's rate contribution, mapped over the slots
#: ("ad", :mod:`uavcvx.blocks.ipopt_derivatives`); CasADi's automatic differentiation of the
#: whole NLP expression ("ad-whole", the reference form: same derivatives, slower to build);
#: or the analytic ones as NumPy callbacks ("analytic").
DERIVATIVES = ("ad", "ad-whole", "analytic")


def check_derivatives(value, name="ipopt_derivatives"):
    """``value`` if it is one of :data:`DERIVATIVES`, else OptionsError naming option ``name``."""
    if value not in DERIVATIVES:
        from ..errors import OptionsError

        raise OptionsError(f"{name}: expected one of {', '.join(DERIVATIVES)}, got {value!r}")
    return value

#: One unit of constraint value, as a fraction of the constraint's natural size (the squared
#: step limit, the squared separation, the largest climb, the starting minimum rate). Unlike
#: trust-constr (:data:`~uavcvx.blocks.nonconvex.SLACK_UNIT`, 1e-3), IPOPT does best with the
#: constraints at their natural size: on two M = 2, N = 180 trajectory blocks it met its
#: tolerance in 19-27 iterations with 1, against 100-1000 (or not at all) with 1e-3.
CONSTRAINT_UNIT = 1.0

#: The numerical settings of IPOPT that are not exposed to profiles (the output is silenced).
_QUIET = {"print_level": 0, "sb": "yes", "print_timing_statistics": "no"}


def casadi_available():
    """Whether CasADi (with its bundled IPOPT) can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _numpy_mode():
    import casadi as ca

    try:  # NumPy calls on CasADi symbols return CasADi expressions, silently
        ca.GlobalOptions.setNumpyMode(-1)
    except AttributeError:  # pragma: no cover - older CasADi: the legacy behaviour is the only one
        pass


def _stop_check_class():
    import casadi as ca

    class _StopCheck(ca.Callback):
        """IPOPT's iteration callback: asks IPOPT to stop ("User_Requested_Stop") once the
        call's deadline (a ``time.perf_counter()`` value) has passed or Ctrl-C was pressed."""

        def __init__(self, nx, ng):
            ca.Callback.__init__(self)
            self.nx, self.ng = nx, ng
            self.deadline = np.inf
            self.why = None
            self.construct("uavcvx_stop_check", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(self.nx)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(self.ng)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            self.why = stop_reason(self.deadline)
            return [1 if self.why is not None else 0]

    return _StopCheck


def _link_index(prob):
    """The links' UAV, user and slot indices in the order (m, k, n), each shape (M*K*N,)."""
    sc = prob.sc
    mm, kk, nn = np.meshgrid(np.arange(sc.n_uavs), np.arange(sc.n_users), np.arange(sc.n_slots), indexing="ij")
    return mm.ravel(), kk.ravel(), nn.ravel()


def _gains_sx(prob, qv):
    """The links' received SNR per unit power, ``snr_scale * gain`` [1/W] in the order (m, k, n),
    shape (M*K*N, 1), as a CasADi expression of the positions ``qv`` (M*N*dim, internal units,
    row-major (M, N, dim))."""
    sc, iu, dim = prob.sc, prob.iu, prob.dim
    mm, kk, nn = _link_index(prob)
    base = (mm * sc.n_slots + nn) * dim
    h = qv[(base + 2).tolist()] * LENGTH_SCALE if dim == 3 else iu.altitude  # [m]
    return link_gains_sx(prob, qv[base.tolist()], qv[(base + 1).tolist()], h, kk)


def _rates_sx(prob, x, par, sizes, gain_par=False):
    """``R_k`` [bps/Hz] of ``prob`` as a CasADi expression of the unscaled variables ``x`` and the
    parameters ``par`` (schedule, fixed positions, fixed powers, rate scale), shape (K, 1).

    ``gain_par``: the trajectory is fixed and ``par`` holds the links' gains
    (:func:`_gains_sx` evaluated at it, M*K*N values) in place of the fixed positions, so the
    expression (and its derivatives) has no channel part."""
    import casadi as ca

    sc = prob.sc
    m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
    n_a, n_q, n_p = sizes
    a = x[prob.nq + prob.np_:prob.nq + prob.np_ + prob.na] if prob.use_a else par[:n_a]
    pv = x[prob.nq:prob.nq + prob.np_] if prob.use_p else par[n_a + n_q:n_a + n_q + n_p]
    if gain_par:
        g = par[n_a:n_a + n_q]
    else:
        g = _gains_sx(prob, x[:prob.nq] if prob.use_q else par[n_a:n_a + n_q])
    # link SNRs s_mkn in the order (m, k, n): powers (M, N) are stored row-major
    mm, kk, nn = _link_index(prob)
    s = pv[(mm * n + nn).tolist()] * g
    # D_kn = 1 + sum_m s_mkn; D_mkn without UAV m; rates per link in bps/Hz
    r = link_rates_sx(ca.reshape(s, k * n, m))  # column j: UAV j's links over (k, n)
    # R_k = (1/N) sum_{m,n} a_mkn r_mkn
    pick = sp.csr_matrix((np.ones(m * k * n), (kk, np.arange(m * k * n))), shape=(k, m * k * n))
    return ca.mtimes(ca.DM(pick), a * r) / n


def _objective(prob, rates, x, par):
    """The objective (to minimise) and the rate constraints of ``prob`` in terms of the rate
    expression ``rates`` (K, 1): ``(f, [g], [lbg], [ubg])``; the epigraph kinds take
    ``f = -eta`` and ``F (R_k - c_k eta) >= 0`` with ``F = par[-1]``; the log kind
    ``f = -sum_k log v_k`` and ``R_k - v_k >= 0`` over its lifted variables ``v = x[size:]``
    (:func:`~uavcvx.blocks.ipopt_derivatives.n_lifted`)."""
    import casadi as ca

    obj = prob.objective
    k = prob.sc.n_users
    if prob.epi:
        eta = x[prob.size - 1]
        return -eta, [par[-1] * (rates - ca.DM(obj.scales(k)) * eta)], [np.zeros(k)], [np.full(k, np.inf)]
    if n_lifted(prob):
        v = x[prob.size:]
        return -ca.sum1(ca.log(v)), [rates - v], [np.zeros(k)], [np.full(k, np.inf)]
    return -ca.dot(ca.DM(obj.scales(k)), rates), [], [], []


def _schedule_rows(prob, x):
    """The schedule's constraints when it is a variable (the full block): every UAV serves at
    most one user per slot (M N rows) and, with M > 1, every user is served by at most one UAV
    per slot (K N rows), as in the schedule LP; ``([g], [lbg], [ubg])``, empty otherwise. Its
    range ``[0, 1]`` is a variable bound."""
    import casadi as ca

    if not prob.use_a:
        return [], [], []
    m, k, n = prob.sc.n_uavs, prob.sc.n_users, prob.sc.n_slots
    lo = prob.nq + prob.np_
    a = x[lo:lo + prob.na]  # (m, k, n) row-major
    mm, kk, nn = np.unravel_index(np.arange(m * k * n), (m, k, n))
    cols = np.arange(m * k * n)
    per_uav = sp.csr_matrix((np.ones(m * k * n), (mm * n + nn, cols)), shape=(m * n, m * k * n))
    cons, lbg, ubg = [ca.mtimes(ca.DM(per_uav), a)], [np.full(m * n, -np.inf)], [np.ones(m * n)]
    if m > 1:
        per_user = sp.csr_matrix((np.ones(m * k * n), (kk * n + nn, cols)), shape=(k * n, m * k * n))
        cons.append(ca.mtimes(ca.DM(per_user), a))
        lbg.append(np.full(k * n, -np.inf))
        ubg.append(np.ones(k * n))
    return cons, lbg, ubg


def _geometry(prob, qv):
    """The speed, periodicity, climb and collision constraints (the table above, after the rate
    rows) on the position expression ``qv`` (M*N*dim, internal units): ``([g], [lbg], [ubg])``,
    empty without position variables."""
    import casadi as ca

    if not prob.use_q:
        return [], [], []
    iu = prob.iu
    m, n, dim = prob.sc.n_uavs, prob.sc.n_slots, prob.dim
    unit = CONSTRAINT_UNIT
    cons, lbg, ubg = [], [], []
    qq = ca.reshape(qv, dim, m * n).T  # row (j * n + t), columns x, y[, h]
    rows_a = np.array([j * n + t for j in range(m) for t in range(n - 1)], dtype=int)
    step = qq[(rows_a + 1).tolist(), :2] - qq[rows_a.tolist(), :2]
    s2 = (iu.max_step * (1 - NLP_MARGIN)) ** 2
    scale = unit * s2
    cons.append(ca.sum2(step**2) / scale)
    lbg.append(np.full(len(rows_a), -np.inf))
    ubg.append(np.full(len(rows_a), s2 / scale))
    first = np.arange(m) * n
    cons.append(ca.reshape((qq[first.tolist(), :] - qq[(first + n - 1).tolist(), :]).T, dim * m, 1))
    lbg.append(np.zeros(dim * m))
    ubg.append(np.zeros(dim * m))
    if dim == 3:
        climb = iu.max_climb * (1 - NLP_MARGIN)
        fc = 1.0 / (unit * climb)
        cons.append(fc * (qq[(rows_a + 1).tolist(), 2] - qq[rows_a.tolist(), 2]))
        lbg.append(np.full(len(rows_a), -climb * fc))
        ubg.append(np.full(len(rows_a), climb * fc))
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
    if pairs and iu.d_min > 0:
        ri = np.concatenate([i * n + np.arange(n) for i, _ in pairs])
        rj = np.concatenate([j * n + np.arange(n) for _, j in pairs])
        d2 = (iu.d_min * (1 + NLP_MARGIN)) ** 2
        scale = unit * d2
        sep = qq[ri.tolist(), :] - qq[rj.tolist(), :]
        cons.append(ca.sum2(sep**2) / scale)
        lbg.append(np.full(len(ri), d2 / scale))
        ubg.append(np.full(len(ri), np.inf))
    return cons, lbg, ubg


class IpoptModel:
    """The CasADi/IPOPT form of a :class:`~uavcvx.blocks.nonconvex.NonconvexProblem`'s structure.

    Built once for a scenario, an objective and a set of variables; each :meth:`solve` takes a
    problem of that structure (its schedule, fixed trajectory or power, rate scale and start).

    Parameters
    ----------
    prob : NonconvexProblem, any problem of the structure (its data is not kept)
    options : dict, IPOPT settings (the ``[ipopt]`` profile by default)
    derivatives : {"ad", "ad-whole", "analytic"}
        Where IPOPT's derivatives of the rates come from (:data:`DERIVATIVES`): CasADi's
        automatic differentiation of one slot's rate contribution, mapped over the slots ("ad",
        the default; :func:`uavcvx.blocks.ipopt_derivatives.slot_nlp`), CasADi's automatic
        differentiation of the whole rate expression ("ad-whole"), or the project's analytic
        rate Jacobian and Hessian (:class:`uavcvx.derivatives.RateModel`) evaluated in NumPy as
        CasADi callbacks (:mod:`uavcvx.blocks.ipopt_analytic`). The speed, periodicity, climb,
        collision and schedule rows are differentiated by CasADi as a whole in all three.
    """

    def __init__(self, prob, options=None, derivatives="ad"):
        import casadi as ca

        check_derivatives(derivatives, "derivatives")
        _numpy_mode()
        t0 = time.perf_counter()
        sc = prob.sc
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        dim = prob.dim
        if prob.use_a and derivatives == "analytic":
            raise ValueError("IpoptModel: the schedule as a variable needs automatic derivatives")
        self.structure = (prob.use_q, prob.use_p, prob.epi, dim, prob.use_a)
        self.derivatives = derivatives
        #: the lifted rate variables ``v_k <= R_k`` of the log kind (K of them, after the
        #: problem's; :func:`~uavcvx.blocks.ipopt_derivatives.n_lifted`), in bps/Hz
        self.n_lift = n_lifted(prob)
        #: the model's variables: the problem's ``prob.size``, then the lifted ones
        self.nx = prob.size + self.n_lift
        d = np.r_[prob.variable_scale(), np.ones(self.n_lift)]
        z = ca.SX.sym("z", self.nx)
        x = z * ca.DM(d)
        # parameters: schedule (M*K*N), fixed positions (M*N*dim), fixed powers (M*N), rate scale;
        # with automatic derivatives and the trajectory fixed, the links' gains (M*K*N) in place
        # of the positions: the power block's expression then has no channel part, and builds
        # in a fraction of the time
        self.gain_par = derivatives != "analytic" and not prob.use_q
        n_a, n_q, n_p = m * k * n, (m * k * n if self.gain_par else m * n * dim), m * n
        par = ca.SX.sym("par", n_a + n_q + n_p + 1)
        qv = x[:prob.nq] if prob.use_q else None  # the geometric rows exist only with positions
        if self.gain_par:
            q_sym = ca.SX.sym("q", m * n * dim)
            self._gains_fn = ca.Function("gains", [q_sym], [_gains_sx(prob, q_sym)])
        geo, lbg_geo, ubg_geo = _geometry(prob, qv)
        sch, lbg_sch, ubg_sch = _schedule_rows(prob, x)
        #: the schedule's rows, the last ones of ``g`` (none without schedule variables)
        self.n_schedule_rows = int(sum(len(b) for b in lbg_sch))
        geo, lbg_geo, ubg_geo = geo + sch, lbg_geo + lbg_sch, ubg_geo + ubg_sch
        self.sizes = (n_a, n_q, n_p)
        self.d = d
        if derivatives == "ad":
            from .ipopt_derivatives import slot_nlp

            nlp, extra, self.rates_fn, lbg, ubg, self._callbacks = slot_nlp(
                prob, d, self.sizes, z, par, geo, self.gain_par)
            gexpr = nlp["g"]
        elif derivatives == "ad-whole":
            rates = _rates_sx(prob, x, par, self.sizes, self.gain_par)
            self.rates_fn = ca.Function("rates", [z, par], [rates])
            fobj, cons, lbg, ubg = _objective(prob, rates, x, par)
            gexpr = ca.vertcat(*(cons + geo)) if cons + geo else ca.SX(0, 1)
            nlp, extra = {"x": z, "p": par, "f": fobj, "g": gexpr}, {}
        else:
            from .ipopt_analytic import analytic_nlp

            nlp, extra, self.rates_fn, lbg, ubg, self._callbacks = analytic_nlp(prob, d, self.sizes, z, par, geo)
            gexpr = nlp["g"]
        self.lbg = np.concatenate(lbg + lbg_geo) if lbg + lbg_geo else np.zeros(0)
        self.ubg = np.concatenate(ubg + ubg_geo) if ubg + ubg_geo else np.zeros(0)
        self.n_g = int(gexpr.shape[0])
        #: the objective and constraints as functions of (z, parameters), for checks
        self.f_fn = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"]])
        self.g_fn = ca.Function("g", [nlp["x"], nlp["p"]], [gexpr])
        opts = dict(profile("ipopt"))
        opts.update(options or {})
        self.options = opts
        self._stop = _stop_check_class()(self.nx, self.n_g)
        self.solver = ca.nlpsol("uavcvx_block", "ipopt", nlp,
                                {"ipopt": {**_QUIET, **opts}, "print_time": False, "error_on_fail": False,
                                 "iteration_callback": self._stop, **extra})
        self.build_time = time.perf_counter() - t0

    def parameters(self, prob):
        """The parameter vector of ``prob``: schedule, fixed positions (or, with
        :attr:`gain_par`, the links' gains at them) and powers, rate scale."""
        fixed = np.asarray(self._gains_fn(prob.q0.ravel())).ravel() if self.gain_par else prob.q0.ravel()
        return np.concatenate([prob.a.ravel(), fixed, prob.p0.ravel(),
                               [prob.rate_scale * SLACK_UNIT / CONSTRAINT_UNIT if prob.epi else 1.0]])

    def scaled(self, prob, x):
        """The model's scaled variables ``z`` (``nx``) at the problem's unscaled point ``x``
        (``prob.size``): ``x / d``, then the lifted rate variables just below the rates at
        ``x`` (as the epigraph variable starts; with ``prob``'s own schedule, which is the
        start's in the full block), at least :data:`~uavcvx.blocks.ipopt_derivatives.LIFT_FLOOR`."""
        x = np.asarray(x, dtype=float)
        if self.n_lift:
            x = np.r_[x, np.maximum(prob.rates(x) * (1.0 - SLACK_UNIT), LIFT_FLOOR)]
        return x / self.d

    def bounds(self, prob, z0, radius):
        """Variable bounds (scaled, the model's ``nx``): the altitude range, the power range,
        the trust-region box, and :data:`~uavcvx.blocks.ipopt_derivatives.LIFT_FLOOR` under the
        lifted rate variables."""
        lo = np.full(self.nx, -np.inf)
        hi = np.full(self.nx, np.inf)
        lo[prob.size:] = LIFT_FLOOR
        iu = prob.iu
        if prob.use_q and prob.dim == 3:
            span = iu.h_max - iu.h_min
            lo[2:prob.nq:3] = (iu.h_min + NLP_MARGIN * span) / iu.max_climb
            hi[2:prob.nq:3] = (iu.h_max - NLP_MARGIN * span) / iu.max_climb
        if prob.use_p:
            lo[prob.nq:prob.nq + prob.np_] = 0.0
            hi[prob.nq:prob.nq + prob.np_] = 1.0
        if prob.use_a:
            lo[prob.nq + prob.np_:prob.nq + prob.np_ + prob.na] = 0.0
            hi[prob.nq + prob.np_:prob.nq + prob.np_ + prob.na] = 1.0
        if radius is not None and np.isfinite(radius):
            nv = prob.nq + prob.np_
            lo[:nv] = np.maximum(lo[:nv], z0[:nv] - radius)
            hi[:nv] = np.minimum(hi[:nv], z0[:nv] + radius)
        # the start may sit a hair outside the altitude range (checked to a tolerance)
        z0 = np.clip(z0, lo, hi)
        return lo, hi, z0

    def solve(self, prob, radius=None, time_limit=None, fix_schedule=False):
        """Run IPOPT on ``prob`` from its current point; returns ``(x, info)``, ``x`` unscaled.

        ``radius`` bounds every scaled variable to within ``radius`` of the start (steps of the
        largest per-slot move for positions, units of P_max for powers); None: no box.
        ``time_limit`` [s] ends this call (status "time_limit") at the first IPOPT iteration
        after it; the profile's ``max_wall_time`` still applies. Ctrl-C ends it the same way
        (status "interrupted").

        ``fix_schedule`` (a model with the schedule as a variable): the schedule is held at
        ``prob``'s (its variables' bounds both set to it, which IPOPT takes out of the problem,
        and the schedule's rows left unbounded), so the program solved is the joint
        trajectory-power one (the trajectory one without power variables) on this compiled
        model, with no model of its own to build.
        """
        x0 = prob.pack()
        if prob.epi:
            x0[-1] = prob.eta0
        z0 = self.scaled(prob, x0)
        lo, hi, z0 = self.bounds(prob, z0, radius)
        lbg, ubg = self.lbg, self.ubg
        if fix_schedule:
            if not prob.use_a:
                raise ValueError("IpoptModel.solve: fix_schedule needs the schedule as a variable")
            sl = slice(prob.nq + prob.np_, prob.nq + prob.np_ + prob.na)
            lo[sl] = hi[sl] = z0[sl] = np.clip(z0[sl], 0.0, 1.0)
            if self.n_schedule_rows:
                lbg, ubg = lbg.copy(), ubg.copy()
                lbg[-self.n_schedule_rows:], ubg[-self.n_schedule_rows:] = -np.inf, np.inf
        self._stop.why = None
        self._stop.deadline = np.inf if time_limit is None else time.perf_counter() + float(time_limit)
        res = self.solver(x0=z0, p=self.parameters(prob), lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
        st = self.solver.stats()
        raw = str(st.get("return_status", "unknown"))
        z = np.asarray(res["x"]).ravel()
        status = map_status(IPOPT_STATUS, raw)
        if raw == "User_Requested_Stop" and self._stop.why is not None:
            status = self._stop.why
        info = {"raw_status": raw, "status": status,
                "nit": int(st.get("iter_count", -1)), "x": (self.d * z)[:prob.size],
                "lam_g": np.asarray(res["lam_g"]).ravel(), "lam_x": np.asarray(res["lam_x"]).ravel(),
                "z": z, "lbx": lo, "ubx": hi}
        return info


def model_rates(model, prob, x):
    """``R_k`` [bps/Hz] of ``prob`` at unscaled ``x`` (``prob.size``) through the CasADi
    expression, shape (K,)."""
    return np.asarray(model.rates_fn(model.scaled(prob, x), model.parameters(prob))).ravel()

