"""The trajectory block for fixed schedule and power.

Three forms are provided:

* :class:`SCATrajectoryBlock` (backend "clarabel"): the convex SCA subproblem of [23] eq. (28),

  .. math::
      \\max_{Q, S}\\ f\\big(R^{lb}_k(Q, S)\\big)\\ \\text{s.t. speed, periodicity, linearised
      collision},\\ S_{jk}[n] \\le \\|q_j^r - w_k\\|^2 + 2 (q_j^r - w_k)^T (q_j - q_j^r),\\
      \\|q_m[n] - q_m^r[n]\\| \\le \\Delta

  where ``R^lb`` is a global lower bound of the user rate, tight at the expansion point
  ``Q^r``. Assembled at each call as a Clarabel cone program (:mod:`.trajectory_direct`,
  the default), or as the equivalent CVXPY model (``model="cvxpy"``, the reference).
* :class:`QPTrajectoryBlock` (backend "osqp"): the exact rates linearised at ``Q^r`` with a
  proximal term and a box trust region; speed as an inscribed polygon, collision linearised:
  a QP solved by OSQP with a persistent, warm-started workspace.
* the direct non-convex form lives in :mod:`uavcvx.blocks.nonconvex`.

All positions passed in and out are in metres; internally km relative to the users' centre.
"""
from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..derivatives import Internal, RateModel
from ..errors import OptionsError
from ..gateway import call_backend, solve_cvxpy
from ..units import LENGTH_SCALE, LOG2E
from .base import BlockResult, OSQPWorkspace

__all__ = ["SCATrajectoryBlock", "QPTrajectoryBlock", "trajectory_lower_bound",
           "POWER_FLOOR", "FEAS_MARGIN", "MODELS"]

#: Normalised power below which a UAV is treated as silent inside the exponential-cone model
#: (log 0 is avoided); its interference is then below 1e-13 of the noise power.
POWER_FLOOR = 1e-15
#: Relative margin by which the blocks stay inside the speed and collision limits.
FEAS_MARGIN = 1e-6
#: How the SCA blocks pose their convex subproblem: "direct" (assembled as a Clarabel cone
#: program, :mod:`uavcvx.blocks.cone`) or "cvxpy" (the readable CVXPY reference model).
MODELS = ("direct", "cvxpy")


def check_model(model):
    """Validate a ``model=`` / ``trajectory_model=`` option."""
    if model not in MODELS:
        raise OptionsError(f"trajectory_model: expected one of {', '.join(MODELS)}, got {model!r}")
    return model


def _pairs(m):
    return [(i, j) for i in range(m) for j in range(i + 1, m)]


def _objective_expr(objective, rates_lb, k):
    if objective == "min":
        eta = cp.Variable(name="eta")
        return cp.Maximize(eta), [rates_lb >= eta]
    if objective == "mean":
        return cp.Maximize(cp.sum(rates_lb) / k), []
    return cp.Maximize(cp.sum(cp.log(rates_lb))), []


def _objective_np(objective, r):
    if objective == "min":
        return float(np.min(r))
    if objective == "mean":
        return float(np.mean(r))
    return float(np.sum(np.log(r))) if np.all(r > 0) else -np.inf


def trajectory_lower_bound(scenario, trajectory, ref_trajectory, power, schedule):
    """The SCA lower bound ``R^lb_k(Q)`` of [23] eq. (28) about ``ref_trajectory`` [bps/Hz].

    Evaluated in NumPy with the slack at its largest value (the linearised distance). Equals the
    true user rates at ``Q = Q^r`` and lies below them everywhere else (``-inf`` where the
    linearised distance leaves the domain, ``H^2 + S <= 0``).

    Parameters
    ----------
    trajectory, ref_trajectory : ndarray (M, N, 2) [m]
    power : ndarray (M, N) [W]
    schedule : ndarray (M, K, N)
    """
    iu = Internal.of(scenario)
    q = iu.q_in(trajectory)
    qr = iu.q_in(ref_trajectory)
    p = np.maximum(np.asarray(power, dtype=float) / scenario.p_max, POWER_FLOOR)
    a = np.asarray(schedule, dtype=float)
    ref = RateModel(iu, qr, p, a)
    w = iu.users
    # all-UAV term: tangent in u
    big = ref.s.sum(axis=0)                          # (K, N)
    dterm = ref.s / ref.den / (1.0 + big)[None]      # = A_kj / log2(e), (M, K, N)
    d = q[:, None] - w[None, :, None]
    u = np.einsum("mknd,mknd->mkn", d, d)
    rhat = LOG2E * (np.log1p(big) - np.sum(dterm * (u - ref.u), axis=0))  # (K, N)
    # interference term with S = linearised distance
    lin = ref.u + 2.0 * np.einsum("mknd,mknd->mkn", ref.d, q[:, None] - qr[:, None])
    valid = iu.h2 + lin > 0
    sj = np.where(valid, p[:, None] * iu.gain / np.where(valid, iu.h2 + lin, 1.0), 0.0)
    tot = sj.sum(axis=0)
    interf = LOG2E * np.log1p(tot[None] - sj)         # (M, K, N)
    invalid = (~valid).sum(axis=0)[None] - (~valid)   # invalid interferers of each link
    link = np.where(invalid > 0, -np.inf, rhat[None] - interf)
    with np.errstate(invalid="ignore"):
        link = np.where(a > 0, a * link, 0.0)
    return link.sum(axis=(0, 2)) / iu.n_slots




class SCATrajectoryBlock:
    """Convex SCA trajectory subproblem ([23] eq. (28)), CVXPY + Clarabel (or SCS).

    Parameters
    ----------
    scenario : Scenario
    objective : {"min", "mean", "pf"}
    model : {"direct", "cvxpy"}
        "direct" (default): the program assembled with SciPy sparse matrices and solved by
        Clarabel without CVXPY (:mod:`uavcvx.blocks.trajectory_direct`); a call where that
        fails is solved through the CVXPY model instead, and ``extras["direct_status"]``
        records the failure. "cvxpy": the CVXPY model, built at each call with constant data
        (links with zero schedule weight dropped, which is exact); the reference that the
        direct program is tested against. Both pose the same program; the SCS backend always
        uses the CVXPY model.

    Notes
    -----
    Vectors are laid out as ``(j, k, n) -> (j K + k) N + n``
    (MKN) and ``(j, n) -> j N + n`` (MN).
    """

    block = "trajectory"

    def __init__(self, scenario, objective="min", model="direct"):
        self.scenario = scenario
        self.objective = objective
        self.iu = Internal.of(scenario)
        n = scenario.n_slots
        self.model = check_model(model)
        self._problem = None
        self.build_time = 0.0
        m, k = scenario.n_uavs, scenario.n_users
        mkn = m * k * n
        rows = np.arange(mkn)
        j_idx, k_idx, n_idx = np.unravel_index(rows, (m, k, n))
        self._tile = sp.csr_matrix((np.ones(mkn), (rows, j_idx * n + n_idx)), shape=(mkn, m * n))
        self._k_idx = k_idx
        self._pairs = _pairs(m)
        dmat = np.zeros((len(self._pairs), m))
        for r_, (i, j) in enumerate(self._pairs):
            dmat[r_, i], dmat[r_, j] = 1.0, -1.0
        self._dn = sp.kron(sp.csr_matrix(dmat), sp.eye(n), format="csr")

    # ---------------------------------------------------------------- model
    def _set_terms(self, active):
        """Interference terms kept in the model: links (m, k, n) with ``active`` True.

        A link with zero schedule weight contributes exactly nothing to any user rate, so
        dropping it is exact.
        """
        m, k, n = self.scenario.n_uavs, self.scenario.n_users, self.scenario.n_slots
        terms = np.flatnonzero(np.asarray(active).ravel())          # (m, k, n) flat indices
        tm, tk, tn = np.unravel_index(terms, (m, k, n))
        need = np.zeros((m, k, n), dtype=bool)
        for j in range(m):
            others = tm != j
            need[j, tk[others], tn[others]] = True
        zidx = np.flatnonzero(need.ravel())                           # needed (j, k, n)
        pos = -np.ones(m * k * n, dtype=int)
        pos[zidx] = np.arange(len(zidx))
        sels = []
        for r in range(m - 1):
            # r-th interferer of term (m, k, n): j = r if r < m else r + 1
            jr = np.where(r < tm, r, r + 1)
            cols = pos[np.ravel_multi_index((jr, tk, tn), (m, k, n))]
            sels.append(sp.csr_matrix((np.ones(len(terms)), (np.arange(len(terms)), cols)),
                                      shape=(len(terms), len(zidx))))
        self._terms, self._term_k, self._zidx, self._sels = terms, tk, zidx, sels

    def _formulate(self, P):
        sc, iu = self.scenario, self.iu
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        mn = m * n
        tile = self._tile
        qx = cp.Variable(mn, name="qx")
        qy = cp.Variable(mn, name="qy")
        s = cp.Variable(mn, name="sq_norm")
        cons = [cp.square(qx) + cp.square(qy) <= s]
        lb = P["c0"] - P["fs"] @ s + P["fx"] @ qx + P["fy"] @ qy
        if m > 1:
            w = iu.users
            zi = self._zidx
            tz = tile[zi]
            wx = w[self._k_idx[zi], 0]
            wy = w[self._k_idx[zi], 1]
            ww = wx**2 + wy**2
            slack = cp.Variable(len(zi), name="slack")
            z = cp.Variable(len(zi), name="z")
            # linearised ||q_j - w_k||^2 = ||w_k||^2 - ||q^r_j||^2 + 2 q^r_j.q_j - 2 w_k.q_j
            own = 2 * cp.multiply(P["qrx"], qx) + 2 * cp.multiply(P["qry"], qy) - P["r2"]
            lin = ww + tz @ own - 2 * cp.multiply(wx, tz @ qx) - 2 * cp.multiply(wy, tz @ qy)
            cons.append(slack <= lin)
            cons.append(cp.log(iu.h2 + slack) >= tz @ P["cz"] - z)
            if len(self._terms):
                rows_t = [sel @ z for sel in self._sels] + [np.zeros(len(self._terms))]
                t_all = cp.log_sum_exp(cp.vstack(rows_t), axis=0)  # one per kept link
                lb = lb - P["wt"] @ t_all
            dn = self._dn
            cons.append(P["gc"] + cp.multiply(P["gx"], dn @ qx) + cp.multiply(P["gy"], dn @ qy)
                        >= (iu.d_min * (1 + FEAS_MARGIN)) ** 2)
        diff = sp.kron(sp.eye(m), sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1],
                                           shape=(n - 1, n)), format="csr")
        cons.append(cp.norm(cp.vstack([diff @ qx, diff @ qy]), 2, axis=0)
                    <= iu.max_step * (1 - FEAS_MARGIN))
        first = np.arange(m) * n
        cons += [qx[first] == qx[first + n - 1], qy[first] == qy[first + n - 1]]
        cons.append(cp.norm(cp.vstack([qx - P["qrx"], qy - P["qry"]]), 2, axis=0) <= P["radius"])
        obj, extra = _objective_expr(self.objective, lb, k)
        return cp.Problem(obj, cons + extra), qx, qy

    def _values(self, qr, p, a):
        """Every expansion-point quantity, computed in NumPy."""
        iu = self.iu
        m, n = qr.shape[0], qr.shape[1]
        k = iu.users.shape[0]
        ref = RateModel(iu, qr, np.maximum(p, POWER_FLOOR), a)
        w = iu.users
        big = ref.s.sum(axis=0)
        dterm = LOG2E * ref.s / ref.den / (1.0 + big)[None]  # A_kj (M, K, N)
        f = dterm * ref.a[None] / n                           # weight of u_jkn, (M, K, N)
        fk = np.transpose(f, (1, 0, 2)).reshape(k, m * n)
        V = {"fs": fk, "fx": 2.0 * fk * w[:, :1], "fy": 2.0 * fk * w[:, 1:]}
        ww = np.sum(w**2, axis=1)
        V["c0"] = (np.sum(ref.a * LOG2E * np.log1p(big), axis=1) / n
                   - np.einsum("mkn,mkn->k", f, ww[None, :, None] - ref.u))
        V["qrx"] = qr[:, :, 0].ravel()
        V["qry"] = qr[:, :, 1].ravel()
        if m > 1:
            V["r2"] = np.sum(qr**2, axis=-1).ravel()
            V["cz"] = np.log(np.maximum(p, POWER_FLOOR) * iu.gain).ravel()
            wt = np.zeros((k, len(self._terms)))
            wt[self._term_k, np.arange(len(self._terms))] = a.ravel()[self._terms] * (LOG2E / n)
            V["wt"] = wt
            gx, gy, gc = [], [], []
            for (i, j) in self._pairs:
                dd = qr[i] - qr[j]
                gx.append(2 * dd[:, 0])
                gy.append(2 * dd[:, 1])
                gc.append(-np.sum(dd**2, axis=1))
            V["gx"], V["gy"], V["gc"] = np.concatenate(gx), np.concatenate(gy), np.concatenate(gc)
        return V

    # ---------------------------------------------------------------- solve
    def _step(self, qx, qy, trajectory, power, a, backend, att, build, solve_time, extras):
        """The new trajectory (M, N, 2) [m] from internal (M N,) vectors, and its BlockResult."""
        sc = self.scenario
        m, n = sc.n_uavs, sc.n_slots
        q = np.stack([qx.reshape(m, n), qy.reshape(m, n)], axis=-1)
        q[:, -1] = q[:, 0]
        q_m = self.iu.q_out(q)
        lb = trajectory_lower_bound(sc, q_m, trajectory, power, a)
        return q_m, BlockResult(self.block, backend, att.status, True,
                                objective=_objective_np(self.objective, lb), build_time=build,
                                solve_time=solve_time, iterations=att.iterations, extras=extras)

    def _solve_direct(self, trajectory, power, a, V, t0, options):
        """The step as a directly assembled Clarabel program (``direct=True``)."""
        from . import trajectory_direct

        assembly = {}

        def run():
            tb = time.perf_counter()
            prog = trajectory_direct.build(self, V)
            assembly["t"] = time.perf_counter() - tb
            return trajectory_direct.solve_program(prog, options, assembly)

        xq, att = call_backend("clarabel", run)
        t_asm = assembly.get("t", 0.0)
        build = t_asm + (time.perf_counter() - t0 - att.wall_time)  # expansion point + assembly
        solve_time = att.solve_time - t_asm
        extras = {"raw_status": assembly.get("raw_status", att.raw_status), "error": att.error,
                  "wall_time": att.wall_time, "direct": True}
        if xq is None:
            return None, BlockResult(self.block, "clarabel", att.status, False, build_time=build,
                                     solve_time=solve_time, extras=extras)
        mn = self.scenario.n_uavs * self.scenario.n_slots
        return self._step(xq[:mn], xq[mn:], trajectory, power, a, "clarabel", att, build, solve_time, extras)

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        """One SCA step about ``trajectory`` (the expansion point).

        Parameters
        ----------
        trajectory : ndarray (M, N, 2) [m], the expansion point Q^r (feasible)
        power : ndarray (M, N) [W]
        schedule : ndarray (M, K, N)
        radius : float [m], the trust radius Delta
        backend : {"clarabel", "scs"}

        Returns
        -------
        new_trajectory : ndarray (M, N, 2) [m] or None on failure
        result : BlockResult, ``objective`` being the lower-bound objective at the new point
        """
        if backend not in ("clarabel", "scs"):
            raise OptionsError(f"backend: the SCA trajectory block takes clarabel or scs, got {backend!r}")
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        qr = iu.q_in(trajectory)
        p = np.asarray(power, dtype=float) / sc.p_max
        a = np.asarray(schedule, dtype=float)
        self._set_terms(a > 0)
        V = self._values(qr, p, a)
        V["radius"] = float(radius) / LENGTH_SCALE
        direct_status = None
        if self.model == "direct" and backend == "clarabel":
            out = self._solve_direct(trajectory, power, a, V, t0, options)
            if out[0] is not None:
                return out
            # the direct program failed: solve the same model through CVXPY
            direct_status = out[1].status
        self._problem, self._qx, self._qy = self._formulate(V)
        build = time.perf_counter() - t0
        att = solve_cvxpy(self._problem, backend, **(options or {}))
        extras = {"raw_status": att.raw_status, "error": att.error, "wall_time": att.wall_time,
                  "direct": False}
        if direct_status is not None:
            extras["direct_status"] = direct_status
        if not att.found:
            return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras=extras)
        return self._step(np.asarray(self._qx.value), np.asarray(self._qy.value), trajectory, power, a,
                          backend, att, build, att.solve_time, extras)


def _speed_polygon_rows(step_dirs, sides):
    """Normals (P, 2) of a regular ``sides``-gon with a vertex in each step's direction."""
    ang = np.arctan2(step_dirs[..., 1], step_dirs[..., 0])  # (M, N-1)
    off = np.pi / sides + 2 * np.pi * np.arange(sides) / sides
    a = ang[..., None] + off
    return np.cos(a), np.sin(a)  # each (M, N-1, sides)


class QPTrajectoryBlock:
    """Linearised trajectory step as a QP for OSQP, with a persistent warm-started workspace.

    .. math::
        \\max_{\\delta}\\ f\\big(R_k(Q^r) + \\nabla R_k^T \\delta\\big) - \\tfrac{\\rho}{2}\\|\\delta\\|^2,
        \\quad |\\delta| \\le \\Delta/\\sqrt2\\ \\text{(box)},\\ \\text{speed polygon},
        \\ \\text{periodicity},\\ \\text{linearised collision}

    The speed disc is replaced by a regular 16-gon inscribed in it with a vertex in the
    direction of the current step, so the current point stays feasible and every QP-feasible
    step is feasible for the true constraint. The linear model is not a bound: the BCD driver
    accepts a step only if the true objective does not decrease. For ``min`` the epigraph
    variable is added; for ``pf`` the objective is linearised as ``sum_k grad R_k / R_k``.
    """

    block = "trajectory"
    sides = 16

    def __init__(self, scenario, objective="min"):
        self.scenario = scenario
        self.objective = objective
        self.iu = Internal.of(scenario)
        self._workspace = OSQPWorkspace()
        self.build_time = 0.0

    def _matrices(self, qr, grads, rates):
        sc, iu = self.scenario, self.iu
        m, n, k = sc.n_uavs, sc.n_slots, sc.n_users
        nq = 2 * m * n
        epi = self.objective == "min"
        nv = nq + (1 if epi else 0)
        blocks, lo, hi = [], [], []
        # rate rows (min only): eta - g_k^T delta <= R_k
        if epi:
            g = np.hstack([-grads.reshape(k, nq), np.ones((k, 1))])
            kk, cc = np.meshgrid(np.arange(k), np.arange(nv), indexing="ij")
            blocks.append(sp.csr_matrix((g.ravel(), (kk.ravel(), cc.ravel())), shape=(k, nv)))
            lo.append(np.full(k, -np.inf))
            hi.append(rates.copy())
        # speed polygon: for each (m, n) step and side: c^T (dq_{n+1} - dq_n) <= a - c^T step
        step = qr[:, 1:] - qr[:, :-1]  # (M, N-1, 2)
        nrm = np.linalg.norm(step, axis=-1, keepdims=True)
        dirs = np.where(nrm > 1e-12, step, np.array([1.0, 0.0]))
        cx, cy = _speed_polygon_rows(dirs, self.sides)  # (M, N-1, S)
        rad = iu.max_step * (1 - FEAS_MARGIN)
        apothem = rad * np.cos(np.pi / self.sides)
        mm, nn, ss = np.meshgrid(np.arange(m), np.arange(n - 1), np.arange(self.sides), indexing="ij")
        rid = ((mm * (n - 1) + nn) * self.sides + ss).ravel()
        base = lambda jj, tt, d: (jj * n + tt) * 2 + d  # noqa: E731
        r_ = np.concatenate([rid] * 4)
        c_ = np.concatenate([base(mm, nn + 1, 0).ravel(), base(mm, nn + 1, 1).ravel(),
                             base(mm, nn, 0).ravel(), base(mm, nn, 1).ravel()])
        v_ = np.concatenate([cx.ravel(), cy.ravel(), -cx.ravel(), -cy.ravel()])
        nrow = m * (n - 1) * self.sides
        blocks.append(sp.csr_matrix((v_, (r_, c_)), shape=(nrow, nv)))
        cur = (cx * step[..., :1] + cy * step[..., 1:]).ravel()
        lo.append(np.full(nrow, -np.inf))
        hi.append(apothem - cur)
        # periodicity: delta_{m,0} - delta_{m,N-1} = 0
        rr, cc, vv = [], [], []
        for j in range(m):
            for d in range(2):
                rr += [2 * j + d] * 2
                cc += [base(j, 0, d), base(j, n - 1, d)]
                vv += [1.0, -1.0]
        blocks.append(sp.csr_matrix((vv, (rr, cc)), shape=(2 * m, nv)))
        lo.append(np.zeros(2 * m))
        hi.append(np.zeros(2 * m))
        # collision, linearised: 2 d^T (dq_i - dq_j) >= dmin^2 - ||d||^2
        pairs = _pairs(m)
        if pairs:
            rr, cc, vv, lo_c = [], [], [], []
            row = 0
            for (i, j) in pairs:
                dd = qr[i] - qr[j]  # (N, 2)
                for t in range(n):
                    for d in range(2):
                        rr += [row, row]
                        cc += [base(i, t, d), base(j, t, d)]
                        vv += [2 * dd[t, d], -2 * dd[t, d]]
                    lo_c.append((iu.d_min * (1 + FEAS_MARGIN)) ** 2 - dd[t] @ dd[t])
                    row += 1
            blocks.append(sp.csr_matrix((vv, (rr, cc)), shape=(row, nv)))
            lo.append(np.array(lo_c))
            hi.append(np.full(row, np.inf))
        # trust-region box
        blocks.append(sp.hstack([sp.eye(nq), sp.csr_matrix((nq, nv - nq))], format="csr"))
        lo.append(np.full(nq, -np.inf))
        hi.append(np.full(nq, np.inf))
        A = sp.vstack(blocks, format="csc")
        return A, np.concatenate(lo), np.concatenate(hi), nq, nv

    def solve(self, trajectory, power, schedule, radius, backend="osqp", options=None):
        """One linearised QP step about ``trajectory``; same contract as the SCA block."""
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        qr = iu.q_in(trajectory)
        p = np.asarray(power, dtype=float) / sc.p_max
        a = np.asarray(schedule, dtype=float)
        rm = RateModel(iu, qr, p, a)
        rates = rm.user_rates()
        grads = rm.grad_q()  # (K, M, N, 2)
        k = sc.n_users
        if self.objective == "mean":
            lin = grads.reshape(k, -1).mean(axis=0)
        elif self.objective == "pf":
            lin = (grads.reshape(k, -1) / np.maximum(rates, 1e-300)[:, None]).sum(axis=0)
        else:
            lin = None
        A, lo, hi, nq, nv = self._matrices(qr, grads, rates)
        box = float(radius) / LENGTH_SCALE / np.sqrt(2.0)
        lo[-nq:], hi[-nq:] = -box, box
        gscale = float(np.max(np.abs(grads))) if grads.size else 1.0
        rho = max(gscale, 1e-8) / max(box, 1e-12)
        Pm = sp.diags(np.r_[np.full(nq, rho), np.zeros(nv - nq)], format="csc")
        qv = np.zeros(nv)
        if lin is None:
            qv[-1] = -1.0
        else:
            qv[:nq] = -lin
        build = time.perf_counter() - t0

        def run():
            return self._workspace.solve(Pm, qv, A, lo, hi, options)

        x, att = call_backend("osqp", run)
        if x is None:
            return None, BlockResult(self.block, "osqp", att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras={"error": att.error})
        m, n = sc.n_uavs, sc.n_slots
        q = qr + x[:nq].reshape(m, n, 2)
        q[:, -1] = q[:, 0]
        pred = rates + grads.reshape(k, -1) @ x[:nq]
        return iu.q_out(q), BlockResult(self.block, "osqp", att.status, True,
                                        objective=_objective_np(self.objective, pred),
                                        build_time=build, solve_time=att.solve_time,
                                        iterations=att.iterations)
