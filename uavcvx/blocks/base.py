"""Result record shared by every block, and the persistent OSQP workspace of the QP blocks."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp

from ..profiles import check_settings, profile
from ..check import check
from ..status import OSQP_STATUS, Status, map_status


@dataclass
class BlockResult:
    """What one block solve reports.

    Attributes
    ----------
    block : str
        "schedule", "trajectory", "power" or "joint".
    backend : str
        The solver used ("clarabel", "osqp", "highs", "trust-constr", "assignment", ...).
    status : uavcvx.status.Status (a str)
        The solver's status in the package's one vocabulary (each backend's table is in
        :mod:`uavcvx.status`); ``found`` is True only for "optimal" and "inaccurate" with a
        finite point.
    found : bool
        Whether a usable point came back.
    objective : float
        The block's own objective at the returned point (the surrogate value for SCA blocks).
    build_time, solve_time : float [s]
        Time spent building / updating the model, and inside the solver call.
    iterations : int
        Solver iterations, where the solver reports them (else -1).
    extras : dict
        Solver-specific extras (raw status, residuals, ...).
    """

    block: str
    backend: str
    status: str = "optimal"
    found: bool = True
    objective: float = float("nan")
    build_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = -1
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.status, Status):  # one vocabulary: a plain string is mapped
            self.status = Status(self.status) if self.status in Status._value2member_map_ else Status.ERROR

    def to_dict(self):
        d = asdict(self)
        d["status"] = str(self.status)
        d["extras"] = {k: v for k, v in self.extras.items()
                       if isinstance(v, (int, float, str, bool, type(None)))}
        return d


class OSQPWorkspace:
    """One OSQP workspace kept across calls: while the sparsity pattern of ``P`` and ``A`` is
    unchanged, later calls only update the data and OSQP warm-starts from its last solution."""

    def __init__(self):
        self._solver = None
        self._pattern = None

    def solve(self, P, q, A, lo, hi, options=None):
        """Solve ``min 1/2 x'Px + q'x s.t. lo <= Ax <= hi``; returns ``(x or None, status, iterations)``.

        ``options`` (OSQP settings) give a one-off workspace; the cached one is left as it is.
        """
        import osqp

        pu = sp.triu(P, format="csc")
        pattern = (A.shape, A.nnz, pu.nnz)
        if options:
            check_settings("osqp", dict(options), "solver options")
            solver = osqp.OSQP()
            solver.setup(P=pu, q=q, A=A, l=lo, u=hi, verbose=False, **dict(profile("osqp"), **options))
        elif self._solver is not None and self._pattern == pattern:
            solver = self._solver
            solver.update(q=q, l=lo, u=hi, Ax=A.data, Px=pu.data)
        else:
            self._solver = None  # cached only once its setup has succeeded
            solver = osqp.OSQP()
            solver.setup(P=pu, q=q, A=A, l=lo, u=hi, verbose=False, warm_starting=True, **profile("osqp"))
            self._solver, self._pattern = solver, pattern
        res = solver.solve(raise_error=False)
        status = map_status(OSQP_STATUS, str(res.info.status))
        x = None if res.x is None else np.asarray(res.x)
        return x, status, int(res.info.iter)


def back_to_feasible(scenario, q0, p0, q1, p1, a, steps=30):
    """Largest t in [0, 1] with ``(q0, p0) + t ((q1, p1) - (q0, p0))`` feasible by ``check``.

    A solver may stop (trust-constr at its iteration limit) or meet its constraints only to its
    tolerance (OSQP) at a point that violates the speed or collision limits by a hair; the start
    is feasible and the speed set is convex, so the step is shortened by bisection until the
    point passes the independent check. Returns ``(q, p, t)``.
    """
    def point(t):
        q = q0 + t * (q1 - q0)
        q[:, -1] = q[:, 0]
        return q, np.clip(p0 + t * (p1 - p0), 0.0, scenario.p_max)

    if check(scenario, trajectory=q1, power=p1, schedule=a).ok:
        return q1, p1, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        q, p = point(mid)
        if check(scenario, trajectory=q, power=p, schedule=a).ok:
            lo = mid
        else:
            hi = mid
    q, p = point(lo)
    return q, p, lo
