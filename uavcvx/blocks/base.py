"""Result record shared by every block."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass
class BlockResult:
    """What one block solve reports.

    Attributes
    ----------
    block : str
        "schedule", "trajectory", "power" or "joint".
    backend : str
        The solver used ("clarabel", "osqp", "highs", "trust-constr", "assignment", ...).
    status : str
        The solver's status mapped to "optimal", "inaccurate", "infeasible", "error" or
        "time_limit"; ``found`` is True only for "optimal" and "inaccurate" with a finite point.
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

    def to_dict(self):
        d = asdict(self)
        d["extras"] = {k: v for k, v in self.extras.items()
                       if isinstance(v, (int, float, str, bool, type(None)))}
        return d
