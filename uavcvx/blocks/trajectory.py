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
* :class:`QPTrajectoryBlock` (Clarabel, or OSQP with backend "osqp"; the trajectory block of
  every channel without [23]'s bound): the exact rates linearised at ``Q^r`` with a
  proximal term and a box trust region; speed as an inscribed polygon, collision linearised:
  a QP for Clarabel, or for OSQP with a persistent, warm-started workspace.
* the direct non-convex form lives in :mod:`uavcvx.blocks.nonconvex`.

All positions passed in and out are in metres; internally km relative to the users' centre.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..derivatives import Internal, RateModel
from ..errors import OptionsError
from ..status import Status
from ..gateway import call_backend
from ..units import LENGTH_SCALE, LOG2E
from .base import BlockResult, OSQPWorkspace, back_to_feasible
from .cone import solve_qp_clarabel
from .trajectory_cvxpy import CvxpyAssembler
from .trajectory_direct import DirectAssembler
from .trajectory_model import (BOUNDS, FEAS_MARGIN, MODELS, POWER_FLOOR, Layout, bound_stages, check_bound,
                               check_model, model_data, pairs)

__all__ = ["SCATrajectoryBlock", "QPTrajectoryBlock", "trajectory_lower_bound", "check_moving",
           "POWER_FLOOR", "FEAS_MARGIN", "MODELS", "BOUNDS", "ASSEMBLERS", "QP_SOLVERS", "check_model", "check_bound"]

#: The solvers of :class:`QPTrajectoryBlock`'s QP (its ``qp_solver``), the default first.
QP_SOLVERS = ("clarabel", "osqp")

#: model name -> the assembler that poses and solves the SCA step (one interface:
#: ``solve(data, backend, options) -> (x or None, Attempt, extras, assembly time)``).
ASSEMBLERS = {"direct": DirectAssembler(), "cvxpy": CvxpyAssembler()}


def trajectory_lower_bound(scenario, trajectory, ref_trajectory, power, schedule, bound="exp", ref_power=None):
    """The SCA lower bound ``R^lb_k(Q)`` of [23] eq. (28) about ``ref_trajectory`` [bps/Hz].

    Evaluated in NumPy with the slack at its largest value (the linearised distance). Equals the
    true user rates at ``Q = Q^r`` and lies below them everywhere else (``-inf`` where the
    linearised distance leaves the domain, ``H^2 + S <= 0``).

    Parameters
    ----------
    trajectory, ref_trajectory : ndarray (M, N, 2) [m], or positions (M, N, 3) with the altitude
        last (variable altitude: the bound in d^2 = h^2 + ||q - w||^2)
    power : ndarray (M, N) [W]
    schedule : ndarray (M, K, N)
    bound : {"exp", "soc"}
        "exp": [23]'s bound. "soc": the interference term's log replaced by its tangent at the
        expansion point, ``log(1 + I^r) + (I - I^r) / (1 + I^r)`` (:data:`BOUNDS`); below "exp".
    ref_power : ndarray (M, N) [W], optional
        The joint step's bound ``R^lb_k(Q, P)`` (:mod:`.joint`, "exp" only): ``power`` is then
        the new power and ``ref_power`` the expansion point's. The all-UAV log, convex in
        ``(log p, u)``, is replaced by its tangent in both; the interference term takes the
        new power.

    Returns
    -------
    ndarray (K,) [bps/Hz]
    """
    check_bound(bound, staged=False)
    if ref_power is not None and bound != "exp":
        raise OptionsError("trajectory_lower_bound: the joint bound (ref_power) is the exp bound's")
    iu = Internal.of(scenario)
    iu.require_inverse_square("the SCA trajectory bound of [23]")
    q = iu.q_in(trajectory)
    qr = iu.q_in(ref_trajectory)
    p = np.maximum(np.asarray(power, dtype=float) / scenario.p_max, POWER_FLOOR)
    pr = p if ref_power is None else np.maximum(np.asarray(ref_power, dtype=float) / scenario.p_max, POWER_FLOOR)
    a = np.asarray(schedule, dtype=float)
    ref = RateModel(iu, qr, pr, a)
    w = iu.users
    # all-UAV term: tangent in u
    big = ref.s.sum(axis=0)                          # (K, N)
    dterm = -ref.ds_du / (1.0 + big)[None]           # = A_kj / log2(e), (M, K, N)
    d = q[:, None, :, :2] - w[None, :, None]
    u = np.einsum("mknd,mknd->mkn", d, d)
    lin = ref.u + 2.0 * np.einsum("mknd,mknd->mkn", ref.d, q[:, None, :, :2] - qr[:, None, :, :2])
    h2 = iu.h2
    if q.shape[-1] == 3:  # U = h^2 + u, linearised in h as well; no constant H^2
        hr, h = qr[:, None, :, 2], q[:, None, :, 2]
        u, ref_u = u + h**2, ref.u + hr**2
        lin = lin + hr**2 + 2.0 * hr * (h - hr)
        h2 = 0.0
    else:
        ref_u = ref.u
    rhat = LOG2E * (np.log1p(big) - np.sum(dterm * (u - ref_u), axis=0))  # (K, N)
    if ref_power is not None:  # the tangent in log p as well
        rhat = rhat + LOG2E * np.sum(ref.s * (np.log(p) - np.log(pr))[:, None], axis=0) / (1.0 + big)
    # interference term with S = linearised distance
    valid = h2 + lin > 0
    sj = np.where(valid, p[:, None] * iu.gain / np.where(valid, h2 + lin, 1.0), 0.0)
    tot = sj.sum(axis=0)
    if bound == "soc":  # tangent of log(1 + I) at the expansion point's interference
        valid_r = h2 + ref_u > 0
        sj_r = p[:, None] * iu.gain / np.where(valid_r, h2 + ref_u, 1.0)
        i_r = sj_r.sum(axis=0)[None] - sj_r
        interf = LOG2E * (np.log1p(i_r) + ((tot[None] - sj) - i_r) / (1.0 + i_r))
    else:
        interf = LOG2E * np.log1p(tot[None] - sj)     # (M, K, N)
    invalid = (~valid).sum(axis=0)[None] - (~valid)   # invalid interferers of each link
    link = np.where(invalid > 0, -np.inf, rhat[None] - interf)
    with np.errstate(invalid="ignore"):
        link = np.where(a > 0, a * link, 0.0)
    return link.sum(axis=(0, 2)) / iu.n_slots




def check_moving(scenario, moving):
    """Validate the ``moving`` mask of a step with held UAV-slots: None (every UAV-slot moves)
    or a bool array (M, N) with at least one True; one with every entry True is returned as None
    (the step's own program)."""
    if moving is None:
        return None
    mv = np.asarray(moving)
    shape = (scenario.n_uavs, scenario.n_slots)
    if mv.shape != shape or mv.dtype != bool:
        raise OptionsError(f"moving: expected a bool array of shape {shape}, got {mv.dtype} {mv.shape}")
    if not mv.any():
        raise OptionsError("moving: no UAV-slot may move")
    return None if mv.all() else mv.copy()


class SCATrajectoryBlock:
    """Convex SCA trajectory subproblem ([23] eq. (28)), solved by Clarabel (or SCS).

    Each call computes the step's :class:`~.trajectory_model.TrajectoryModelData` and hands it
    to an assembler of :data:`ASSEMBLERS`.

    Parameters
    ----------
    scenario : Scenario (an inverse-square channel: [23]'s bound is exact for it only)
    objective : str or Objective (:mod:`uavcvx.objectives`)
    model : {"direct", "cvxpy"}
        "direct" (default): the program assembled with SciPy sparse matrices and solved by
        Clarabel without CVXPY (:mod:`.trajectory_direct`); a call where that fails is solved
        through the CVXPY model instead, and ``extras["direct_status"]`` records the failure.
        "cvxpy": the CVXPY model (:mod:`.trajectory_cvxpy`), built at each call with constant
        data (links with zero schedule weight dropped, which is exact); the reference that the
        direct program is tested against. Both pose the same program; the SCS backend always
        uses the CVXPY model.
    bound : {"exp", "soc", "soc-exp"}
        The interference bound (:data:`~.trajectory_model.BOUNDS`): "exp" ([23]'s, the default)
        or "soc" (looser away from the expansion point, no exponential cones); or a staged one
        (:data:`~.trajectory_model.STAGED_BOUNDS`): "soc-exp" steps with "soc" until
        :meth:`tighten` is called (by the BCD driver, when its stopping rule fires), then with
        "exp". :attr:`bound` is the bound of the next step.
    """

    block = "trajectory"

    def __init__(self, scenario, objective="min", model="direct", bound="exp"):
        self.scenario = scenario
        #: the per-step bounds the block runs through (one, unless ``bound`` is staged)
        self.stages = bound_stages(bound)
        #: the bound of the next step (:data:`~.trajectory_model.BOUNDS`)
        self.bound = self.stages[0]
        self.objective = scenario.objective(objective)
        self.iu = Internal.of(scenario)
        self.iu.require_inverse_square("the SCA trajectory block (backend clarabel or scs)")
        self.model = check_model(model)
        self.build_time = 0.0
        self.layout = Layout(scenario.n_uavs, scenario.n_users, scenario.n_slots)

    @property
    def takes_moving(self):
        """Does :meth:`solve` take ``moving`` (held UAV-slots) at the current bound? ("exp" only)"""
        return self.bound == "exp"

    def tighten(self):
        """Move on to the next stage of a staged bound; returns the new bound, or None if the
        block is at its last (or only) stage."""
        i = self.stages.index(self.bound)
        if i + 1 >= len(self.stages):
            return None
        self.bound = self.stages[i + 1]
        return self.bound

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None, moving=None):
        """One SCA step about ``trajectory`` (the expansion point).

        Parameters
        ----------
        trajectory : ndarray (M, N, 2) [m], the expansion point Q^r (feasible)
        power : ndarray (M, N) [W]
        schedule : ndarray (M, K, N)
        radius : float [m], the trust radius Delta
        backend : {"clarabel", "scs"}
        moving : ndarray (M, N) bool, optional: the UAV-slots the step may move, the others
            held where they are (:func:`check_moving`); the "exp" bound only. Default: all.

        Returns
        -------
        new_trajectory : ndarray (M, N, 2) [m] or None on failure
        result : BlockResult, ``objective`` being the lower-bound objective (of ``bound``) at the new point
        """
        if backend not in ("clarabel", "scs"):
            raise OptionsError(f"backend: the SCA trajectory block takes clarabel or scs, got {backend!r}")
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        p = np.asarray(power, dtype=float) / sc.p_max
        a = np.asarray(schedule, dtype=float)
        moving = check_moving(sc, moving)
        data = model_data(iu, self.layout, self.objective, iu.q_in(trajectory), p, a,
                          float(radius) / LENGTH_SCALE, bound=self.bound, moving=moving)
        order = ["direct", "cvxpy"] if (self.model == "direct" and backend == "clarabel") else ["cvxpy"]
        direct_status = None
        for name in order:
            x, att, extras, t_asm = ASSEMBLERS[name].solve(data, backend, options, started=t0)
            inside = t_asm if name == "direct" else 0.0  # assembly timed inside the solver call
            build = time.perf_counter() - t0 - att.wall_time + inside
            solve_time = att.solve_time - inside
            if direct_status is not None:
                extras["direct_status"] = direct_status
            if len(self.stages) > 1:  # a staged bound: which stage this step took
                extras["bound"] = self.bound
            if x is not None:
                return self._step(x, trajectory, power, a, backend, att, build, solve_time, extras,
                                  moving=moving)
            direct_status = att.status
            if att.status in (Status.TIME_LIMIT, Status.INTERRUPTED):
                break  # out of time, or asked to stop: the CVXPY form would not do better
        return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                 solve_time=solve_time, extras=extras)

    def _step(self, x, trajectory, power, a, backend, att, build, solve_time, extras, ref_power=None,
              objective=None, moving=None):
        """The new trajectory (M, N, 2) [m] from the solver's (qx, qy) (2 M N,), and its BlockResult
        (its objective the bound at the new point; ``ref_power``: the joint step's, ``power`` then
        being the new power; ``objective``: the bound's value where the caller has it;
        ``moving``: the UAV-slots that moved, the others set back exactly to ``trajectory``)."""
        sc = self.scenario
        m, n = sc.n_uavs, sc.n_slots
        dim = len(x) // (m * n)
        q = np.stack([x[i * m * n:(i + 1) * m * n].reshape(m, n) for i in range(dim)], axis=-1)
        q[:, -1] = q[:, 0]
        if dim == 3:  # Clarabel meets bounds to its tolerance; the box is met exactly
            q[..., 2] = np.clip(q[..., 2], self.iu.h_min, self.iu.h_max)
        q_m = self.iu.q_out(q)
        if moving is not None:  # held to the solver's tolerance: exactly, the path kept closed
            q_m[~moving] = np.asarray(trajectory, dtype=float)[~moving]
            last = ~moving[:, -1]
            q_m[last, 0] = q_m[last, -1]
            q_m[~last, -1] = q_m[~last, 0]
        if objective is None:
            lb = trajectory_lower_bound(sc, q_m, trajectory, power, a, bound=self.bound, ref_power=ref_power)
            objective = self.objective.value(lb)
        return q_m, BlockResult(self.block, backend, att.status, True,
                                objective=float(objective), build_time=build,
                                solve_time=solve_time, iterations=att.iterations, extras=extras)


def _speed_polygon_rows(step_dirs, sides):
    """Normals (P, 2) of a regular ``sides``-gon with a vertex in each step's direction."""
    ang = np.arctan2(step_dirs[..., 1], step_dirs[..., 0])  # (M, N-1)
    off = np.pi / sides + 2 * np.pi * np.arange(sides) / sides
    a = ang[..., None] + off
    return np.cos(a), np.sin(a)  # each (M, N-1, sides)


class QPTrajectoryBlock:
    """Linearised trajectory step as a QP, solved by Clarabel (``qp_solver="clarabel"``, the
    default) or by OSQP with a persistent warm-started workspace (``qp_solver="osqp"``).

    .. math::
        \\max_{\\delta}\\ f\\big(R_k(Q^r) + \\nabla R_k^T \\delta\\big) - \\tfrac{\\rho}{2}\\|\\delta\\|^2,
        \\quad |\\delta| \\le \\Delta/\\sqrt2\\ \\text{(box)},\\ \\text{speed polygon},
        \\ \\text{periodicity},\\ \\text{linearised collision}

    The speed disc is replaced by a regular 16-gon inscribed in it with a vertex in the
    direction of the current step, so the current point stays feasible and every QP-feasible
    step is feasible for the true constraint. The linear model is not a bound: the BCD driver
    accepts a step only if the true objective does not decrease. For ``min`` the epigraph
    variable is added; for ``pf`` the objective is linearised as ``sum_k grad R_k / R_k``.

    Why Clarabel by default: the QP is nearly an LP (the epigraph variable has no curvature, and
    the proximal term is small against wide trust regions), on which OSQP's ADMM converges
    slowly. Under the probabilistic LoS channels (M = 2, K = 6, T = 60 s) its calls took a
    median of thousands of iterations, some its 20 000-iteration cap (3 s each at N = 180),
    where Clarabel's interior point takes a median of 15 (solvers/README.md, "The LoS
    trajectory QP").
    """

    block = "trajectory"
    sides = 16

    def __init__(self, scenario, objective="min", qp_solver="clarabel"):
        if qp_solver not in QP_SOLVERS:
            raise OptionsError(f"qp_solver: expected one of {', '.join(QP_SOLVERS)}, got {qp_solver!r}")
        #: the backend this block always uses, whatever the driver's backend
        self.own_backend = qp_solver
        self.scenario = scenario
        self.objective = scenario.objective(objective)
        self.iu = Internal.of(scenario)
        self._workspace = OSQPWorkspace()
        self.build_time = 0.0

    def _matrices(self, qr, grads, rates):
        sc, iu = self.scenario, self.iu
        m, n, k = sc.n_uavs, sc.n_slots, sc.n_users
        dim = qr.shape[-1]
        nq = dim * m * n
        epi = self.objective.epigraph
        nv = nq + (1 if epi else 0)
        blocks, lo, hi = [], [], []
        # rate rows (epigraph objectives): c_k eta - g_k^T delta <= R_k
        if epi:
            g = np.hstack([-grads.reshape(k, nq), self.objective.scales(k)[:, None]])
            kk, cc = np.meshgrid(np.arange(k), np.arange(nv), indexing="ij")
            blocks.append(sp.csr_matrix((g.ravel(), (kk.ravel(), cc.ravel())), shape=(k, nv)))
            lo.append(np.full(k, -np.inf))
            hi.append(rates.copy())
        # speed polygon: for each (m, n) step and side: c^T (dq_{n+1} - dq_n) <= a - c^T step
        step = qr[:, 1:, :2] - qr[:, :-1, :2]  # (M, N-1, 2), horizontal
        nrm = np.linalg.norm(step, axis=-1, keepdims=True)
        dirs = np.where(nrm > 1e-12, step, np.array([1.0, 0.0]))
        cx, cy = _speed_polygon_rows(dirs, self.sides)  # (M, N-1, S)
        rad = iu.max_step * (1 - FEAS_MARGIN)
        apothem = rad * np.cos(np.pi / self.sides)
        mm, nn, ss = np.meshgrid(np.arange(m), np.arange(n - 1), np.arange(self.sides), indexing="ij")
        rid = ((mm * (n - 1) + nn) * self.sides + ss).ravel()
        base = lambda jj, tt, d: (jj * n + tt) * dim + d  # noqa: E731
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
            for d in range(dim):
                rr += [dim * j + d] * 2
                cc += [base(j, 0, d), base(j, n - 1, d)]
                vv += [1.0, -1.0]
        blocks.append(sp.csr_matrix((vv, (rr, cc)), shape=(dim * m, nv)))
        lo.append(np.zeros(dim * m))
        hi.append(np.zeros(dim * m))
        if dim == 3:  # climb: |h_{n+1} - h_n| <= max_climb
            mm2, nn2 = np.meshgrid(np.arange(m), np.arange(n - 1), indexing="ij")
            rid2 = (mm2 * (n - 1) + nn2).ravel()
            nrow2 = m * (n - 1)
            blocks.append(sp.csr_matrix((np.r_[np.ones(nrow2), -np.ones(nrow2)],
                                         (np.r_[rid2, rid2], np.r_[base(mm2, nn2 + 1, 2).ravel(), base(mm2, nn2, 2).ravel()])),
                                        shape=(nrow2, nv)))
            dh = (qr[:, 1:, 2] - qr[:, :-1, 2]).ravel()
            climb = iu.max_climb * (1 - FEAS_MARGIN)
            lo.append(-climb - dh)
            hi.append(climb - dh)
        # collision, linearised: 2 d^T (dq_i - dq_j) >= dmin^2 - ||d||^2
        uav_pairs = pairs(m)
        if uav_pairs:
            rr, cc, vv, lo_c = [], [], [], []
            row = 0
            for (i, j) in uav_pairs:
                dd = qr[i] - qr[j]  # (N, 2)
                for t in range(n):
                    for d in range(dim):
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
        lin = None if self.objective.epigraph else self.objective.linearise(grads.reshape(k, -1), rates)
        A, lo, hi, nq, nv = self._matrices(qr, grads, rates)
        box = float(radius) / LENGTH_SCALE / np.sqrt(qr.shape[-1])
        lo[-nq:], hi[-nq:] = -box, box
        if qr.shape[-1] == 3:  # the altitude range, inside the trust box
            h = qr[..., 2].ravel()
            lo[-nq:][2::3] = np.maximum(-box, np.minimum(iu.h_min - h, 0.0))
            hi[-nq:][2::3] = np.minimum(box, np.maximum(iu.h_max - h, 0.0))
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
            if self.own_backend == "clarabel":
                return solve_qp_clarabel(Pm, qv, A, lo, hi, options)[:3]
            return self._workspace.solve(Pm, qv, A, lo, hi, options)

        x, att = call_backend(self.own_backend, run)
        if x is None:
            return None, BlockResult(self.block, self.own_backend, att.status, False, build_time=build,
                                     solve_time=att.solve_time, extras={"error": att.error})
        q = qr + x[:nq].reshape(qr.shape)
        if q.shape[-1] == 3:  # OSQP meets bounds to its tolerance; the box is met exactly
            q[..., 2] = np.clip(q[..., 2], iu.h_min, iu.h_max)
        q[:, -1] = q[:, 0]
        # OSQP meets the speed polygon to its tolerance: shorten the step until it passes check
        q_m, _, frac = back_to_feasible(sc, np.asarray(trajectory, dtype=float), power, iu.q_out(q), power, a)
        pred = rates + grads.reshape(k, -1) @ (iu.q_in(q_m) - qr).ravel()
        return q_m, BlockResult(self.block, self.own_backend, att.status, True,
                                objective=self.objective.value(pred),
                                build_time=build, solve_time=att.solve_time,
                                iterations=att.iterations, extras={"feasible_fraction": frac})
