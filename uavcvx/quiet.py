"""Warnings silenced around backend calls, safely across threads.

The start portfolio races its members in threads (:func:`uavcvx.portfolio.race`), and each
member calls CVXPY, scikit-learn and SciPy, whose warnings (an inaccurate solution, a K-means
convergence warning) the package reports through its own statuses instead. Python keeps one
list of warning filters for the whole process, and :class:`warnings.catch_warnings` saves and
restores that list per ``with`` block: when two threads overlap, the first to leave restores
the filters under the second (whose warnings then show), and the second, leaving, restores
the list as it was *inside* the first block, so the process is left ignoring every warning.
:func:`quiet_warnings` counts the threads inside instead: the filters are saved when the first
enters and put back when the last leaves.
"""
from __future__ import annotations

import threading
import warnings
from contextlib import contextmanager

__all__ = ["quiet_warnings"]

_lock = threading.Lock()
_inside = 0
_saved = None


def _filters_changed():
    # the module's per-location "already shown" registries are keyed on a filters version
    bump = getattr(warnings, "_filters_mutated", None)
    if bump is not None:
        bump()


@contextmanager
def quiet_warnings():
    """Ignore every warning while any thread is inside; on the last thread's exit, the process's
    warning filters are the ones it had before the first thread entered."""
    global _inside, _saved
    with _lock:
        if _inside == 0:
            _saved = list(warnings.filters)
            warnings.simplefilter("ignore")
        _inside += 1
    try:
        yield
    finally:
        with _lock:
            _inside -= 1
            if _inside == 0:
                warnings.filters[:] = _saved
                _saved = None
                _filters_changed()
