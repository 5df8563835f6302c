"""Cone programs assembled directly for Clarabel, without CVXPY.

The SCA trajectory and power blocks state their convex subproblems in CVXPY (the readable
reference, ``model="cvxpy"``) and assemble the same program here for the hot path
(``model="direct"``):

.. math::
    \\min_x\\ c^T x \\quad \\text{s.t.}\\quad A x + s = b,\\ s \\in \\mathcal K

Every cone entry is an affine expression ``e = a^T x + d`` of the variables; it becomes the row
``-a`` of ``A`` and the entry ``d`` of ``b``. :class:`Variables` names column ranges of ``x``;
:class:`ConeProgram` collects cone blocks and hands them to Clarabel, whose statuses are mapped
by :data:`uavcvx.status.CLARABEL_STATUS`. After "InsufficientProgress" or "MaxIterations"
(:attr:`Status.STALLED`) Clarabel's last iterate is used, as ``"inaccurate"``, when its primal
residual is below :data:`ACCEPT_RESIDUAL` (as CVXPY's ``accept_unknown`` does); the driver
re-checks every returned step against the exact constraints and the exact objective before it
accepts it.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..profiles import check_settings, profile
from ..status import CLARABEL_STATUS, Status, map_status

__all__ = ["Variables", "ConeProgram", "ACCEPT_RESIDUAL", "SETUP_SECONDS_PER_NNZ", "NOT_REPEATED",
           "RETRY_UNEQUILIBRATED", "clarabel_settings", "solve_clarabel", "solve_qp_clarabel"]

#: Largest primal residual (Clarabel's ``r_prim``, relative) at which a stalled iterate is used.
ACCEPT_RESIDUAL = 1e-5
#: Seconds of Clarabel setup per nonzero of ``A`` assumed before any setup has been timed in
#: this process (measured here: 0.8e-6 at 150 000 nonzeros, 1.6e-6 at 2.1 million, where the
#: analysis of the KKT factorisation takes 3 s). The largest rate timed since, on a program
#: of at least :data:`SETUP_TIMED_NNZ` nonzeros (below that fixed costs dominate), replaces it.
SETUP_SECONDS_PER_NNZ = 1.5e-6
SETUP_TIMED_NNZ = 100_000
_setup = {"rate": SETUP_SECONDS_PER_NNZ}  # the setup rate used for predictions [s per nonzero]
#: Clarabel's ends after which a ``quick_first`` solve (:func:`solve_clarabel`) is not repeated
#: with the refinement: solved, out of time, or stopped by the user's interrupt.
NOT_REPEATED = ("Solved", "MaxTime", "CallbackTerminated")
#: Clarabel's ends after which a program without a usable point is solved once more with its
#: equilibration off.
RETRY_UNEQUILIBRATED = ("InsufficientProgress", "NumericalError")


class Variables:
    """Named, contiguous column ranges of the variable vector ``x``."""

    def __init__(self):
        self.offset, self.size, self.n = {}, {}, 0

    def add(self, name, size):
        self.offset[name], self.size[name] = self.n, int(size)
        self.n += int(size)

    def put(self, name, mat):
        """``mat`` (rows x size of ``name``) placed at the variable's columns: (rows x n) CSR in
        canonical form (sorted column indices, duplicates summed; a sparse ``mat`` keeps its
        stored zeros, a dense one is stored without its zeros)."""
        if sp.issparse(mat):  # shift the column indices of its canonical CSR form
            mat = sp.csr_matrix(mat, copy=True)
            mat.sum_duplicates()
            return sp.csr_matrix((mat.data, mat.indices + self.offset[name], mat.indptr),
                                 shape=(mat.shape[0], self.n))
        mat = sp.coo_matrix(mat)
        return sp.csr_matrix((mat.data, (mat.row, mat.col + self.offset[name])), shape=(mat.shape[0], self.n))

    def eye(self, name, idx=None, scale=1.0):
        """Rows selecting ``scale * name[idx]`` (all of ``name`` by default): one entry per row,
        stored even where ``scale`` is zero."""
        size = self.size[name]
        idx = np.arange(size) if idx is None else np.asarray(idx)
        vals = np.array(np.broadcast_to(np.asarray(scale, dtype=float), idx.shape), dtype=float).ravel()
        cols = idx.astype(np.int64).ravel()
        if np.any((cols < 0) | (cols >= size)):
            raise IndexError(f"{name}: index out of range 0..{size - 1}")
        return sp.csr_matrix((vals, cols + self.offset[name], np.arange(len(cols) + 1)), shape=(len(cols), self.n))

    def zeros(self, rows):
        """``rows`` all-zero rows (a constant cone entry)."""
        return sp.csr_matrix((rows, self.n))

    def get(self, name, x):
        """The slice of the solution vector ``x`` that holds ``name``."""
        o = self.offset[name]
        return np.asarray(x)[o:o + self.size[name]]


class ConeProgram:
    """Cone blocks in order; each block is ``count`` cones of dimension ``dim``."""

    def __init__(self, variables):
        self.x = variables
        self.blocks = []  # (kind, dim, count, A rows (csr), b)
        self.c = np.zeros(variables.n)

    def cones(self, kind, comps):
        """``comps``: one (matrix, constant) per cone component, each with ``count`` rows.

        ``kind`` is "zero" (entries = 0), "nonneg" (>= 0), "soc" (first component >= norm of
        the others) or "exp" (components (a, b, c) with ``b exp(a / b) <= c``).
        """
        dim, count = len(comps), comps[0][0].shape[0]
        if count == 0:
            return
        mats = sp.vstack([c[0] for c in comps], format="csr")
        consts = np.concatenate([np.broadcast_to(np.asarray(c[1], dtype=float), (count,)) for c in comps])
        perm = (np.arange(count)[:, None] + count * np.arange(dim)[None, :]).ravel()  # cone-major rows
        self.blocks.append((kind, dim, count, -mats[perm], consts[perm]))

    def linear(self, kind, mat, const):
        """``mat x + const`` in the zero ("zero") or nonnegative ("nonneg") cone."""
        self.cones(kind, [(mat, const)])

    def assemble(self):
        """``(A (csc), b, cones)`` in Clarabel's form."""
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
            elif kind == "exp":
                cones.extend(clarabel.ExponentialConeT() for _ in range(count))
            else:  # pragma: no cover - a modelling bug
                raise ValueError(f"unknown cone kind {kind!r}")
        return a, b, cones


def clarabel_settings(options=None):
    """Clarabel's settings as :func:`solve_clarabel` starts from them: quiet, the "clarabel"
    profile, then ``options`` (checked against Clarabel's setting names)."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, val in {**profile("clarabel"), **check_settings("clarabel", dict(options or {}), "solver options")}.items():
        setattr(settings, key, val)
    return settings


def solve_clarabel(program, options=None, quick_first=False, info=None):
    """Solve a :class:`ConeProgram` with Clarabel under the "clarabel" profile.

    Returns
    -------
    x : ndarray (n,) or None
        The solution, or None when no usable point came back.
    status : str
        From :data:`CLARABEL_STATUS` ("stalled" becomes "inaccurate" when its iterate is used).
    iterations : int
    raw : str
        Clarabel's own status ("NotStarted" when the time limit could not cover the setup).

    A ``time_limit`` (in ``options`` or the profile) counts from this call: the assembly and
    Clarabel's setup come off it before the iterations start, and a program whose setup is
    predicted (from the largest setup time per nonzero timed in this process, at first
    :data:`SETUP_SECONDS_PER_NNZ`) to outlast the limit is not started.

    ``quick_first``: solve first without Clarabel's iterative refinement of its linear-system
    solves (unless the settings have it off already). Unless that ends in :data:`NOT_REPEATED`
    or with a primal residual within ``tol_feas``, solve again with the refinement, within what
    is left of the time limit, ``iterations`` counting both solves.

    A solve that ends in :data:`RETRY_UNEQUILIBRATED` without a usable point is repeated once
    with Clarabel's equilibration off (within what is left of the time limit; ``iterations``
    counts both): on badly scaled programs (the power programs of users crowded under a UAV,
    coefficients over twelve orders of magnitude) the scaled problem stalls where the unscaled
    one solves. ``info``, a dict, then receives the first solve's raw status under
    ``"unequilibrated_after"``. Programs that solve today are untouched.
    """
    started = time.perf_counter()
    a, b, cones = program.assemble()
    settings = clarabel_settings(options)
    limit = settings.time_limit
    if np.isfinite(limit) and time.perf_counter() - started + _setup["rate"] * a.nnz > limit:
        return None, Status.TIME_LIMIT, 0, "NotStarted"  # its setup alone would overrun the limit
    quick = quick_first and settings.iterative_refinement_enable
    if quick:
        settings.iterative_refinement_enable = False
    no_p = sp.csc_matrix((program.x.n, program.x.n))
    sol = _setup_and_solve(no_p, program.c, a, b, cones, settings, started, limit)
    first = 0
    if quick and str(sol.status) not in NOT_REPEATED and not sol.r_prim <= settings.tol_feas:
        # again, with the refinement: what it buys is feasibility; a point feasible to Clarabel's own
        # tolerance is kept as it ended (the driver checks it and its exact objective)
        first = int(sol.iterations)
        settings.iterative_refinement_enable = True
        sol = _setup_and_solve(no_p, program.c, a, b, cones, settings, started, limit)
    raw, status, x = _judged(sol)
    if not status.usable and raw in RETRY_UNEQUILIBRATED and settings.equilibrate_enable:
        first += int(sol.iterations)
        if info is not None:
            info["unequilibrated_after"] = raw
        settings.equilibrate_enable = False
        sol = _setup_and_solve(no_p, program.c, a, b, cones, settings, started, limit)
        raw, status, x = _judged(sol)
    iters = int(sol.iterations) + first
    if not status.usable:
        return None, status, iters, raw
    return x, status, iters, raw


def _judged(sol):
    """Clarabel's raw status, its :class:`Status` and ``x`` (a stalled end is "inaccurate" when
    its iterate is nearly feasible, else "error")."""
    raw = str(sol.status)
    status = map_status(CLARABEL_STATUS, raw)
    x = np.asarray(sol.x, dtype=float)
    if status is Status.STALLED:
        usable = np.isfinite(sol.r_prim) and sol.r_prim <= ACCEPT_RESIDUAL and np.all(np.isfinite(x))
        status = Status.INACCURATE if usable else Status.ERROR
    return raw, status, x


def solve_qp_clarabel(p_mat, q, a, lo, hi, options=None):
    """``min 1/2 x' P x + q' x`` subject to ``lo <= A x <= hi`` with Clarabel.

    Rows with ``lo == hi`` become equalities, the finite sides of the others inequalities
    (infinite ones are left out). The settings are :func:`clarabel_settings`' (a
    ``time_limit`` counts from this call, as in :func:`solve_clarabel`).

    Parameters
    ----------
    p_mat : sparse (n, n), symmetric positive semidefinite (its upper triangle is used)
    q : ndarray (n,)
    a : sparse (m, n); lo, hi : ndarray (m,), entries may be -inf / +inf

    Returns
    -------
    (x (n,) or None, Status, iterations, Clarabel's raw status), as :func:`solve_clarabel`.
    """
    import clarabel

    started = time.perf_counter()
    a = sp.csr_matrix(a)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    eq = np.isfinite(lo) & (lo == hi)
    up = np.isfinite(hi) & ~eq
    dn = np.isfinite(lo) & ~eq
    rows = sp.vstack([a[eq], a[up], -a[dn]], format="csc")
    b = np.concatenate([hi[eq], hi[up], -lo[dn]])
    n_eq, n_ineq = int(eq.sum()), int(up.sum() + dn.sum())
    cones = ([clarabel.ZeroConeT(n_eq)] if n_eq else []) + ([clarabel.NonnegativeConeT(n_ineq)] if n_ineq else [])
    settings = clarabel_settings(options)
    sol = _setup_and_solve(sp.triu(p_mat, format="csc"), np.asarray(q, dtype=float), rows, b, cones, settings,
                           started, settings.time_limit)
    raw, status, x = _judged(sol)
    if not status.usable:
        return None, status, int(sol.iterations), raw
    return x, status, int(sol.iterations), raw


def _setup_and_solve(p_mat, c, a, b, cones, settings, started, limit):
    """Set Clarabel up (``P`` upper triangular, CSC) and solve; a finite ``limit`` [s] counts
    from ``started``."""
    import clarabel

    t_setup = time.perf_counter()
    solver = clarabel.DefaultSolver(p_mat, c, a, b, cones, settings)
    now = time.perf_counter()
    if a.nnz >= SETUP_TIMED_NNZ:
        _setup["rate"] = max(_setup["rate"], (now - t_setup) / a.nnz)
    if np.isfinite(limit):
        # Clarabel's clock starts in solve(): the assembly and its own setup (equilibration, the
        # analysis of the KKT factorisation; seconds on the largest programs) come off the limit
        settings.time_limit = max(limit - (now - started), 1e-3)
        try:
            solver.update(settings=settings)
        except (AttributeError, TypeError):  # a Clarabel without settings updates: its own clock only
            pass
    return solver.solve()
