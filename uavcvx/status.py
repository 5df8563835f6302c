"""One status vocabulary for every backend, and one explicit table per backend.

Every solver's own status is mapped to a :class:`Status` through its table below (no substring
matching); a status missing from a table is :attr:`Status.ERROR`. A step is usable only for
:attr:`Status.OPTIMAL` and :attr:`Status.INACCURATE` (``Status.usable``), with one exception:
the non-convex blocks also return IPOPT's last iterate at an iteration or time limit or a
stall (:data:`uavcvx.blocks.nonconvex.LAST_ITERATE_KEPT`). The BCD driver then still checks
every step against the exact constraints and objective.
"""
from __future__ import annotations

from enum import Enum

__all__ = ["Status", "CVXPY_STATUS", "CLARABEL_STATUS", "OSQP_STATUS", "TRUST_CONSTR_STATUS",
           "IPOPT_STATUS", "HIGHS_STATUS", "COLGEN_STATUS", "BACKEND_TABLES", "map_status"]


class Status(str, Enum):
    """What a backend call ended with (a ``str``, so it compares and serialises as its value)."""

    OPTIMAL = "optimal"
    INACCURATE = "inaccurate"          #: a point within relaxed tolerances
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    STALLED = "stalled"                #: stopped making progress; its last iterate may be usable
    INTERRUPTED = "interrupted"        #: the user's Ctrl-C, reported by the backend itself
    ERROR = "error"

    def __str__(self):
        return self.value

    @property
    def usable(self):
        return self in (Status.OPTIMAL, Status.INACCURATE)


#: CVXPY's problem statuses (for every backend run through CVXPY: Clarabel, SCS, HiGHS).
CVXPY_STATUS = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.INACCURATE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.UNBOUNDED,
    "unbounded_inaccurate": Status.UNBOUNDED,
    "infeasible_or_unbounded": Status.INFEASIBLE,
    "user_limit": Status.TIME_LIMIT,  # CVXPY reports iteration and time limits alike
    "solver_error": Status.ERROR,
}

#: Clarabel's own statuses (the directly assembled programs). After "InsufficientProgress" and
#: "MaxIterations" Clarabel returns its last iterate, which :mod:`uavcvx.blocks.cone` uses when
#: it is nearly feasible.
CLARABEL_STATUS = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.UNBOUNDED,
    "AlmostDualInfeasible": Status.UNBOUNDED,
    "MaxIterations": Status.STALLED,
    "MaxTime": Status.TIME_LIMIT,
    "InsufficientProgress": Status.STALLED,
    "NumericalError": Status.ERROR,
    "CallbackTerminated": Status.ERROR,
    "Unsolved": Status.ERROR,
}

#: OSQP's statuses (``info.status`` strings of OSQP 1.x).
OSQP_STATUS = {
    "solved": Status.OPTIMAL,
    "solved inaccurate": Status.INACCURATE,
    "primal infeasible": Status.INFEASIBLE,
    "primal infeasible inaccurate": Status.INFEASIBLE,
    "dual infeasible": Status.UNBOUNDED,
    "dual infeasible inaccurate": Status.UNBOUNDED,
    "maximum iterations reached": Status.ITERATION_LIMIT,
    "run time limit reached": Status.TIME_LIMIT,
    "problem non convex": Status.ERROR,
    "interrupted": Status.INTERRUPTED,
    "unsolved": Status.ERROR,
}

#: SciPy ``minimize(method="trust-constr")`` status codes: 1 gradient tolerance met, 2 step
#: tolerance met, 0 iteration limit (its point is feasible and is checked like any other),
#: 3 stopped by a callback, -1 an error.
TRUST_CONSTR_STATUS = {
    1: Status.OPTIMAL,
    2: Status.OPTIMAL,
    0: Status.INACCURATE,
    3: Status.ERROR,
    -1: Status.ERROR,
}

#: IPOPT's return statuses (``solver.stats()["return_status"]`` through CasADi). IPOPT returns
#: its last iterate in every case; the blocks shorten it to a feasible point and the driver
#: checks it like any other.
IPOPT_STATUS = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.INACCURATE,
    "Feasible_Point_Found": Status.INACCURATE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Diverging_Iterates": Status.UNBOUNDED,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "Search_Direction_Becomes_Too_Small": Status.STALLED,
    "Restoration_Failed": Status.STALLED,
    "User_Requested_Stop": Status.INTERRUPTED,
    "Error_In_Step_Computation": Status.ERROR,
    "Not_Enough_Degrees_Of_Freedom": Status.ERROR,
    "Invalid_Problem_Definition": Status.ERROR,
    "Invalid_Option": Status.ERROR,
    "Invalid_Number_Detected": Status.ERROR,
    "Unrecoverable_Exception": Status.ERROR,
    "NonIpopt_Exception_Thrown": Status.ERROR,
    "Insufficient_Memory": Status.ERROR,
    "Internal_Error": Status.ERROR,
}


#: HiGHS's model statuses (``Highs.getModelStatus().name``), for the directly posed schedule
#: LP. Only an optimal LP's point is used.
HIGHS_STATUS = {
    "kOptimal": Status.OPTIMAL,
    "kInfeasible": Status.INFEASIBLE,
    "kUnboundedOrInfeasible": Status.INFEASIBLE,
    "kUnbounded": Status.UNBOUNDED,
    "kTimeLimit": Status.TIME_LIMIT,
    "kIterationLimit": Status.ITERATION_LIMIT,
    "kInterrupt": Status.INTERRUPTED,
    "kHighsInterrupt": Status.INTERRUPTED,
    "kMemoryLimit": Status.ERROR,
    "kSolveError": Status.ERROR,
    "kModelError": Status.ERROR,
    "kLoadError": Status.ERROR,
    "kPresolveError": Status.ERROR,
    "kPostsolveError": Status.ERROR,
    "kModelEmpty": Status.ERROR,
    "kUnknown": Status.ERROR,
    "kNotset": Status.ERROR,
}


#: How the schedule LP's column generation (:func:`uavcvx.blocks.scheduling.maxmin_colgen`)
#: ended. Its master LP (HiGHS) keeps a feasible schedule from the first round on, so every
#: ending but an error returns that schedule (for the driver to check like any step): at
#: the LP optimum, or at a limit with the gap to the Lagrangian bound in the block's extras.
#: A master LP that fails reports HiGHS's status (:data:`HIGHS_STATUS`).
COLGEN_STATUS = {
    "optimal": Status.OPTIMAL,            # the bounds agree to the tolerance, or nothing prices out
    "no rate": Status.OPTIMAL,            # no link carries rate: the empty schedule
    "time limit": Status.TIME_LIMIT,
    "round limit": Status.ITERATION_LIMIT,
    "no dual weights": Status.STALLED,    # the master's duals on the user rows all zero
    **HIGHS_STATUS,
}


#: Which table maps each backend's statuses: ``(backend, how it is called) -> table``. HiGHS
#: (the schedule LP), SCS and Clarabel inside CVXPY report CVXPY's statuses, which CVXPY has
#: already mapped from the solver's own; Clarabel's directly assembled programs, OSQP's
#: workspace, trust-constr and IPOPT (through CasADi) report their own.
BACKEND_TABLES = {
    ("clarabel", "cvxpy"): CVXPY_STATUS,
    ("clarabel", "direct"): CLARABEL_STATUS,
    ("scs", "cvxpy"): CVXPY_STATUS,
    ("highs", "cvxpy"): CVXPY_STATUS,
    ("highs", "direct"): HIGHS_STATUS,
    ("colgen", "direct"): COLGEN_STATUS,
    ("osqp", "direct"): OSQP_STATUS,
    ("trust-constr", "direct"): TRUST_CONSTR_STATUS,
    ("ipopt", "casadi"): IPOPT_STATUS,
}


def map_status(table, raw):
    """``table[raw]``, or :attr:`Status.ERROR` for a status the table does not know."""
    return table.get(raw, Status.ERROR)
