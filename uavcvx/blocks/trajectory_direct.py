"""The SCA trajectory subproblem ([23] eq. (28)) assembled directly as a Clarabel cone program.

The same model as :meth:`SCATrajectoryBlock._formulate` (same variables, same cones), written
as ``min c'x  s.t.  A x + s = b, s in K`` with SciPy sparse matrices, so no CVXPY
canonicalisation runs. Every cone entry is an affine expression ``e = a'x + d``; it becomes the
row ``-a`` of ``A`` and the entry ``d`` of ``b``.

Variables, in order: ``qx, qy, s`` (M N each; ``s >= qx^2 + qy^2``), and for M > 1 ``slack, z``
(one per needed link; ``slack <=`` the linearised squared distance, ``log(H^2 + slack) >=
log(p g) - z``), ``t`` (one per kept link: ``t >= log(1 + sum of exp(z) over the interferers)``)
and ``u`` (M per kept link, the exponentials of that log-sum-exp); then ``eta`` (``min``) or
``v`` (K, ``pf``: ``v_k <= log R^lb_k``).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .cone import ConeProgram, Variables, solve_clarabel


def build(block, V):
    """The :class:`~uavcvx.blocks.cone.ConeProgram` for the expansion-point values ``V`` of ``block``."""
    from .trajectory import FEAS_MARGIN

    sc, iu = block.scenario, block.iu
    m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
    mn = m * n
    x = Variables()
    for name in ("qx", "qy", "s"):
        x.add(name, mn)
    if m > 1:
        zi = block._zidx
        terms = block._terms
        x.add("slack", len(zi))
        x.add("z", len(zi))
        x.add("t", len(terms))
        x.add("u", len(terms) * m)
    if block.objective == "min":
        x.add("eta", 1)
    elif block.objective == "pf":
        x.add("v", k)
    prog = ConeProgram(x)
    # rate lower bounds R^lb (K rows): c0 - fs s + fx qx + fy qy - wt t
    lb = x.put("s", -sp.csr_matrix(V["fs"])) + x.put("qx", sp.csr_matrix(V["fx"])) + x.put("qy", sp.csr_matrix(V["fy"]))
    if m > 1 and len(block._terms):
        lb = lb - x.put("t", sp.csr_matrix(V["wt"]))
    lb_const = np.asarray(V["c0"], dtype=float)
    # equalities: periodicity
    first = np.arange(m) * n
    prog.linear("zero", sp.vstack([x.eye("qx", first) - x.eye("qx", first + n - 1),
                                   x.eye("qy", first) - x.eye("qy", first + n - 1)]), 0.0)
    # linear inequalities (expr >= 0)
    lin_rows, lin_const = [], []
    if m > 1:
        w = iu.users
        kz = block._k_idx[zi]
        jn = (zi // (k * n)) * n + zi % n  # the (j, n) of each needed link
        wx, wy = w[kz, 0], w[kz, 1]
        # linearised ||q_j - w_k||^2 - slack >= 0
        lin_rows.append(x.eye("qx", jn, 2.0 * (V["qrx"][jn] - wx)) + x.eye("qy", jn, 2.0 * (V["qry"][jn] - wy))
                        - x.eye("slack"))
        lin_const.append(wx**2 + wy**2 - V["r2"][jn])
        nt = len(block._terms)
        if nt:  # sum of the log-sum-exp's exponentials <= 1
            rows = np.repeat(np.arange(nt), m)
            summ = sp.csr_matrix((np.ones(nt * m), (rows, np.arange(nt * m))), shape=(nt, nt * m))
            lin_rows.append(-x.put("u", summ))
            lin_const.append(np.ones(nt))
        dn = block._dn
        lin_rows.append(x.put("qx", sp.diags(V["gx"]) @ dn) + x.put("qy", sp.diags(V["gy"]) @ dn))
        lin_const.append(V["gc"] - (iu.d_min * (1 + FEAS_MARGIN)) ** 2)
    if block.objective == "min":
        lin_rows.append(lb - x.put("eta", np.ones((k, 1))))
        lin_const.append(lb_const)
    if lin_rows:
        prog.linear("nonneg", sp.vstack(lin_rows), np.concatenate(lin_const))
    # second-order cones
    ones = np.ones(mn)
    prog.cones("soc", [(x.eye("s"), 1.0), (x.eye("qx", None, 2.0), 0.0), (x.eye("qy", None, 2.0), 0.0),
                       (x.eye("s"), -1.0)])  # qx^2 + qy^2 <= s
    steps = (np.arange(m)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    zero = sp.csr_matrix((len(steps), x.n))
    prog.cones("soc", [(zero, iu.max_step * (1 - FEAS_MARGIN)),
                       (x.eye("qx", steps + 1) - x.eye("qx", steps), 0.0),
                       (x.eye("qy", steps + 1) - x.eye("qy", steps), 0.0)])  # speed
    prog.cones("soc", [(sp.csr_matrix((mn, x.n)), float(V["radius"]) * ones),
                       (x.eye("qx"), -V["qrx"]), (x.eye("qy"), -V["qry"])])  # trust region
    # exponential cones (x, y, z): y exp(x / y) <= z
    if m > 1:
        nz = len(zi)
        zrows = sp.csr_matrix((nz, x.n))
        prog.cones("exp", [(-x.eye("z"), V["cz"][jn]), (zrows, 1.0), (x.eye("slack"), iu.h2)])
        nt = len(block._terms)
        if nt:
            args = [x.put("z", sel) for sel in block._sels] + [sp.csr_matrix((nt, x.n))]
            for r, arg in enumerate(args):  # exp(arg_r - t) <= u_r
                prog.cones("exp", [(arg - x.eye("t"), 0.0), (sp.csr_matrix((nt, x.n)), 1.0),
                                   (x.eye("u", np.arange(nt) * m + r), 0.0)])
    c = prog.c
    if block.objective == "min":
        c[x.offset["eta"]] = -1.0
    elif block.objective == "mean":
        c[:] = -np.asarray(lb.sum(axis=0)).ravel() / k
    else:
        prog.cones("exp", [(x.eye("v"), 0.0), (x.zeros(k), 1.0), (lb, lb_const)])
        c[x.offset["v"]:x.offset["v"] + k] = -1.0
    return prog


def solve_program(prog, options=None, info=None):
    """Solve a :func:`build` result with Clarabel: ``(concatenated qx, qy or None, status, iterations)``.

    ``info``, a dict, receives Clarabel's raw status under ``"raw_status"``.
    """
    xs, status, iters, raw = solve_clarabel(prog, options)
    if info is not None:
        info["raw_status"] = raw
    if xs is None:
        return None, status, iters
    x = prog.x
    return np.concatenate([x.get("qx", xs), x.get("qy", xs)]), status, iters
