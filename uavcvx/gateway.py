"""The one gateway through which every backend call goes.

It applies the solver profile, maps the backend's status to one vocabulary, times the call,
catches every exception a backend may raise, and rejects non-finite points. It never raises:
a failure comes back as an :class:`Attempt` with ``found=False``; the BCD driver then retries
(smaller trust region, another backend) or keeps the previous iterate, and records each fault.
"""
from __future__ import annotations

import os
import threading
import sys
import time
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass

import numpy as np

from . import interrupt
from .errors import OptionsError
from .profiles import check_settings, profile
from .quiet import quiet_warnings
from .status import CVXPY_STATUS, Status, map_status

__all__ = ["Attempt", "solve_cvxpy", "call_backend", "CVXPY_NAMES"]

#: uavcvx backend name -> CVXPY solver name.
CVXPY_NAMES = {"clarabel": "CLARABEL", "scs": "SCS", "highs": "HIGHS", "osqp": "OSQP"}


_highs_banner_done = False

#: Held around every HiGHS call: separate HiGHS instances in concurrent threads share HiGHS's
#: global task scheduler, which is not safe to use from several threads at once, so portfolio
#: members racing in threads take their (short) schedule LPs one at a time.
HIGHS_LOCK = threading.RLock()


@dataclass
class Attempt:
    """One backend call: what was asked and what came back."""

    backend: str
    status: str
    found: bool
    solve_time: float
    wall_time: float
    iterations: int = -1
    raw_status: str = ""
    error: str = ""
    #: the solver stopped at its own time limit (SCS's ``time_limit_secs``), whatever the status
    own_time_limit: bool = False

    def to_dict(self):
        return asdict(self)

    def extras(self):
        """The block record's ``extras`` of a solve through CVXPY: raw status, error, wall time,
        and ``own_time_limit`` when it is set."""
        out = {"raw_status": self.raw_status, "error": self.error, "wall_time": self.wall_time,
               "direct": False}
        if self.own_time_limit:
            out["own_time_limit"] = True
        return out


@contextmanager
def _quiet_stdout_fd():
    """Silence C-level writes to stdout (the HiGHS banner, printed once per process)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured): nothing to silence
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _values_finite(problem):
    for v in problem.variables():
        if v.value is None or not np.all(np.isfinite(v.value)):
            return False
    return True


class _Interrupted(Exception):
    pass


#: SCS's status value when it caught SIGINT itself (it installs its own handler while it runs).
SCS_SIGINT = -5


def _solve_scs(problem, opts):
    """``problem.solve(solver="SCS")`` in its three documented steps, so that SCS's own report of
    the user's Ctrl-C (which CVXPY turns into a generic solver error) is seen as an interrupt.
    Returns SCS's own status text (e.g. "solved (inaccurate - reached time_limit_secs)")."""
    data, chain, inverse = problem.get_problem_data("SCS")
    raw = chain.solve_via_data(problem, data, False, False, opts)
    info = raw.get("info", {}) if isinstance(raw, dict) else {}
    if info.get("status_val") == SCS_SIGINT:
        raise _Interrupted
    problem.unpack_results(raw, chain, inverse)
    return str(info.get("status", ""))


def silence_highs_banner():
    """HiGHS prints a banner at its first instance in a process: create that one silently."""
    with HIGHS_LOCK:
        _silence_highs_banner()


def _silence_highs_banner():
    global _highs_banner_done
    if not _highs_banner_done:
        with _quiet_stdout_fd():
            import highspy

            highspy.Highs()
        _highs_banner_done = True


def solve_cvxpy(problem, backend, **overrides) -> Attempt:
    """Solve a CVXPY problem with ``backend`` ("clarabel", "scs", "highs", "osqp")."""
    import cvxpy as cp

    opts = profile(backend)
    opts.update(check_settings(backend, dict(overrides), "solver options"))
    name = CVXPY_NAMES[backend]
    t0 = time.perf_counter()
    err = ""
    own_text = ""
    try:
        if backend == "highs":
            silence_highs_banner()
        # inaccuracy is reported through the status
        with quiet_warnings(), (HIGHS_LOCK if backend == "highs" else nullcontext()):
            if backend == "scs":
                own_text = _solve_scs(problem, opts)
            else:
                problem.solve(solver=name, **opts)
        raw = str(problem.status)
        status = map_status(CVXPY_STATUS, raw)
    except _Interrupted:
        raw, status, err = "interrupted", Status.INTERRUPTED, "SCS caught the user's interrupt (SIGINT)"
        interrupt.request()
    except cp.error.SolverError as exc:
        raw, status, err = "solver_error", Status.ERROR, str(exc)
    except Exception as exc:  # a backend crash must never escape the gateway
        raw, status, err = "exception", Status.ERROR, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    found = status.usable and _values_finite(problem)
    if status.usable and not found:
        status, err = Status.ERROR, err or "non-finite values returned"
    try:
        stats = problem.solver_stats
    except Exception:
        stats = None
    st = getattr(stats, "solve_time", None) if stats is not None else None
    solve_time = float(st) if st is not None and np.isfinite(st) and st <= wall else wall
    iters = getattr(stats, "num_iters", None) if stats is not None else None
    return Attempt(backend, status, found, solve_time, wall, int(iters) if iters else -1, raw, err,
                   own_time_limit="time_limit" in own_text)


def call_backend(backend, fn):
    """Run ``fn() -> (x, status, iterations)`` for a non-CVXPY backend (OSQP, trust-constr).

    Returns ``(x or None, Attempt)``; exceptions and non-finite ``x`` become failed attempts.
    """
    t0 = time.perf_counter()
    err = ""
    try:
        x, status, iters = fn()
    except OptionsError:  # invalid settings are the caller's error, not a solver fault
        raise
    except Exception as exc:
        x, status, iters, err = None, Status.ERROR, -1, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    status = Status(status)
    if x is not None and not np.all(np.isfinite(x)):
        x, status, err = None, Status.ERROR, "non-finite values returned"
    found = x is not None and status.usable
    return (x if found else None), Attempt(backend, status, found, wall, wall, int(iters), status, err)
