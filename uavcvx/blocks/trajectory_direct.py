"""The SCA trajectory subproblem ([23] eq. (28)) assembled directly as a Clarabel cone program.

The same model as :mod:`.trajectory_cvxpy` (same variables, same cones), written
as ``min c'x  s.t.  A x + s = b, s in K`` with SciPy sparse matrices, so no CVXPY
canonicalisation runs. Every cone entry is an affine expression ``e = a'x + d``; it becomes the
row ``-a`` of ``A`` and the entry ``d`` of ``b``.

Variables, in order: ``qx, qy, s`` (M N each; ``s >= qx^2 + qy^2``), ``h`` (M N, a variable
altitude only), ``rho`` (M N, the joint step's log-power, :mod:`.joint`), and for M > 1 ``slack, z``
(one per needed link; ``slack <=`` the linearised squared distance, ``log(H^2 + slack) >=
log(p g) - z``), ``t`` (one per kept link: ``t >= log(1 + sum of exp(z) over the interferers)``)
and ``u`` (the exponentials of that log-sum-exp: one per interferer and one for the constant, M
per kept link; with held UAV-slots, ``moving=``, one per moving interferer and one for the
constant, which then holds the held interferers' part); with the "soc" bound
``e`` instead (one per needed link: ``e y >= p g``, a rotated second-order cone, with ``y`` =
H^2 + the linearised squared distance); then the objective's own
variables (:meth:`uavcvx.objectives.Objective.cone_variables`: ``eta`` for the epigraph kinds,
``v`` (K) with ``v_k <= log R^lb_k`` for ``pf``).
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..gateway import call_backend
from ..profiles import less_time_spent
from .cone import ConeProgram, Variables, solve_clarabel
from ..units import LOG2E
from .trajectory_model import FEAS_MARGIN, soc_interference

__all__ = ["build", "DirectAssembler", "QUICK_FIRST"]

#: Solve the trajectory programs first without Clarabel's iterative refinement, and again with it
#: (Clarabel's default) only if that ends neither "Solved" nor with its point feasible to
#: ``tol_feas`` (``solve_clarabel(quick_first=True)``): the refinement was about a third of
#: Clarabel's time on these programs, and what it buys is feasibility, which the 3-D programs need
#: (README, "Design notes"; solvers/README.md, "Clarabel's iterative refinement").
QUICK_FIRST = True


def build(V):
    """The :class:`~uavcvx.blocks.cone.ConeProgram` of a :class:`~.trajectory_model.TrajectoryModelData`."""
    m, k, n = V.m, V.k, V.n
    mn = m * n
    x = Variables()
    for name in ("qx", "qy", "s"):
        x.add(name, mn)
    if V.variable:
        x.add("h", mn)
    J = V.joint
    if J is not None:
        x.add("rho", mn)
    soc = m > 1 and V.bound == "soc"
    if m > 1:
        zi = V.zidx
        if soc:
            x.add("e", len(zi))
        else:
            x.add("slack", len(zi))
            x.add("z", len(zi))
            x.add("t", len(V.terms))
            x.add("u", len(V.u_term))
    S = V.schedule
    if S is not None:  # the full step (:mod:`.joint_schedule`): per link a weight, a rate bound, their product's
        for name in ("ar", "rl", "wl"):
            x.add(name, len(S.links))
    V.objective.cone_variables(x, k)
    prog = ConeProgram(x)
    # rate lower bounds R^lb (K rows): c0 - fs s + fx qx + fy qy - wt t
    lb = x.put("s", -sp.csr_matrix(V.fs)) + x.put("qx", sp.csr_matrix(V.fx)) + x.put("qy", sp.csr_matrix(V.fy))
    lb_const = np.asarray(V.c0, dtype=float)
    if J is not None:  # the all-UAV log's tangent in the log-power: + grho (rho - rho^r)
        lb = lb + x.put("rho", sp.csr_matrix(J.grho))
        lb_const = lb_const - J.grho @ J.rho_r
    if soc:
        c_e, we, const_e = soc_interference(V)
        lb = lb - x.put("e", we)
        lb_const = lb_const + const_e
    elif m > 1 and len(V.terms):
        lb = lb - x.put("t", sp.csr_matrix(V.wt))
    if S is not None:  # the rates are the links' product bounds: R^lb_k = (1/N) sum wl
        nl = len(S.links)
        lk = np.unravel_index(S.links, (m, k, n))[1]
        lb = x.put("wl", sp.csr_matrix((np.full(nl, 1.0 / n), (lk, np.arange(nl))), shape=(k, nl)))
        lb_const = np.zeros(k)
    obj_rows, obj_exp, cost = V.objective.cone_rows(x, lb, lb_const)
    # held UAV-slots (V.moving): pinned at the expansion point; the rows among held ones only are
    # left out (V.first, V.steps, V.own, V.sep: :func:`.trajectory_model.kept_rows`)
    held, mov = V.held, V.own
    # equalities: periodicity
    first = V.first
    periodic = [x.eye("qx", first) - x.eye("qx", first + n - 1), x.eye("qy", first) - x.eye("qy", first + n - 1)]
    if V.variable:
        periodic.append(x.eye("h", first) - x.eye("h", first + n - 1))
    pin_const = 0.0
    if len(held):
        pins = [("qx", V.qrx), ("qy", V.qry)] + ([("h", V.hr)] if V.variable else []) + \
            ([("rho", J.rho_r)] if J is not None else [])
        periodic += [x.eye(name, held) for name, _ in pins]
        pin_const = np.concatenate([np.zeros((3 if V.variable else 2) * len(first))] + [-ref[held] for _, ref in pins])
    prog.linear("zero", sp.vstack(periodic), pin_const)
    # linear inequalities (expr >= 0)
    lin_rows, lin_const = [], []
    if m > 1:
        w = V.users
        kz = V.k_idx[zi]
        jn = V.jn  # the (j, n) of each needed link
        wx, wy = w[kz, 0], w[kz, 1]
        # linearised ||q_j - w_k||^2 (+ h_j^2): the slack's upper bound, or ("soc") the slack itself
        lin = x.eye("qx", jn, 2.0 * (V.qrx[jn] - wx)) + x.eye("qy", jn, 2.0 * (V.qry[jn] - wy))
        if V.variable:  # the altitude's part of the linearised h^2 + ||q - w||^2
            lin = lin + x.eye("h", jn, 2.0 * V.hr[jn])
        lin_c = wx**2 + wy**2 - V.r2[jn]
        if not soc:  # linearised distance - slack >= 0
            lin_rows.append(lin - x.eye("slack"))
            lin_const.append(lin_c)
        nt = 0 if soc else len(V.terms)
        if nt:  # sum of the log-sum-exp's exponentials <= 1
            nu = len(V.u_term)
            summ = sp.csr_matrix((np.ones(nu), (V.u_term, np.arange(nu))), shape=(nt, nu))
            lin_rows.append(-x.put("u", summ))
            lin_const.append(np.ones(nt))
        dn = V.dn
        row = x.put("qx", sp.diags(V.gx) @ dn) + x.put("qy", sp.diags(V.gy) @ dn)
        if V.variable:  # 3-D separation
            row = row + x.put("h", sp.diags(V.gh) @ dn)
        sep_c = V.gc - (V.d_min * (1 + FEAS_MARGIN)) ** 2
        if len(held):  # pairs held both at a slot: the expansion point's separation
            row, sep_c = row[V.sep], sep_c[V.sep]
        lin_rows.append(row)
        lin_const.append(sep_c)
    if V.variable:  # altitude range and climb limit
        steps_h = V.steps
        climb = V.max_climb * (1 - FEAS_MARGIN)
        dh = x.eye("h", steps_h + 1) - x.eye("h", steps_h)
        lin_rows += [x.eye("h", mov), -x.eye("h", mov), dh, -dh]
        lin_const += [np.full(len(mov), -V.h_min), np.full(len(mov), V.h_max), np.full(len(steps_h), climb),
                      np.full(len(steps_h), climb)]
    if J is not None:  # the log-power's box: its bounds and trust region
        lin_rows += [x.eye("rho", mov), -x.eye("rho", mov)]
        lin_const += [-J.lo[mov], J.hi[mov]]
    if S is not None:
        rows, consts = _schedule_rows(V, x)
        lin_rows += rows
        lin_const += consts
    if obj_rows is not None:
        lin_rows.append(obj_rows[0])
        lin_const.append(obj_rows[1])
    if lin_rows:
        prog.linear("nonneg", sp.vstack(lin_rows), np.concatenate(lin_const))
    # second-order cones
    ones = np.ones(mn)
    own = [(x.eye("qx", None, 2.0), 0.0), (x.eye("qy", None, 2.0), 0.0)]
    if V.variable:
        own.append((x.eye("h", None, 2.0), 0.0))
    prog.cones("soc", [(x.eye("s"), 1.0)] + own + [(x.eye("s"), -1.0)])  # qx^2 + qy^2 (+ h^2) <= s
    steps = V.steps
    zero = sp.csr_matrix((len(steps), x.n))
    prog.cones("soc", [(zero, V.max_step * (1 - FEAS_MARGIN)),
                       (x.eye("qx", steps + 1) - x.eye("qx", steps), 0.0),
                       (x.eye("qy", steps + 1) - x.eye("qy", steps), 0.0)])  # speed
    prog.cones("soc", [(sp.csr_matrix((len(mov), x.n)), float(V.radius) * ones[mov]),
                       (x.eye("qx", mov), -V.qrx[mov]), (x.eye("qy", mov), -V.qry[mov])]
               + ([(x.eye("h", mov), -V.hr[mov])] if V.variable else []))  # trust region (moving UAV-slots)
    if soc:  # e y >= c with y = H^2 + the linearised distance: ||(2 sqrt c, e - y)|| <= e + y
        nz = len(zi)
        prog.cones("soc", [(x.eye("e") + lin, V.h2 + lin_c), (sp.csr_matrix((nz, x.n)), 2.0 * np.sqrt(c_e)),
                           (x.eye("e") - lin, -V.h2 - lin_c)])
    # exponential cones (x, y, z): y exp(x / y) <= z
    if m > 1 and not soc:
        nz = len(zi)
        zrows = sp.csr_matrix((nz, x.n))
        # z >= log(p g) - log(H^2 + slack); in the joint step log p = rho is a variable
        zarg = (-x.eye("z"), V.cz[jn]) if J is None else (-x.eye("z") + x.eye("rho", jn), V.cz[jn] - J.rho_r[jn])
        prog.cones("exp", [zarg, (zrows, 1.0), (x.eye("slack"), V.h2)])
        nt = len(V.terms)
        if nt:
            for sel, rows, u in zip(V.sels, V.u_rows, V.u_idx):  # exp(z_r - t) <= u_r, moving r
                arg = x.put("z", sel if rows is None else sel[rows]) - x.eye("t", rows)
                prog.cones("exp", [(arg, 0.0), (sp.csr_matrix((arg.shape[0], x.n)), 1.0), (x.eye("u", u), 0.0)])
            # the constant: exp(log(1 + held interference) - t) <= u_0
            prog.cones("exp", [(sp.csr_matrix((nt, x.n)) - x.eye("t"), V.logc), (sp.csr_matrix((nt, x.n)), 1.0),
                               (x.eye("u", V.u0), 0.0)])
    if obj_exp is not None:
        prog.cones("exp", obj_exp)
    if S is not None:  # wl <= the product bound of (ar, rl): ||(x, sigma - 1)|| <= sigma + 1
        c = S.scale
        big_p = c * S.a_r + S.r_r / c
        sigma = x.eye("ar", None, 0.5 * big_p * c) + x.eye("rl", None, 0.5 * big_p / c) - x.eye("wl")
        s0 = -0.25 * big_p**2
        prog.cones("soc", [(sigma, s0 + 1.0), (x.eye("ar", None, c) - x.eye("rl", None, 1.0 / c), 0.0),
                           (sigma, s0 - 1.0)])
    prog.c[:] = cost
    return prog


def _schedule_rows(V, x):
    """The full step's linear rows (each ``>= 0``): every link's rate bound ``rl`` below the
    joint step's bound of its rate, and [23]'s schedule constraints on ``ar``."""
    S, m, k, n = V.schedule, V.m, V.k, V.n
    links = S.links
    nl = len(links)
    lj, lk, ln = np.unravel_index(links, (m, k, n))
    # the all-UAV log's tangent, one row per (k, n): -dterm s + 2 dterm (w . q) + grho rho + b0
    j, kk, nn = np.unravel_index(np.arange(m * k * n), (m, k, n))
    row, col = kk * n + nn, j * n + nn
    w = V.users
    d = S.dterm.ravel()
    shape = (k * n, m * n)
    tang = (x.put("s", sp.csr_matrix((-d, (row, col)), shape=shape))
            + x.put("qx", sp.csr_matrix((2.0 * d * w[kk, 0], (row, col)), shape=shape))
            + x.put("qy", sp.csr_matrix((2.0 * d * w[kk, 1], (row, col)), shape=shape))
            + x.put("rho", sp.csr_matrix((S.grho.ravel(), (row, col)), shape=shape)))
    sel = lk * n + ln
    # rl <= tangent - log2(1 + interference): the exp bound's t of each link (the terms are the links)
    link_rows = tang[sel] - x.eye("t", None, LOG2E) - x.eye("rl")
    per_mn = sp.csr_matrix((np.ones(nl), (lj * n + ln, np.arange(nl))), shape=(m * n, nl))
    per_kn = sp.csr_matrix((np.ones(nl), (sel, np.arange(nl))), shape=(k * n, nl))
    rows = [link_rows, x.eye("ar"), -x.eye("ar"), -x.put("ar", per_mn), -x.put("ar", per_kn)]
    consts = [S.b0[sel], np.zeros(nl), np.ones(nl), np.ones(m * n), np.ones(k * n)]
    return rows, consts


def solve_program(prog, options=None, info=None):
    """Solve a :func:`build` result with Clarabel: ``(concatenated qx, qy [, h] [, rho] or None,
    status, iterations)``.

    ``info``, a dict, receives Clarabel's raw status under ``"raw_status"`` (and
    ``"unequilibrated_after"`` as :func:`~uavcvx.blocks.cone.solve_clarabel` sets it).
    """
    xs, status, iters, raw = solve_clarabel(prog, options, quick_first=QUICK_FIRST, info=info)
    if info is not None:
        info["raw_status"] = raw
    if xs is None:
        return None, status, iters
    x = prog.x
    parts = [x.get(name, xs) for name in ("qx", "qy", "h", "rho", "ar", "wl") if name in x.offset]
    return np.concatenate(parts), status, iters


class DirectAssembler:
    """The step as a directly assembled Clarabel cone program (the default, ``model="direct"``)."""

    name = "direct"
    backends = ("clarabel",)

    def solve(self, data, backend="clarabel", options=None, started=None):
        """Assemble and solve; ``(x (2 M N,) = (qx, qy) or None, Attempt, extras, assembly time [s])``.

        A time limit in ``options`` counts from ``started`` (a ``time.perf_counter()`` value;
        default: now), so the assembly is inside it."""
        assembly = {}
        started = time.perf_counter() if started is None else started

        def run():
            tb = time.perf_counter()
            prog = build(data)
            assembly["t"] = time.perf_counter() - tb
            return solve_program(prog, less_time_spent(options, started), assembly)

        xq, att = call_backend("clarabel", run)
        extras = {"raw_status": assembly.get("raw_status", att.raw_status), "error": att.error,
                  "wall_time": att.wall_time, "direct": True}
        if "unequilibrated_after" in assembly:
            extras["unequilibrated_after"] = assembly["unequilibrated_after"]
        return xq, att, extras, assembly.get("t", 0.0)
