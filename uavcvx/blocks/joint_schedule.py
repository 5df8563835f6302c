"""The full SCA step: schedule, trajectory and (log-)power in one convex step.

:class:`~.joint.SCAJointBlock` moves the trajectory and the power with the schedule fixed; the
schedule LP then moves the schedule with the rest fixed. :class:`SCAFullBlock` lets the
schedule move in the same step. Each link's contribution ``alpha r`` to its user's rate is a
product of two variables, ``alpha`` in [0, 1] and the link rate ``r``. Write it as a difference
of convex functions, ``alpha r = ((c alpha + r / c)^2 - (c alpha - r / c)^2) / 4``, and replace
the convex square by its tangent at ``(alpha^r, r^r)``:

.. math::
    \\alpha r \\ \\ge\\ \\tfrac14\\big(2 P (c\\alpha + r/c) - P^2 - (c\\alpha - r/c)^2\\big),
    \\qquad P = c\\alpha^r + r^r / c,

concave in ``(alpha, r)`` jointly, equal to ``alpha r`` at the expansion point, with its
gradient there. For any ``v`` at most the joint step's bound of the link rate (:mod:`.joint`:
[23]'s bound with the log-power a variable), and ``alpha >= 0``, ``alpha r >= alpha v``; so the
right side evaluated at ``v`` bounds the link's true contribution from below. The program keeps
a ``v`` (``rl``) and a ``w <=`` that right side (``wl``, one second-order cone) per link, and the
user rates ``R^lb_k = (1/N) sum w`` over the user's links; the schedule's constraints are
[23]'s (each UAV serves at most one user per slot, each user at most one UAV, in time shares).

The program holds the links where a UAV serves a user at some slot within :data:`WINDOW`
slots (:func:`near_links`; every link with ``window=None``), so a step can move a hand-over
by a few slots or shift time shares, but not give a UAV a user it serves nowhere near (the
schedule LP that follows still can). That is a few times the joint step's links (the ones with
weight), and each step costs about twice the joint one. ``c`` is :data:`PRODUCT_SCALE`.
The block returns the step's schedule with its trajectory and power; the
driver checks the three together (the exact objective at the new point is at least the bound,
which equals the objective at the expansion point), and the schedule LP follows as usual.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..derivatives import Internal, RateModel
from ..errors import OptionsError
from ..units import LENGTH_SCALE, LOG2E
from .base import BlockResult
from .joint import SCAJointBlock, joint_power_data
from .scheduling import clean_schedule
from .trajectory_model import POWER_FLOOR, model_data

__all__ = ["SCAFullBlock", "SCAStagedBlock", "ScheduleStepData", "schedule_step_data", "near_links",
           "product_bound", "full_lower_bound", "product_scale", "PRODUCT_SCALE", "SCALE_FLOOR",
           "WINDOW"]

#: ``c`` of the product's bound (module docstring), the weight of the schedule against the
#: link rate [bps/Hz] in the bound's curvature term ``(c alpha - r / c)^2 / 4``: a number, or
#: None for each link's own ``sqrt(max(r^r, SCALE_FLOOR))`` (``c alpha`` and ``r / c`` then of
#: one size at a served link). Per link was as good as or better than 0.5, 1 and 3 on five
#: cases (solvers/README.md, "The full SCA step").
PRODUCT_SCALE = None
#: The smallest link rate [bps/Hz] a per-link ``c`` is taken from.
SCALE_FLOOR = 0.1
#: Slots on either side of a served slot whose links with the same UAV and user are in the
#: program (:func:`near_links`; None: every link).
WINDOW = 3


@dataclass(frozen=True)
class ScheduleStepData:
    """The schedule part of one full step (internal units; links in flat ``(m, k, n)`` order).

    links : ndarray (L,), the links in the program (:func:`near_links`), in the order of the
        kept terms ``V.terms`` of the step's :class:`~.trajectory_model.TrajectoryModelData`
    a_r, r_r : ndarray (L,), the expansion point's schedule and link rates [bps/Hz]
    dterm, grho : ndarray (M, K, N), the tangent's weights of ``s_jn`` (the squared distance's
        epigraph) and ``rho_jn`` in the all-UAV log of user k at slot n [bps/Hz per unit]
    b0 : ndarray (K N,), that tangent's constant (flat ``(k, n)``)
    scale : ndarray (L,), each link's ``c`` (:func:`product_scale`)
    """

    links: np.ndarray
    a_r: np.ndarray
    r_r: np.ndarray
    dterm: np.ndarray
    grho: np.ndarray
    b0: np.ndarray
    scale: np.ndarray


def schedule_step_data(iu, qr, p, a, links, scale="default"):
    """The :class:`ScheduleStepData` about ``(qr, p, a)``.

    Parameters
    ----------
    iu : Internal (an inverse-square channel); qr : ndarray (M, N, 2 or 3) [internal]
    p : ndarray (M, N) [normalised power]; a : ndarray (M, K, N), the schedule
    links : ndarray (L,), flat ``(m, k, n)`` indices of the links in the program
    """
    pf = np.maximum(p, POWER_FLOOR)
    ref = RateModel(iu, qr, pf, a)
    big = ref.s.sum(axis=0)                                   # (K, N)
    var = qr.shape[-1] == 3
    den = (qr[:, None, :, 2] ** 2 + ref.u) if var else iu.h2 + ref.u
    d_r = den if var else ref.u                               # the squared distance the tangent is in
    dterm = LOG2E * ref.s / den / (1.0 + big)[None]           # (M, K, N)
    grho = LOG2E * ref.s / (1.0 + big)[None]                  # (M, K, N)
    ww = np.sum(iu.users**2, axis=1)                          # (K,)
    rho_r = np.log(pf)                                        # (M, N)
    b0 = (LOG2E * np.log1p(big) - np.sum(dterm * (ww[None, :, None] - d_r), axis=0)
          - np.sum(grho * rho_r[:, None, :], axis=0)).ravel()
    links = np.asarray(links)
    r_r = ref.link_rates().ravel()[links]
    c = product_scale(scale, r_r)
    return ScheduleStepData(links=links, a_r=np.asarray(a, dtype=float).ravel()[links],
                            r_r=r_r, dterm=dterm, grho=grho, b0=b0, scale=c)


def near_links(schedule, window):
    """The links of the full step's program, (M, K, N) bool: link ``(m, k, n)`` where UAV m
    serves user k (weight above zero) at some slot within ``window`` slots of n (cyclically:
    the paths are periodic); every link where ``window`` is None. A link left out keeps its zero
    weight in the step (the schedule LP that follows may still give it weight)."""
    a = np.asarray(schedule) > 0
    if window is None:
        return np.ones(a.shape, dtype=bool)
    out = a.copy()
    for shift in range(1, int(window) + 1):
        out |= np.roll(a, shift, axis=2) | np.roll(a, -shift, axis=2)
    return out


def product_scale(scale, r_r):
    """Each link's ``c``, shaped as ``r_r`` (the expansion point's link rates [bps/Hz]):
    ``scale`` a number, None (``sqrt(max(r^r, SCALE_FLOOR))``: ``c alpha`` and ``r / c`` of one
    size) or "default" (:data:`PRODUCT_SCALE`)."""
    if isinstance(scale, str) and scale == "default":
        scale = PRODUCT_SCALE
    r_r = np.asarray(r_r, dtype=float)
    if scale is None:
        return np.sqrt(np.maximum(r_r, SCALE_FLOOR))
    return np.full(r_r.shape, float(scale))


def product_bound(a, r, a_r, r_r, scale=1.0):
    """The concave bound of ``a r`` about ``(a_r, r_r)`` (module docstring); arrays of one shape."""
    c = scale
    big_p = c * a_r + r_r / c
    return 0.25 * (2.0 * big_p * (c * a + r / c) - big_p**2 - (c * a - r / c) ** 2)


def full_lower_bound(scenario, trajectory, power, schedule, ref_trajectory, ref_power, ref_schedule,
                     scale="default", links=None):
    """The full step's user-rate bound ``R^lb_k`` [bps/Hz] at ``(trajectory, power, schedule)``
    about ``(ref_trajectory, ref_power, ref_schedule)``, in NumPy (the program's, with each
    link's ``v`` at its best: the joint step's link-rate bound, or the product bound's maximiser
    in ``v`` where that is smaller). Equals the true user rates at the expansion point and lies
    below them elsewhere (tested). Shapes as :func:`~.trajectory.trajectory_lower_bound`;
    ``schedule`` (M, K, N). ``links`` (M, K, N) bool, the links in the program (default all):
    the others, at zero weight, contribute nothing. Returns (K,)."""
    from .trajectory import trajectory_lower_bound

    sc = scenario
    m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
    a = np.asarray(schedule, dtype=float)
    a_r = np.asarray(ref_schedule, dtype=float)
    iu = Internal.of(sc)
    r_r = RateModel(iu, iu.q_in(ref_trajectory), np.maximum(np.asarray(ref_power) / sc.p_max, POWER_FLOOR),
                    a_r).link_rates()
    # the joint step's bound of each link's rate: its user's rate bound under a schedule of that
    # one link, times N
    v = np.empty((m, k, n))
    unit = np.zeros((m, k, n))
    for j, kk, nn in np.ndindex(m, k, n):
        unit[j, kk, nn] = 1.0
        lb = trajectory_lower_bound(sc, trajectory, ref_trajectory, power, unit, ref_power=ref_power)
        v[j, kk, nn] = n * lb[kk]
        unit[j, kk, nn] = 0.0
    c = product_scale(scale, r_r)
    best = (c * a_r + r_r / c) * c + c * c * a      # the product bound's maximiser in v
    v = np.minimum(v, best)
    contrib = product_bound(a, v, a_r, r_r, c)
    if links is not None:
        contrib = np.where(links, contrib, 0.0)
    return np.sum(contrib, axis=(0, 2)) / n


class SCAFullBlock(SCAJointBlock):
    """The full SCA step of schedule, trajectory and power (module docstring), by Clarabel.

    ``solve`` returns ``((trajectory (M, N, 2 or 3) [m], power (M, N) [W], schedule (M, K, N)),
    BlockResult)``; the driver takes all three (:attr:`moves_schedule`). The trust radii are the
    joint step's. Same scope as the joint step (Clarabel, power control, M > 1, free space, the
    "exp" bound, the direct assembly).
    """

    #: the driver takes the value as ``(trajectory, power, schedule)``
    moves_schedule = True
    #: the full step holds no UAV-slots (``moving`` is the trajectory and joint steps' only)
    takes_moving = False

    def __init__(self, scenario, objective="min", window="default"):
        super().__init__(scenario, objective)
        #: the links in the program: :func:`near_links`'s window (None: every link; "default":
        #: :data:`WINDOW`)
        self.window = WINDOW if window == "default" else window
        #: the product bound's ``c``: :func:`product_scale`'s ``scale``
        self.scale = "default"

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        """One full step about ``(trajectory, power, schedule)``; arguments as
        :meth:`SCAJointBlock.solve`."""
        if backend != "clarabel":
            raise OptionsError(f"backend: the full SCA step takes clarabel, got {backend!r}")
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        p = np.asarray(power, dtype=float) / sc.p_max
        a = np.asarray(schedule, dtype=float)
        qr = iu.q_in(trajectory)
        joint = joint_power_data(iu, qr, p, a, self.rho_radius(radius))
        mask = near_links(a, self.window)  # the links in the program: the data's kept terms
        data = model_data(iu, self.layout, self.objective, qr, p, mask.astype(float),
                          float(radius) / LENGTH_SCALE, bound="exp")
        sched = schedule_step_data(iu, qr, p, a, data.terms, scale=self.scale)
        data = dataclasses.replace(data, joint=joint, schedule=sched)
        x, att, extras, build, solve_time = self._run(data, backend, options, t0)
        if x is None:
            return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                     solve_time=solve_time, extras=extras)
        mn, nl = m * n, len(sched.links)
        wl = x[-nl:]
        a_new = np.zeros(m * k * n)
        a_new[sched.links] = x[-2 * nl:-nl]
        a_new = clean_schedule(a_new.reshape(m, k, n))
        new_p = np.clip(np.exp(x[-2 * nl - mn:-2 * nl]).reshape(m, n), 0.0, 1.0) * sc.p_max
        # the step's value: the program's own rate bounds at its optimum
        users = np.unravel_index(sched.links, (m, k, n))[1]
        value = self.objective.value(np.bincount(users, weights=wl, minlength=k) / n)
        q_m, res = self._step(x[:-2 * nl - mn], trajectory, new_p, a, backend, att, build, solve_time,
                              dict(extras, joint=True, schedule=True), objective=value)
        return (q_m, new_p, a_new), res


class SCAStagedBlock(SCAFullBlock):
    """The joint step until the stopping rule fires, then the full step (``joint_step="staged"``).

    The driver calls :meth:`tighten` where its stopping rule would end the run; the block then
    moves from its first stage, ``"joint"`` (:class:`~.joint.SCAJointBlock`'s step: trajectory
    and power, the schedule fixed), to ``"full"`` (:class:`SCAFullBlock`'s: the schedule too),
    and the run goes on for at least another window (the switch recorded as
    ``bound_switch="full"``). So the run follows the joint step's path to its end, then takes
    the dearer full steps only where the joint ones have stopped gaining. Same scope as the
    joint step; ``solve`` returns what the stage's block returns (:attr:`moves_schedule`
    follows the stage).
    """

    #: the steps, in order
    step_stages = ("joint", "full")

    def __init__(self, scenario, objective="min", window="default"):
        super().__init__(scenario, objective, window)
        #: the step the next call takes: "joint" or "full"
        self.step_stage = self.step_stages[0]

    @property
    def moves_schedule(self):
        """The full stage's steps set the schedule (the driver takes three values)."""
        return self.step_stage == "full"

    def tighten(self):
        """Move on to the full step; returns ``"full"``, or None at the full stage already."""
        if self.step_stage == "full":
            return None
        self.step_stage = "full"
        return self.step_stage

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        """One step of the current stage about ``(trajectory, power, schedule)``; arguments as
        :meth:`SCAJointBlock.solve`. Returns ``((trajectory, power), BlockResult)`` at the joint
        stage, ``((trajectory, power, schedule), BlockResult)`` at the full one."""
        if self.step_stage == "joint":
            return SCAJointBlock.solve(self, trajectory, power, schedule, radius, backend, options)
        return super().solve(trajectory, power, schedule, radius, backend, options)
