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

from ..profiles import profile


class _Vars:
    def __init__(self):
        self.offset, self.size, self.n = {}, {}, 0

    def add(self, name, size):
        self.offset[name], self.size[name] = self.n, int(size)
        self.n += int(size)

    def put(self, name, mat):
        """``mat`` (rows x size of ``name``) placed at the variable's columns (rows x n)."""
        mat = sp.coo_matrix(mat)
        return sp.csr_matrix((mat.data, (mat.row, mat.col + self.offset[name])), shape=(mat.shape[0], self.n))

    def eye(self, name, idx=None, scale=1.0):
        """Rows selecting ``scale * name[idx]``."""
        size = self.size[name]
        idx = np.arange(size) if idx is None else np.asarray(idx)
        vals = np.broadcast_to(np.asarray(scale, dtype=float), idx.shape)
        return self.put(name, sp.csr_matrix((vals, (np.arange(len(idx)), idx)), shape=(len(idx), size)))


class _Program:
    """Cone blocks in order; each block is ``count`` cones of dimension ``dim``."""

    def __init__(self):
        self.blocks = []  # (kind, dim, count, A_rows (csr), b)

    def cones(self, kind, comps):
        """``comps``: one (matrix, constant) per cone component, each with ``count`` rows."""
        dim, count = len(comps), comps[0][0].shape[0]
        if count == 0:
            return
        mats = sp.vstack([c[0] for c in comps], format="csr")
        consts = np.concatenate([np.broadcast_to(np.asarray(c[1], dtype=float), (count,)) for c in comps])
        perm = (np.arange(count)[:, None] + count * np.arange(dim)[None, :]).ravel()  # cone-major rows
        self.blocks.append((kind, dim, count, -mats[perm], consts[perm]))

    def linear(self, kind, mat, const):
        self.cones(kind, [(mat, const)])

    def assemble(self):
        import clarabel

        a = sp.vstack([blk[3] for blk in self.blocks], format="csc")
        b = np.concatenate([blk[4] for blk in self.blocks])
        cones = []
        for kind, dim, count, _, _ in self.blocks:
            if kind == "zero":
                cones.append(clarabel.ZeroConeT(count))
            elif kind == "nonneg":
                cones.append(clarabel.NonnegativeConeT(count))
            elif kind == "soc":
                cones.extend(clarabel.SecondOrderConeT(dim) for _ in range(count))
            else:
                cones.extend(clarabel.ExponentialConeT() for _ in range(count))
        return a, b, cones


def build(block, V):
    """Assemble ``(c, A, b, cones, vars)`` for the expansion-point values ``V`` of ``block``."""
    from .trajectory import FEAS_MARGIN

    sc, iu = block.scenario, block.iu
    m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
    mn = m * n
    x = _Vars()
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
    prog = _Program()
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
    c = np.zeros(x.n)
    if block.objective == "min":
        c[x.offset["eta"]] = -1.0
    elif block.objective == "mean":
        c = -np.asarray(lb.sum(axis=0)).ravel() / k
    else:
        prog.cones("exp", [(x.eye("v"), 0.0), (sp.csr_matrix((k, x.n)), 1.0), (lb, lb_const)])
        c[x.offset["v"]:x.offset["v"] + k] = -1.0
    a, b, cones = prog.assemble()
    return c, a, b, cones, x


def solve_program(prog, options=None):
    """Solve a :func:`build` result with Clarabel: ``(concatenated qx, qy or None, status, iterations)``."""
    import clarabel

    c, a, b, cones, x = prog
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, val in {**profile("clarabel"), **(options or {})}.items():
        setattr(settings, key, val)
    solver = clarabel.DefaultSolver(sp.csc_matrix((x.n, x.n)), c, a, b, cones, settings)
    sol = solver.solve()
    status = {"Solved": "optimal", "AlmostSolved": "inaccurate"}.get(str(sol.status), str(sol.status).lower())
    if status not in ("optimal", "inaccurate"):
        return None, status, int(sol.iterations)
    xs = np.asarray(sol.x)
    o = x.offset
    return np.concatenate([xs[o["qx"]:o["qx"] + x.size["qx"]], xs[o["qy"]:o["qy"] + x.size["qy"]]]), status, int(sol.iterations)
