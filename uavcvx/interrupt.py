"""Safe interruption of a solve by Ctrl-C (SIGINT).

While :func:`uavcvx.solve` runs in the main thread, the first SIGINT only sets a flag: the BCD
driver stops after the block call that is under way (a Clarabel, HiGHS, OSQP or SCS call cannot
be cut short from Python; IPOPT and trust-constr check the flag at each of their iterations and
stop there; a step a call returns is still checked, and kept if it is feasible and not worse) and
returns the best feasible point so far with ``Solution.status == "interrupted"``. The handler
that was in place before is then restored, so a second SIGINT acts as it would have without
uavcvx (a ``KeyboardInterrupt`` in Python; the ``uavcvx`` command makes it end the process at
once). A backend that reports the user's interrupt itself (OSQP's "interrupted") counts as the
same request.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["interrupt_guard", "requested", "request", "SECOND_SIGINT_KILLS"]

_state = {"requested": False, "depth": 0}

#: What a second SIGINT does after the first was caught: ``False`` restores the handler that was
#: in place (Python's default raises KeyboardInterrupt); ``True`` (set by the ``uavcvx`` command)
#: restores the operating system's default, which ends the process at once, even inside a
#: native solver call.
SECOND_SIGINT_KILLS = False


def requested() -> bool:
    """Has the user asked to stop (since the outermost :func:`interrupt_guard` began)?"""
    return _state["requested"]


def request():
    """Record a stop request (a backend reported the user's interrupt)."""
    _state["requested"] = True


@contextmanager
def interrupt_guard():
    """Catch the first SIGINT while the block runs (main thread only; nested use is a no-op)."""
    outer = _state["depth"] == 0
    _state["depth"] += 1
    previous = None
    installed = False
    if outer:
        _state["requested"] = False
        if threading.current_thread() is threading.main_thread():
            try:
                previous = signal.getsignal(signal.SIGINT)

                def first(signum, frame):
                    _state["requested"] = True
                    signal.signal(signal.SIGINT, signal.SIG_DFL if SECOND_SIGINT_KILLS else previous)

                signal.signal(signal.SIGINT, first)
                installed = True
            except (ValueError, OSError):  # no signals here (an embedded interpreter)
                installed = False
    try:
        yield
    finally:
        _state["depth"] -= 1
        if outer and installed:
            signal.signal(signal.SIGINT, previous)
