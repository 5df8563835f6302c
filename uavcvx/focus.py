"""Focused trajectory steps: most steps move only the UAV-slots that moved most in the last one.

Late in a run most of a BCD iteration's movement is in a few places: at M = 5, K = 20, N = 400
(solvers/README.md, "Focused trajectory steps") the UAV-slots that moved most in one iteration
(the top fifth, widened by two slots each way) held 96-98 % of the next iteration's movement
from the fifth iteration on. A trajectory step that moves only those, holding the others where
they are (``moving=`` of the SCA trajectory and joint steps, :func:`uavcvx.blocks.trajectory.check_moving`),
is a smaller program with most of the step's gain. The BCD driver
(:class:`uavcvx.bcd.BCDDriver`, ``focus=True``) takes such a step on two iterations of every
:data:`FOCUS_EVERY`, the ordinary step on the third, and the ordinary step whenever the focused
one is not kept; when the stopping rule fires it turns the focus off and goes on for at least
another window, so the run ends on ordinary steps.
"""
from __future__ import annotations

import numpy as np

__all__ = ["FOCUS_SHARE", "FOCUS_WIDEN", "FOCUS_EVERY", "focus_mask"]

#: The share of UAV-slots, by their movement in the last iteration, a focused step moves (before widening).
FOCUS_SHARE = 0.2
#: Slots added on each side of each chosen UAV-slot (cyclically along the period).
FOCUS_WIDEN = 2
#: Every this many iterations the trajectory step is the ordinary one.
FOCUS_EVERY = 3


def focus_mask(move, share=FOCUS_SHARE, widen=FOCUS_WIDEN):
    """The UAV-slots a focused step moves.

    Parameters
    ----------
    move : ndarray (M, N) [m], how far each UAV-slot moved in the last iteration
    share : float in (0, 1], the share of UAV-slots chosen by ``move``, the largest first
    widen : int >= 0, slots added on each side of each chosen one, cyclically

    Returns
    -------
    ndarray (M, N) bool, or None when nothing moved or every UAV-slot would move (then the
    ordinary step is the one to take)
    """
    move = np.asarray(move, dtype=float)
    if move.size == 0 or not np.isfinite(move).all() or move.max() <= 0:
        return None
    count = max(1, int(np.ceil(share * move.size)))
    chosen = np.zeros(move.size, dtype=bool)
    chosen[np.argsort(move.ravel(), kind="stable")[::-1][:count]] = True
    chosen = chosen.reshape(move.shape) & (move > 0)
    mask = chosen.copy()
    for w in range(1, int(widen) + 1):
        mask |= np.roll(chosen, w, axis=1) | np.roll(chosen, -w, axis=1)
    return None if mask.all() else mask
