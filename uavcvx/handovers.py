"""Hand-over extrapolation: move the schedule's hand-overs on along the way they have been drifting.

On large networks the BCD's slow progress is hand-overs sliding: each schedule LP gives a
UAV's slot next to a hand-over to the other user, the trajectory step then bends the path
towards that user, and the next LP moves the hand-over one slot further (solvers/README.md,
"The large-network defaults"). So a hand-over that has kept moving for many iterations moves
about one slot every one to three. :func:`extend_handovers` takes the schedule of the latest LP
and moves each hand-over that moved since an earlier LP up to ``span`` slots further the same
way; the BCD driver (:meth:`uavcvx.bcd.BCDDriver.handover_step`) takes a trajectory step on that
schedule, solves the schedule LP at the new point and keeps the result only if the objective
rose, so the run stays monotone and feasible.
"""
from __future__ import annotations

import numpy as np

__all__ = ["served_users", "extend_handovers", "HANDOVER_SPAN", "HANDOVER_SPAN_MAX", "HANDOVER_LAG",
           "HANDOVER_PAUSE"]

#: Slots a drifting hand-over is first moved on by.
HANDOVER_SPAN = 2
#: The largest move [slots]: the span doubles after an accepted step up to this, and halves
#: after a rejected one.
HANDOVER_SPAN_MAX = 4
#: A hand-over counts as drifting when it moved between the LP this many iterations back and
#: the latest (it moves about one slot every one to three LPs).
HANDOVER_LAG = 2
#: Iterations without a trial after one at a span of 1 was rejected.
HANDOVER_PAUSE = 4


def served_users(schedule):
    """The user each UAV serves in each slot.

    Parameters
    ----------
    schedule : ndarray (M, K, N), entries in [0, 1]

    Returns
    -------
    ndarray (M, N) of int: the user with the UAV's largest share in that slot if that share is
    above one half, else -1 (a silent or time-shared slot).
    """
    a = np.asarray(schedule, dtype=float)
    return np.where(a.max(axis=1) > 0.5, a.argmax(axis=1), -1)


def extend_handovers(schedule, before, now, span):
    """Move each hand-over that moved from ``before`` to ``now`` up to ``span`` slots further on.

    A slot n of UAV m whose served user changed from ``old`` to ``new`` (both users, not -1)
    while its neighbour n - d (d = +1 or -1, slots taken cyclically: the path is periodic)
    was already ``new`` is a hand-over from ``new`` to ``old`` that moved by d. Its next slots
    n + d, n + 2d, ... (up to ``span`` of them) are handed to ``new`` while they are served
    by ``old`` and ``new`` is not served by another UAV there, so both of the schedule's sum
    constraints still hold.

    Parameters
    ----------
    schedule : ndarray (M, K, N), entries in [0, 1], the latest schedule
    before, now : ndarray (M, N) of int, :func:`served_users` of an earlier and of the latest
        schedule
    span : int >= 0, the most slots a hand-over is moved on by

    Returns
    -------
    (ndarray (M, K, N), int): the moved schedule (a copy) and the number of slots handed over.
    """
    a = np.array(schedule, dtype=float)
    n_slots = a.shape[2]
    moved = 0
    for m, n in np.argwhere((before != now) & (before >= 0) & (now >= 0)):
        new, old = now[m, n], before[m, n]
        for d in (1, -1):
            if now[m, (n - d) % n_slots] != new:
                continue
            j = n
            for _ in range(int(span)):
                j = (j + d) % n_slots
                if now[m, j] != old or a[m, new, j] > 0.5:
                    break
                if a[:, new, j].sum() - a[m, new, j] > 1e-9:  # another UAV serves ``new`` there
                    break
                a[m, :, j] = 0.0
                a[m, new, j] = 1.0
                moved += 1
    return a, moved
