"""The alternating (block coordinate descent) driver and :func:`solve`.

Each iteration solves the schedule, the trajectory and the power once ([23] Algorithm 1). A
block's new value is accepted only if it passes :func:`uavcvx.check` and the true objective,
recomputed from the arrays with the exact rates, does not decrease. Otherwise the block is
retried with a smaller trust region, then with an alternative backend, and finally the previous
value is kept. Every fault and what was done about it goes into the history.
"""
from __future__ import annotations

import dataclasses
import functools
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import channel
from .blocks.power import QPPowerBlock, SCAPowerBlock
from .blocks.scheduling import ScheduleBlock
from .blocks.joint import SCAJointBlock, start_radius
from .blocks.joint_schedule import SCAFullBlock, SCAStagedBlock
from .blocks.trajectory import QPTrajectoryBlock, SCATrajectoryBlock
from .check import check
from .errors import OptionsError, ScenarioError
from .blocks.trajectory_model import check_bound, check_model
from . import interrupt
from .records import IterationRecord
from .status import Status
from .channel import with_altitude
from .focus import FOCUS_EVERY, focus_mask
from .handovers import HANDOVER_LAG, HANDOVER_PAUSE, HANDOVER_SPAN, HANDOVER_SPAN_MAX, extend_handovers, served_users
from .init import INITS, START_CHOICES, initial_altitude, initial_trajectory
from .profiles import TIME_LIMIT_KEYS, profile
from .scenario import Scenario, as_rng
from .solution import Solution

__all__ = ["METHODS", "BACKENDS", "solve", "BCDDriver", "scale_defaults", "COARSEN_MIN_LINKS", "SOC_MIN_LINKS"]

METHODS = ("static", "circular", "sca", "nonconvex", "hybrid")
BACKENDS = ("clarabel", "osqp", "scs")
_DEFAULT_INIT = {"static": "static", "circular": "circle", "sca": "portfolio",
                 "nonconvex": "kmeans", "hybrid": "portfolio"}


#: Relative decrease of the true objective treated as solver noise: a block whose optimal step
#: changes the objective by less than this has converged, and is not retried.
STALL = 1e-6
#: The SCA blocks: convex programs, so their fallback (the same program on SCS) can only differ
#: from a working Clarabel's optimum by accuracy. After Clarabel's feasible points lower than the
#: current one at every radius of the retry ladder, the fallback is not tried (``_try_block``).
CONVEX_BLOCKS = (SCATrajectoryBlock, SCAPowerBlock)

#: Iterations over which the relative gain is measured for the stopping rule.
STOP_WINDOW = 5


def _true_objective(sc, objective, q, p, a):
    """The exact objective (an Objective) of a design, recomputed from the arrays."""
    return objective.value(channel.user_rates(sc, q, p, a))


def _not_worse(new, old):
    if not np.isfinite(new):
        return False
    if not np.isfinite(old):
        return True
    return new >= old


#: SCA power steps per BCD iteration of the start portfolio's finalists by default
#: (``solve(power_steps=None)``; the members are halved at :data:`RACE_POWER_STEPS`); a single
#: start takes 1, as in [23]. Measured (``solvers/bench_power_steps.py``, ``solvers/README.md``):
#: six steps for the finalists gave a median +0.18 % over one step on 40 layouts, with all 40
#: within 0.5 % of the better single start; six throughout gave +0.66 % but 3 of 40 more than
#: 0.5 % below it; from [23]'s circles alone six steps gave -2.7 %.
POWER_STEPS = 6

#: With a ``time_limit``: the share of it the start's construction may search in (the GA's
#: generations, the circle packing's restarts stop at ``CONSTRUCTION_SHARE * time_limit``),
#: so the first schedule LP and at least part of the BCD fit in the rest.
CONSTRUCTION_SHARE = 0.25

#: With a ``time_limit``: the share of it kept back from the start's schedule LP, for the
#: greedy schedule that stands in if the LP is cut short (its rounds stop at the limit).
GREEDY_RESERVE = 0.08

#: With a ``time_limit``: the full polish (``full_polish``) starts only if at least this share
#: of the limit is left after the BCD (its IPOPT model build cannot be cut short).
FULL_POLISH_ROOM = 0.25

#: sca and hybrid from a named start, from M K N (UAV-user-slot links) this many on: the
#: default of ``coarsen`` becomes :data:`SCALE_COARSEN` (:func:`scale_defaults`; README,
#: "Large networks"). Below it the default is off.
COARSEN_MIN_LINKS = 40_000
#: The coarsening factor sca and hybrid use by default from :data:`COARSEN_MIN_LINKS` links on.
SCALE_COARSEN = 4
#: sca and hybrid from M K N this many links on: the default of ``trajectory_bound`` becomes
#: :data:`SCALE_BOUND` (:func:`scale_defaults`). Below it the default is [23]'s "exp".
SOC_MIN_LINKS = 200_000
#: The trajectory bound sca and hybrid use by default from :data:`SOC_MIN_LINKS` links on.
SCALE_BOUND = "soc"

#: With the start portfolio and ``power_steps=None``: the power steps per iteration while the
#: members are halved; the finalists then run on with :data:`POWER_STEPS`
#: (:func:`uavcvx.portfolio.race`'s ``final_power_steps``).
RACE_POWER_STEPS = 1


def _with_time_left(backend, left, options=None):
    """``options`` for a block call with ``left`` [s] of the solve's time: the backend's own
    time limit set to it where that is below the limit its profile already sets."""
    key = TIME_LIMIT_KEYS.get(backend)
    if key and left < float(profile(backend).get(key, np.inf)):
        return dict(options or {}, **{key: max(left, 0.01)})
    return options


class BCDDriver:
    """Alternates schedule / trajectory / power blocks with the acceptance rule above.

    Parameters
    ----------
    scenario : Scenario
    objective : str or Objective (:mod:`uavcvx.objectives`)
    trajectory_block, power_block : block objects or None (None: that block is held fixed)
    backend : str, the backend passed to the trajectory and power blocks
    fallback : callable(kind) -> (block, backend) or None, the alternative for a failing block
    tol, window, max_iter, time_limit : stopping rules (see :meth:`advance`)
    max_resets : int, how often collapsed trust regions may be reset to their starting radii
    schedule_block : ScheduleBlock, optional; one may be shared by drivers on the same
        scenario and objective (it holds only a warm start for its LP)
    callback : callable(IterationRecord) or None, called after each iteration with its record;
        returning False stops the run ("callback"), keeping the best point so far
    label : str or None, put in each record passed to ``callback`` as ``start`` (the start's name)
    handovers : bool, try a hand-over-extrapolated trajectory step before each trajectory
        step (:meth:`handover_step`, :mod:`uavcvx.handovers`); with :attr:`spare` set, the
        iteration's own trajectory step runs beside the trial (:meth:`_speculate`)
    focus : bool, focused trajectory steps (:mod:`uavcvx.focus`): on two iterations of every
        :data:`~uavcvx.focus.FOCUS_EVERY`, first a step that moves only the UAV-slots that moved
        most in the iteration before; the ordinary step where it is not kept. Only with a
        trajectory block that takes ``moving`` (the SCA trajectory and joint steps, "exp" bound)
    """

    def __init__(self, scenario, objective, trajectory_block, power_block, backend,
                 fallback=None, tol=1e-4, max_iter=60, time_limit=None, window=STOP_WINDOW,
                 max_resets=2, schedule_block=None, callback=None, label=None, power_steps=1,
                 handovers=False, focus=False):
        self.sc = scenario
        self.objective = scenario.objective(objective)
        self.tblock = trajectory_block
        self.pblock = power_block
        self.backend = backend
        self.fallback = fallback
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.time_limit = time_limit
        self.window = int(window)
        self.max_resets = int(max_resets)
        self.callback = callback
        self.label = label
        self.power_steps = int(power_steps)
        self.handovers = bool(handovers) and trajectory_block is not None
        self._ho_maps = []  # served_users of the last HANDOVER_LAG + 1 schedules
        self._ho_span = HANDOVER_SPAN
        self._ho_pause = 0
        self.focus = bool(focus) and trajectory_block is not None
        #: concurrent.futures.Executor or None: a worker free while this run is the only one
        #: working. With it, an iteration's own trajectory step runs beside the hand-over trial
        #: (:meth:`_speculate`) instead of after it; the run's iterates are the same either way.
        self.spare = None
        self._last_move = None  # (M, N) [m]: how far each UAV-slot moved in the last iteration
        #: int or None: power steps per iteration to go on with once the run has converged at
        #: :attr:`power_steps` (the stopping rule then switches to them, recorded as
        #: ``power_steps_switch``, and the run goes on for at least another window, instead of
        #: stopping). So the run's answer is never below the one it would have stopped at.
        self.later_power_steps = None
        #: callable() -> bool, checked before each iteration: True ends :meth:`advance` early
        #: (without a stop reason; a race sets it so that one member's stop halts the others)
        self.halt = lambda: False
        self.schedule = schedule_block if schedule_block is not None else ScheduleBlock(scenario, self.objective)
        sc = scenario
        self.radius_q = start_radius(sc)
        self.radius_q_max = max(sc.user_radius, 40 * sc.max_step, 2 * sc.h_max)
        self.radius_p = 0.5
        self.radius_p_max = 1.0

    # ------------------------------------------------------------------ one block, with retries
    def _try_block(self, kind, state, faults, retry=True, moving=None):
        """Run the trajectory or power block with the retry ladder; returns (record, accepted).

        ``retry=False``: the first attempt only, and a rejected one leaves the trust region as
        it is (a further power step after an accepted one, a focused step). ``moving``: the
        UAV-slots the block's own step may move (a focused step, :mod:`uavcvx.focus`)."""
        block = self.tblock if kind == "trajectory" else self.pblock
        radius = self.radius_q if kind == "trajectory" else self.radius_p
        # the fixed retry order: the region as it is, a quarter of it, a sixteenth with the
        # backend's relaxed tolerances, then the alternative backend (straight to it once the own
        # backend stops at its own time limit, `_own_time_limit`); then keep the previous
        retries = getattr(block, "shrink_retries", 2)
        backend = getattr(block, "own_backend", None) or self.backend
        ladder = [(block, backend, radius, None)]
        ladder += [(block, backend, radius / 4 ** i, None) for i in range(1, retries + 1)]
        if retries >= 2 and profile(f"{backend}_relaxed"):
            ladder[-1] = (block, backend, radius / 4 ** retries, profile(f"{backend}_relaxed"))
        if self.fallback is not None:
            alt = self.fallback(kind)
            if alt is not None:
                if getattr(alt[0], "stages", None) is not None and alt[0].stages == getattr(block, "stages", None):
                    alt[0].bound = block.bound  # a staged bound: the fallback steps at the block's stage
                ladder.append((alt[0], alt[1], radius / 4, None))
        if not retry:
            ladder = ladder[:1]
        q, p, a = state["q"], state["p"], state["a"]
        cur = state["objective"]
        record = {"attempts": []}
        only_lower = True  # every attempt so far gave a feasible point, lower than the current one
        # (only from Clarabel: from SCS, Clarabel's more accurate solve may still find the ascent).
        # The joint step's fallback, [23]'s trajectory step, counts as the same program: the joint
        # program contains it (the log-power at its expansion point), so it cannot gain where the
        # joint step found no gain
        same_program = (isinstance(block, CONVEX_BLOCKS) and isinstance(ladder[-1][0], CONVEX_BLOCKS)
                        and ladder[-1][0].block == block.block and ladder[0][1] == "clarabel")
        capped = False  # the own backend stopped at its own time limit: skip to the fallback
        for i, (blk, backend, rad, options) in enumerate(ladder):
            if interrupt.requested():
                break
            if capped and blk is block:
                continue
            if blk is not block and only_lower and same_program:
                # the own backend works (feasible points at every radius) and found no gain: the
                # other backend, on the same convex program, is for its failures, not for a
                # block at its optimum (it spent up to 7 s a call for nothing; solvers/README.md)
                record["fallback_skipped"] = "own backend: feasible and lower at every radius"
                # the last attempt logged a fault (not "optimal") saying "retry": nothing follows it
                if record["attempts"][-1]["status"] != Status.OPTIMAL and faults[-1]["action"] == "retry":
                    faults[-1]["action"] = "kept previous"
                break
            rem = self.remaining()
            if rem is not None:
                if rem <= 0:  # out of time: keep the previous value, try nothing more
                    faults.append({"block": kind, "backend": backend, "status": Status.TIME_LIMIT,
                                   "error": "time_limit reached", "action": "kept previous"})
                    break
                options = _with_time_left(backend, rem, options)
            extra = {} if moving is None or blk is not block else {"moving": moving}
            value, res = blk.solve(q, p, a, rad, backend=backend, options=options, **extra)
            if res.status is Status.INTERRUPTED:
                interrupt.request()
            entry = res.to_dict()
            entry["radius"] = rad
            if options:
                entry["options"] = dict(options)
            record["attempts"].append(entry)
            if blk is block and _own_time_limit(res):
                # a smaller region is no smaller a program: the next rungs would stop at the
                # same limit (SCS: 30 s a call), so the fallback backend comes next (if the
                # solve's own time is what ran out, nothing more runs: see the check above)
                capped = record["own_time_limit"] = True
            has_next = any(e[0] is not block for e in ladder[i + 1:]) if capped else i + 1 < len(ladder)
            if value is None:
                only_lower = False
                if res.status is Status.ERROR and blk is block:
                    # the backend broke down at this radius: do not grow back to it in this run
                    if kind == "trajectory":
                        self.radius_q_max = min(self.radius_q_max, max(rad / 2, 1e-3))
                    else:
                        self.radius_p_max = min(self.radius_p_max, max(rad / 2, 1e-6))
                # out of the solve's time: a smaller region is no smaller a program, and the
                # fallback (through CVXPY) would spend its canonicalisation outside any limit
                out_of_time = res.status is Status.TIME_LIMIT and self.remaining() is not None
                action = ("kept previous (interrupted)" if interrupt.requested()
                          else "kept previous (time limit)" if out_of_time
                          else "retry" if has_next else "kept previous")
                faults.append({"block": kind, "backend": res.backend, "status": res.status,
                               "error": res.extras.get("error", ""), "action": action})
                if out_of_time:
                    break
                continue
            a_new = a
            if getattr(blk, "moves_schedule", False):  # the full step: (trajectory, power, schedule)
                q_new, p_new, a_new = value
            elif getattr(blk, "moves_power", False):  # the joint step: (trajectory, power)
                q_new, p_new = value
            else:
                q_new, p_new = (value, p) if kind == "trajectory" else (q, value)
            rep = check(self.sc, trajectory=q_new, power=p_new, schedule=a_new)
            new = _true_objective(self.sc, self.objective, q_new, p_new, a_new)
            if rep.ok and _not_worse(new, cur):
                predicted = res.objective
                gain, pred_gain = new - cur, predicted - cur
                good = np.isfinite(pred_gain) and pred_gain > 0 and gain >= 0.5 * pred_gain
                if kind == "trajectory":
                    self.radius_q = min(2 * rad, self.radius_q_max) if good else max(rad, 1e-3)
                else:
                    self.radius_p = min(2 * rad, self.radius_p_max) if good else max(rad, 1e-6)
                if res.status is not Status.OPTIMAL:
                    faults.append({"block": kind, "backend": res.backend, "status": res.status,
                                   "error": "", "action": "accepted (objective checked)"})
                state.update(q=q_new, p=p_new, a=a_new, objective=new)
                record.update(accepted=True, surrogate=res.objective, radius=rad,
                              accepted_backend=res.backend, fallback_used=blk is not block)
                return record, True
            # a non-convex block on a smoothed gain (Channel.smoothed) cannot resolve a change
            # smaller than its model's gap (NonconvexBlock.model_gap)
            noise = max(STALL * max(abs(cur), 1e-12), float(res.extras.get("model_gap", 0.0)))
            if rep.ok and res.status is Status.OPTIMAL and np.isfinite(new) and cur - new <= noise:
                # the block is at its optimum for this point: the solve moved it only by solver
                # noise (or within its smoothed model's gap), so smaller regions or another
                # backend cannot gain either
                entry["rejected"] = "no gain (block converged)"
                record.update(accepted=False, surrogate=float("nan"), converged=True)
                return record, False
            reason = "infeasible by check: " + rep.message if not rep.ok else "objective decreased"
            only_lower = only_lower and rep.ok and np.isfinite(new)
            if res.status is not Status.OPTIMAL or not rep.ok:
                faults.append({"block": kind, "backend": res.backend, "status": res.status,
                               "error": reason, "action": "retry" if has_next else "kept previous"})
            entry["rejected"] = reason
        # every attempt failed or was worse: keep the previous value, shrink the region
        if not retry:
            record.update(accepted=False, surrogate=float("nan"))
            return record, False
        if kind == "trajectory":
            self.radius_q = max(self.radius_q / 4, 1e-3)
        else:
            self.radius_p = max(self.radius_p / 4, 1e-6)
        record.update(accepted=False, surrogate=float("nan"))
        return record, False

    def handover_step(self, state):
        """The hand-over-extrapolated trajectory step (:mod:`uavcvx.handovers`); returns its
        record, or None when no step was tried (:meth:`_handover_plan`, then
        :meth:`_handover_trial` at the trajectory's radius)."""
        plan = self._handover_plan(state)
        return None if plan is None else self._handover_trial(state, plan, self.radius_q)

    def _handover_plan(self, state):
        """The schedule a hand-over-extrapolated step would take this iteration, or None when no
        step is tried: the schedule of the latest LP with each drifting hand-over moved on by the
        current span (:func:`~uavcvx.handovers.extend_handovers`), as ``(schedule (M, K, N),
        moved)``. Records the latest schedule and counts a pause down."""
        self._ho_maps = (self._ho_maps + [served_users(state["a"])])[-(HANDOVER_LAG + 1):]
        if self._ho_pause > 0:
            self._ho_pause -= 1
            return None
        rem = self.remaining()
        if len(self._ho_maps) <= HANDOVER_LAG or (rem is not None and rem <= 0) or \
                getattr(self.tblock, "moves_schedule", False):
            return None
        a_ext, moved = extend_handovers(state["a"], self._ho_maps[0], self._ho_maps[-1], self._ho_span)
        return (a_ext, moved) if moved else None

    def _handover_trial(self, state, plan, radius):
        """The trajectory block's step on the planned schedule (:meth:`_handover_plan`) at
        ``radius``, then the schedule LP at the new point. Kept (``state`` updated) only if
        feasible by :func:`uavcvx.check` and strictly above the current objective; then the
        span doubles (up to :data:`~uavcvx.handovers.HANDOVER_SPAN_MAX`), otherwise it halves,
        and a rejected span of 1 pauses the trials for
        :data:`~uavcvx.handovers.HANDOVER_PAUSE` iterations. The trust region is left as it is.
        Returns the step's record."""
        a_ext, moved = plan
        t0 = time.perf_counter()
        blk = self.tblock
        backend = getattr(blk, "own_backend", None) or self.backend
        rem = self.remaining()
        options = None if rem is None else _with_time_left(backend, rem)
        q, p, cur = state["q"], state["p"], state["objective"]
        value, res = blk.solve(q, p, a_ext, radius, backend=backend, options=options)
        record = {"span": self._ho_span, "moved": moved, "status": str(res.status), "accepted": False,
                  "objective": float("nan"), "attempt": dict(res.to_dict(), radius=radius)}
        if value is not None:
            q_new, p_new = value if getattr(blk, "moves_power", False) else (value, p)
            rem = self.remaining()
            a_new, _ = self.schedule.solve(q_new, p_new, time_limit=None if rem is None else max(rem, 0.0))
            if a_new is not None:
                new = _true_objective(self.sc, self.objective, q_new, p_new, a_new)
                record["objective"] = float(new)
                if np.isfinite(new) and new > cur and \
                        check(self.sc, trajectory=q_new, power=p_new, schedule=a_new).ok:
                    state.update(q=q_new, p=p_new, a=a_new, objective=new)
                    record["accepted"] = True
        if record["accepted"]:
            self._ho_span = min(2 * self._ho_span, HANDOVER_SPAN_MAX)
        elif self._ho_span > 1:
            self._ho_span //= 2
        else:
            self._ho_pause = HANDOVER_PAUSE
        record["time"] = time.perf_counter() - t0
        return record

    def _trajectory_step(self, state, faults, it):
        """This iteration's own trajectory step: the focused step first where one is due
        (:meth:`_focused_step`), else or if it was not kept the ordinary one
        (:meth:`_try_block`). Returns ``(record, accepted)``."""
        focused = self._focused_step(state, faults, it)
        if focused is not None and focused[1]:
            return focused
        record, ok = self._try_block("trajectory", state, faults)
        if focused is not None:  # the focused step tried first, not kept
            record["focused"] = focused[0]
        return record, ok

    def _speculate(self, state, it):
        """Start this iteration's own trajectory step (:meth:`_trajectory_step`) on
        :attr:`spare`, on a copy of ``state``, beside a hand-over trial. Returns ``finish(kept)``:
        it waits for the step; with ``kept`` False (the trial was not kept) it hands back the
        step's ``(record, accepted, faults)`` and moves ``state`` to the step's point, as if
        the step had run after the trial; with ``kept`` True it undoes the step's changes of the
        trust region and returns None, as if it had not run."""
        copy, faults = dict(state), []
        radii = (self.radius_q, self.radius_q_max)
        future = self.spare.submit(self._trajectory_step, copy, faults, it)

        def finish(kept):
            record, ok = future.result()
            if kept:
                self.radius_q, self.radius_q_max = radii
                return None
            state.update(copy)
            return record, ok, faults
        return finish

    def _focused_step(self, state, faults, it):
        """The focused trajectory step of iteration ``it`` (:mod:`uavcvx.focus`), or None where
        none is tried: ``(record, accepted)``, the record with ``focus`` (the share of UAV-slots
        it moved). Its first attempt only, at the current radius; not kept, it leaves the trust
        region as it is and the ordinary step follows (its faults say so)."""
        blk = self.tblock
        if not self.focus or self._last_move is None or it % FOCUS_EVERY == 0 or \
                not getattr(blk, "takes_moving", False):
            return None
        mask = focus_mask(self._last_move)
        if mask is None:
            return None
        n_faults = len(faults)
        record, ok = self._try_block("trajectory", state, faults, retry=False, moving=mask)
        record["focus"] = float(mask.mean())
        if not ok:
            for f in faults[n_faults:]:
                f["action"] = "the ordinary step follows"
        return record, ok

    def _repeat_power(self, state, faults):
        """Further power steps at the same trajectory and schedule (up to ``power_steps`` in
        all), each from the point the one before reached, while each is accepted and gains at
        least ``tol`` (relative). The power bound is cheap and tight only at its expansion
        point, so a few steps take the power much nearer its optimum for this trajectory than
        one. Returns the steps' records, compact: objective, status, build and solve time [s],
        solver iterations."""
        out = []
        for _ in range(self.power_steps - 1):
            if interrupt.requested() or self.halt() or (self.remaining() is not None and self.remaining() <= 0):
                break
            before = state["objective"]
            rec, ok = self._try_block("power", state, faults, retry=False)
            last = rec["attempts"][-1] if rec.get("attempts") else {}
            out.append({"accepted": ok, "objective": float(state["objective"]),
                        "status": str(last.get("status", "")), "build_time": last.get("build_time", 0.0),
                        "solve_time": last.get("solve_time", 0.0), "iterations": int(last.get("iterations") or 0)})
            if not ok or state["objective"] - before < self.tol * max(abs(before), 1e-12):
                break
        return out

    def remaining(self):
        """Seconds left of ``time_limit`` (None without one)."""
        if self.time_limit is None:
            return None
        return self.time_limit - (time.perf_counter() - self.t_start)

    def _schedule_step(self, state, faults, reserve=0.0):
        """The schedule block; ``reserve`` [s] of the time left is kept back from the LP."""
        left = self.remaining()
        a_new, res = self.schedule.solve(state["q"], state["p"],
                                         time_limit=None if left is None else max(left - reserve, 0.0))
        rec = res.to_dict()
        if a_new is None:
            faults.append({"block": "schedule", "backend": res.backend, "status": res.status,
                           "error": res.extras.get("error", ""), "action": "kept previous"})
            out_of_time = res.status is Status.TIME_LIMIT or (self.remaining() is not None and self.remaining() <= 0)
            if res.backend not in ("clarabel", "assignment") and not out_of_time:  # the assignment cannot fail
                alt = ScheduleBlock(self.sc, self.objective, "clarabel")
                a_new, res = alt.solve(state["q"], state["p"])
                rec["fallback"] = res.to_dict()
            if a_new is None:
                return rec, False
        new = _true_objective(self.sc, self.objective, state["q"], state["p"], a_new)
        rep = check(self.sc, trajectory=state["q"], power=state["p"], schedule=a_new)
        if rep.ok and (state["a"] is None or _not_worse(new, state["objective"])):
            state.update(a=a_new, objective=new)
            return rec, True
        return rec, False

    # ------------------------------------------------------------------ the loop
    def start(self, q0, p0, a0=None, t_start=None):
        """Begin a run at ``(q0, p0)``: optimise the schedule and record iteration 0.

        ``t_start`` (a ``time.perf_counter()`` value) is the origin of ``time_limit``; several
        drivers racing from different starts share one. Continue with :meth:`advance`.
        """
        self.t_start = time.perf_counter() if t_start is None else t_start
        self.state = {"q": np.array(q0, dtype=float), "p": np.array(p0, dtype=float), "a": a0,
                      "objective": -np.inf}
        state = self.state
        faults0 = []
        if a0 is None:
            reserve = 0.0 if self.time_limit is None else GREEDY_RESERVE * self.time_limit
            rec, ok = self._schedule_step(state, faults0, reserve)
            if not ok:  # no exact schedule (e.g. out of time): a greedy one, feasible by construction
                from .blocks.scheduling import greedy_schedule

                a_g = greedy_schedule(channel.rates(self.sc, state["q"], state["p"]), self.objective,
                                      deadline=None if self.time_limit is None else self.t_start + self.time_limit)
                state["a"] = a_g if check(self.sc, trajectory=state["q"], power=state["p"], schedule=a_g).ok \
                    else np.zeros((self.sc.n_uavs, self.sc.n_users, self.sc.n_slots))
                faults0.append({"block": "schedule", "backend": "greedy", "status": Status.OPTIMAL,
                                "error": "", "action": "greedy schedule (no exact one)"})
        state["objective"] = _true_objective(self.sc, self.objective, state["q"], state["p"], state["a"])
        self.history = [IterationRecord(iteration=0, objective=state["objective"],
                                        time=time.perf_counter() - self.t_start, radius_q=self.radius_q,
                                        radius_p=self.radius_p, faults=tuple(faults0),
                                        start=self.label).to_dict()]
        self.stopped = None if self.max_iter > 0 else "max_iter"
        self._resets = 0
        self._since_reset = 0
        self._radius0 = (self.radius_q, self.radius_p)
        return self

    @property
    def iteration(self):
        """BCD iterations done in this run."""
        return len(self.history) - 1

    def _window_gain_small(self, now):
        """With ``now`` the objective of the iteration being closed (not yet in the history): is
        the mean relative gain per iteration over the last ``window`` iterations below ``tol``?
        (False while fewer than ``window`` iterations have run since the start or a reset.)"""
        w = self.window
        if self.iteration + 1 < w or self._since_reset < w:
            return False
        before = self.history[-w]["objective"]
        if not (np.isfinite(now) and np.isfinite(before)):
            return False
        return (now - before) / max(abs(before), 1e-12) < self.tol * w

    def _tighten(self):
        """A staged trajectory step moves on to its next stage: the bound of
        ``trajectory_bound="soc-exp"``, or the full step of ``joint_step="staged"``; returns the
        new stage ("exp", "full"), or None (no staged step, or at its last stage)."""
        tighten = getattr(self.tblock, "tighten", None)
        return tighten() if tighten is not None else None

    def _collapsed(self):
        """Has a trust region shrunk to 1/64 of its starting radius or less?"""
        rq0, rp0 = self._radius0
        coll = self.tblock is not None and self.radius_q <= rq0 / 64
        return coll or (self.pblock is not None and self.radius_p <= rp0 / 64)

    def advance(self, n_iter=None):
        """Run up to ``n_iter`` more iterations (all that remain by default); True when finished.

        The run stops as "converged" when the objective gained less than ``tol`` (relative) per
        iteration on average over the last ``window`` iterations, while the trust regions are
        intact; a single iteration of little gain (a rejected step, a slow one) does not stop it. If they have
        collapsed (to 1/64 of their starting radii or less), the slow progress may be the
        regions' doing, not the point's: they are reset to their starting radii (recorded as
        ``trust_region_reset`` in the history, at most ``max_resets`` times) and the run goes
        on for at least another window. With a staged trajectory step
        (``trajectory_bound="soc-exp"``, ``joint_step="staged"``) the rule moves the step on to
        its next stage instead of stopping, until the last (recorded as ``bound_switch``; the
        run goes on for at least another window). With deferred power steps
        (:attr:`later_power_steps`) it then switches to those instead of stopping (recorded as
        ``power_steps_switch``; again at least another window). It also stops at ``max_iter``
        iterations and after ``time_limit`` seconds.
        """
        state = self.state
        todo = self.max_iter if n_iter is None else int(n_iter)
        while self.stopped is None and todo > 0 and not interrupt.requested() and not self.halt():
            if self.time_limit is not None and self.remaining() <= 0:  # spent before this iteration
                self.stopped = self.history[-1]["stopped"] = "time_limit"
                break
            todo -= 1
            t_it = time.perf_counter()
            it = self.iteration + 1
            q_before = state["q"].copy()
            faults = []
            blocks = {}
            accepted = {}
            blocks["schedule"], accepted["schedule"] = self._schedule_step(state, faults)
            surrogate = float("nan")
            handover = finish = None
            if self.handovers and state["a"] is not None and not interrupt.requested() and not self.halt():
                plan = self._handover_plan(state)
                if plan is not None:
                    radius = self.radius_q
                    if self.spare is not None:  # the own step beside the trial, on the spare CPU
                        finish = self._speculate(state, it)
                    handover = self._handover_trial(state, plan, radius)
            if handover is not None and handover["accepted"]:  # in place of this iteration's trajectory step
                if finish is not None:
                    finish(kept=True)
                    handover["beside"] = "own step not used"
                attempt = handover.pop("attempt")
                blocks["trajectory"] = {"attempts": [attempt], "accepted": True, "surrogate": attempt["objective"],
                                        "radius": self.radius_q, "accepted_backend": attempt["backend"],
                                        "fallback_used": False, "handover": handover}
                accepted["trajectory"] = True
            elif self.tblock is not None and (finish is not None or not interrupt.requested()):
                if finish is not None:
                    blocks["trajectory"], accepted["trajectory"], own_faults = finish(kept=False)
                    faults.extend(own_faults)
                    handover["beside"] = "own step used"
                else:
                    blocks["trajectory"], accepted["trajectory"] = self._trajectory_step(state, faults, it)
                surrogate = blocks["trajectory"].get("surrogate", float("nan"))
                if handover is not None:
                    handover.pop("attempt")
                    blocks["trajectory"]["handover"] = handover
            if self.pblock is not None and not interrupt.requested():
                blocks["power"], accepted["power"] = self._try_block("power", state, faults)
                if accepted["power"] and self.power_steps > 1:
                    blocks["power"]["repeats"] = self._repeat_power(state, faults)
            self._last_move = np.linalg.norm(state["q"] - q_before, axis=-1)
            self._since_reset += 1
            reset = focus_off = False
            switch = steps_switch = None
            if self._window_gain_small(state["objective"]):
                if self._collapsed() and self._resets < self.max_resets:
                    self.radius_q, self.radius_p = self._radius0
                    self._resets += 1
                    self._since_reset = 0
                    reset = True
                elif self.focus and getattr(self.tblock, "takes_moving", False):
                    # the focused steps end: at least another window of ordinary ones
                    self.focus = False
                    self._since_reset = 0
                    focus_off = True
                elif (switch := self._tighten()) is not None:
                    self._since_reset = 0  # a staged bound's next stage: at least another window
                elif self.later_power_steps is not None and self.later_power_steps != self.power_steps:
                    self.power_steps = steps_switch = int(self.later_power_steps)
                    self.later_power_steps = None
                    self._since_reset = 0  # the deferred power steps: at least another window
                else:
                    self.stopped = "converged"
            if interrupt.requested():
                self.stopped = "interrupted"
            if self.stopped is None and it >= self.max_iter:
                self.stopped = "max_iter"
            if self.stopped is None and self.time_limit is not None and \
                    time.perf_counter() - self.t_start > self.time_limit:
                self.stopped = "time_limit"
            rec = IterationRecord(iteration=it, objective=state["objective"], lower_bound=surrogate,
                                  radius_q=self.radius_q, radius_p=self.radius_p, accepted=accepted,
                                  blocks=blocks, faults=tuple(faults), iteration_time=time.perf_counter() - t_it,
                                  time=time.perf_counter() - self.t_start, start=self.label,
                                  stopped=self.stopped, trust_region_reset=reset, bound_switch=switch,
                                  power_steps_switch=steps_switch, focus_off=focus_off)
            self.history.append(rec.to_dict())
            if self.callback is not None and self.callback(rec) is False and self.stopped is None:
                self.stopped = self.history[-1]["stopped"] = "callback"
        if self.stopped is None and interrupt.requested():
            # asked to stop between two iterations (or by the callback, or before this call): the
            # run ends here too, so a race waiting on its stop reason does not wait forever
            self.stopped = self.history[-1]["stopped"] = "interrupted"
        return self.stopped is not None

    def run(self, q0, p0, a0=None):
        """Run BCD from ``(q0, p0)`` to the end; returns ``(q, p, a, history)``."""
        self.start(q0, p0, a0)
        self.advance()
        return self.state["q"], self.state["p"], self.state["a"], self.history

    # ------------------------------------------------------------------ hybrid polish
    def polish(self, block, rounds=3):
        """The polish of the run's point: ``block`` (a non-convex trajectory, joint or full
        block, or a list of them: a chain) solved exactly from it, then the schedule, repeated
        while both gain.

        Each round's block result is accepted only if feasible by :func:`uavcvx.check` and
        strictly better; with a chain, a round whose step from one block is rejected tries the
        next (the full polish falls back so to the joint trajectory-power block, first on the
        full block's compiled model, then on its own if that gave no usable point: a member
        wrapped in :class:`IfFailed` is tried only after a failure). Each round is
        recorded in the history with ``phase="polish"``. Stops after ``rounds`` rounds, or at
        the first round whose block steps are all rejected, whose schedule gains nothing, or
        that gained less than ``tol`` (relative) in all. The polish step is recorded under the
        name "joint" (the accepted or last tried block's result; its ``block`` says which:
        "trajectory", "joint" or "full", whose step sets the schedule too), each block tried
        under "attempts". Updates :attr:`state`.
        """
        state, sc = self.state, self.sc
        chain = list(block) if isinstance(block, (list, tuple)) else [block]
        t_start = time.perf_counter()
        t_prev = self.history[-1].get("time", 0.0) if self.history else 0.0
        for _ in range(rounds):
            rem = self.remaining()
            if interrupt.requested() or (rem is not None and rem <= 0):
                break
            q, p, a = state["q"], state["p"], state["a"]
            cur = _true_objective(sc, self.objective, q, p, a)
            before = cur
            faults = []
            accepted = False
            attempts = []
            failed = False  # whether the last block tried gave no usable point
            for blk in chain:
                rem = self.remaining()
                if attempts and (interrupt.requested() or (rem is not None and rem <= 0)):
                    break
                if isinstance(blk, IfFailed):  # the same program again: only after a failure
                    if not failed:
                        break
                    blk = blk.block
                key = TIME_LIMIT_KEYS.get(getattr(blk, "own_backend", ""))
                value, res = blk.solve(q, p, a, options=None if rem is None or not key else {key: max(rem, 0.01)})
                attempts.append(res.to_dict())
                if value is not None:
                    q_new, p_new, a_new = (tuple(value) + (a,))[:3] if isinstance(value, tuple) else (value, p, a)
                    rep = check(sc, trajectory=q_new, power=p_new, schedule=a_new)
                    new = _true_objective(sc, self.objective, q_new, p_new, a_new)
                    if rep.ok and new > cur:
                        q, p, a, cur, accepted = q_new, p_new, a_new, new, True
                        break
                    failed = not rep.ok
                    faults.append({"block": "joint", "backend": res.backend, "status": res.status,
                                   "error": ("infeasible by check: " + rep.message) if not rep.ok
                                   else f"{res.block} step not better", "action": "kept previous"})
                else:
                    failed = True
                    faults.append({"block": "joint", "backend": res.backend, "status": res.status,
                                   "error": res.extras.get("error", ""), "action": "kept previous"})
            state.update(q=q, p=p, a=a, objective=cur)
            sched_rec, sched_ok = self._schedule_step(state, faults)
            gain_sched = state["objective"] - cur
            rec = IterationRecord(iteration=len(self.history), objective=state["objective"], phase="polish",
                                  accepted={"joint": accepted, "schedule": sched_ok},
                                  blocks={"joint": {**attempts[-1], "attempts": attempts}, "schedule": sched_rec},
                                  faults=tuple(faults), time=t_prev + time.perf_counter() - t_start,
                                  radius_q=self.radius_q, radius_p=self.radius_p, start=self.label)
            self.history.append(rec.to_dict())
            if not accepted or gain_sched <= 1e-12 * max(abs(state["objective"]), 1.0):
                break
            if state["objective"] - before < self.tol * max(abs(before), 1e-12):  # the round gained < tol
                break
        if self.time_limit is not None and self.remaining() <= 0 and self.history[-1].get("phase") == "polish":
            self.stopped = self.history[-1]["stopped"] = "time_limit"
        return state["q"], state["p"], state["a"], self.history


# ---------------------------------------------------------------------- public entry point
def _validate(scenario, method, objective, backend, init):
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario: expected a uavcvx.Scenario, got {type(scenario).__name__}")
    if method not in METHODS:
        raise OptionsError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    scenario.objective(objective)  # OptionsError for an unknown name
    if backend not in BACKENDS:
        raise OptionsError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if isinstance(init, str) and init not in START_CHOICES:
        raise OptionsError(f"init: expected one of {', '.join(START_CHOICES)} or an array, got {init!r}")


def _blocks(scenario, objective, method, backend, power_control, trajectory_model="direct",
            nlp_solver=None, trajectory_bound="exp", ipopt_derivatives="ad", joint_step=False):
    m = scenario.n_uavs
    use_power = power_control and m > 1
    if method in ("static", "circular"):
        tb = None
    elif method == "nonconvex":
        from .blocks.nonconvex import NonconvexTrajectoryBlock

        tb = NonconvexTrajectoryBlock(scenario, objective, nlp_solver, ipopt_derivatives)
    elif backend == "osqp" or not sca_bound_applies(scenario):
        tb = QPTrajectoryBlock(scenario, objective, qp_solver="clarabel" if backend == "clarabel" else "osqp")
    elif joint_step == "full":
        tb = SCAFullBlock(scenario, objective)
    elif joint_step == "staged":
        tb = SCAStagedBlock(scenario, objective)
    elif joint_step:
        tb = SCAJointBlock(scenario, objective)
    else:
        tb = SCATrajectoryBlock(scenario, objective, model=trajectory_model, bound=trajectory_bound)
    if not use_power:
        pb = None
    elif method == "nonconvex":
        from .blocks.nonconvex import NonconvexPowerBlock

        pb = NonconvexPowerBlock(scenario, objective, nlp_solver, ipopt_derivatives)
    elif backend == "osqp":
        pb = QPPowerBlock(scenario, objective)
    else:
        pb = SCAPowerBlock(scenario, objective, model=trajectory_model)
    return tb, pb


def sca_bound_applies(scenario):
    """Does the convex [23] trajectory bound (:class:`SCATrajectoryBlock`) hold? For a free-space
    (inverse-square) channel, at a fixed or a variable altitude (the rate depends on (q, h)
    only through d^2 = h^2 + ||q - w||^2, so the bound extends exactly). Otherwise the sca
    method's trajectory block is the linearised trust-region model of the exact rates
    (:class:`QPTrajectoryBlock`), whose steps are kept only where the exact objective does not
    decrease."""
    return scenario.channel.inverse_square is not None


#: The string values of ``solve(joint_step=...)``: the full step, and the joint step then the full.
JOINT_STAGES = ("full", "staged")


def joint_step_excluded(scenario, method, backend, power_control, trajectory_model, trajectory_bound):
    """Why the joint trajectory-power step (:class:`~uavcvx.blocks.joint.SCAJointBlock`) does
    not apply to a solve, or None where it does: sca and hybrid with Clarabel, power control,
    M > 1, a free-space channel, the "exp" trajectory bound and the direct assembly."""
    if method not in ("sca", "hybrid"):
        return f"method {method!r}: sca and hybrid only"
    if backend != "clarabel":
        return f"backend {backend!r}: clarabel only"
    if not power_control or scenario.n_uavs < 2:
        return "no power control (power_control=False or one UAV)"
    if not sca_bound_applies(scenario):
        return "the channel is not free space ([23]'s bound)"
    if trajectory_bound != "exp":
        return f"trajectory_bound {trajectory_bound!r}: the exp bound only"
    if trajectory_model != "direct":
        return f"trajectory_model {trajectory_model!r}: the direct assembly only"
    return None


def _fallback_factory(scenario, objective, method, backend, model="direct", nlp_solver=None, bound="exp",
                      ipopt_derivatives="ad", joint_step=False):
    """The alternative for a failing block. sca and hybrid: the SCA block on another backend
    (for the joint step, [23]'s trajectory step on SCS). nonconvex: the same non-convex block on
    the other NLP solver, never an SCA step (the method stays the seed's direct approach)."""
    cache = {}

    def fallback(kind):
        if kind not in cache:
            if method == "nonconvex":
                from .blocks.nonconvex import (NonconvexPowerBlock, NonconvexTrajectoryBlock,
                                               other_nlp_solver)

                alt = other_nlp_solver(nlp_solver)
                cls = NonconvexTrajectoryBlock if kind == "trajectory" else NonconvexPowerBlock
                cache[kind] = None if alt is None else (cls(scenario, objective, alt, ipopt_derivatives), alt)
            elif kind == "trajectory" and not sca_bound_applies(scenario):
                cache[kind] = None  # [23]'s trajectory bound holds for free space only
            else:
                alt = "scs" if backend == "clarabel" else "clarabel"
                blk = (SCATrajectoryBlock(scenario, objective, model=model, bound=bound) if kind == "trajectory"
                       else SCAPowerBlock(scenario, objective, model=model))
                cache[kind] = (blk, alt)
        return cache[kind]

    return fallback


def _solve(scenario, method="sca", objective="min", init=None, *, backend="clarabel",
          power_control=True, tol=1e-4, max_iter=60, seed=0, time_limit=None,
          polish_rounds=3, trajectory_model="direct", window=STOP_WINDOW, callback=None,
          nlp_solver=None, memory_limit=None, trajectory_bound=None, threads=None, power_steps=None,
          ipopt_derivatives=None, full_polish=None, bcd_tol=None, coarsen=None, joint_step=None,
          handovers=None, focus=None) -> Solution:
    """Design trajectories, schedule and power for ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    method : {"static", "circular", "sca", "nonconvex", "hybrid"}
        "static": hover at K-means centres; "circular": the circle-packing circles of [23];
        both with schedule (and power, M > 1) optimised. "sca": BCD with SCA blocks ([23]).
        "nonconvex": BCD with the blocks solved in their non-convex form by an NLP solver
        (``nlp_solver``; the seed's approach; it never takes an SCA step).
        "hybrid": "sca", then a joint non-convex polish of trajectory and power.
    objective : str
        A name of :data:`uavcvx.objectives.OBJECTIVES`: "min" (max-min, [23]), "mean", "pf"
        (proportional fairness, sum of log rates), "weighted-min" (max min_k R_k / w_k) or
        "weighted-sum" (sum_k w_k R_k), the weights being ``scenario.weights``.
    init : str or ndarray (M, N, 2) [m], optional
        "portfolio" (the default for sca and hybrid): several starts raced by successive
        halving, the survivor run to the end (:mod:`uavcvx.portfolio`; the race is recorded in
        ``Solution.options["portfolio"]``, or the coarse run's in ``options["coarse"]``; both
        as ``Solution.race``; a member whose start equals an earlier one's is run once, under
        ``duplicates``). Single starts: "circle" ([23]'s circle packing),
        "kmeans" (the seed's K-means + GA tour, the default for nonconvex), "kmeans_noga",
        "kmeans_circles" (circles about the K-means centres), "hover_tour" (fly between hover
        points above each cluster's users), "static", "hover". "best": every single start run
        to the end, the best kept (the most expensive; ``time_limit`` bounds them all together,
        a start not begun once it is spent; ``options["best_of"]`` lists each start run with
        its objective and status). Or an explicit trajectory. Ignored by
        "static" and "circular".
    backend : {"clarabel", "osqp", "scs"}
        Backend of the SCA trajectory and power blocks. "scs" (a first-order conic solver, through
        CVXPY) is there mainly as Clarabel's fallback: on the exponential-cone trajectory programs
        it seldom reaches an accepted step within its profile's 30 s a call, so a solve with it
        takes the steps of the fallback (Clarabel) at a quarter of the trust radius, slowly (README,
        "Solver faults").
    power_control : bool
        False keeps every UAV at p_max ([23]'s full-power scheme).
    tol, window : float, int
        Stop when the objective gained less than ``tol`` (relative) per iteration on average
        over the last ``window`` iterations, with the trust regions intact
        (see :meth:`BCDDriver.advance`). ``tol`` also ends the polish (a round that gained
        less).
    bcd_tol : float, optional
        The BCD's own ``tol``, the polish keeping ``tol`` (default None: ``tol``). A larger one
        hands over to the full polish sooner: with ``10 * tol`` nonconvex took about 0.9x the
        time for answers mostly within 0.05 %, lower more often than higher (README, "The full
        polish").
    max_iter : int
        Most BCD iterations of the run that is returned (each portfolio member's too).
    seed : int
        Seeds every random choice (K-means, GA); recorded in ``Solution.options``.
    time_limit : float, optional [s]
        Stop (keeping the best point so far) after this much time in all. It bounds every
        phase: the start's construction (the GA's generations and the circle packing's
        restarts stop at :data:`CONSTRUCTION_SHARE` of it; a portfolio member is not started
        unless the slowest start so far still fits), the schedule LP (HiGHS's own limit; at
        the start a greedy schedule stands in if it is cut short), the block solvers' own limits, and
        the BCD loop. An IPOPT model build cannot be cut short, hence the analytic derivatives'
        default below.
    polish_rounds : int
        hybrid, and the full polish: rounds of the non-convex polish after the BCD.
    trajectory_model : {"direct", "cvxpy"}
        How sca and hybrid (Clarabel backend) pose the SCA trajectory and power programs; the
        programs are the same. "direct" (default): assembled with SciPy sparse matrices and
        handed to Clarabel without CVXPY (a call that fails there is solved through CVXPY).
        "cvxpy": the CVXPY models, rebuilt at every call (the reference; SCS always uses it).
    trajectory_bound : {"exp", "soc", "soc-exp"}, optional
        How the SCA trajectory step bounds each link's interference term
        (:data:`uavcvx.blocks.trajectory_model.BOUNDS`): "exp" ([23]'s bound, exponential cones)
        or "soc" (the tangent of the log at the expansion point, rotated second-order cones: a
        looser bound with the same value and gradient there, and a program several times
        cheaper at scale). "soc-exp" (staged,
        :data:`~uavcvx.blocks.trajectory_model.STAGED_BOUNDS`): "soc" steps until the stopping
        rule fires, then "exp" steps until it fires again (README, "Interference bound").
        Default (None): "exp", or :data:`SCALE_BOUND` for sca and hybrid from
        :data:`SOC_MIN_LINKS` links M K N on (:func:`scale_defaults`).
    nlp_solver : {"ipopt", "trust-constr"}, optional
        The NLP solver of the non-convex blocks (nonconvex, and the hybrid polish); default
        ``"ipopt"`` (through CasADi). A failing nonconvex block is retried with the other one.
    ipopt_derivatives : {"ad", "ad-whole", "analytic"}, optional
        Where IPOPT's rate derivatives come from: CasADi's automatic differentiation of one
        slot's rate contribution, mapped over the slots ("ad", the default,
        :mod:`uavcvx.blocks.ipopt_derivatives`), CasADi's automatic differentiation of the
        whole NLP expression ("ad-whole": the same derivatives to round-off, 8-26 times slower
        to build), or the package's analytic ones as CasADi callbacks ("analytic",
        :mod:`uavcvx.blocks.ipopt_analytic`; the same steps in the trajectory and power blocks,
        the joint block's Hessian without the position-power cross terms; 1.1-2 times slower
        per IPOPT iteration). See ``solvers/README.md``.
    full_polish : bool, optional
        nonconvex and hybrid: end with the full polish, one IPOPT NLP over the schedule with
        the trajectory (and the power, with power control) from the BCD's end point
        (:class:`~uavcvx.blocks.nonconvex.NonconvexFullBlock`; up to ``polish_rounds`` rounds,
        each followed by the schedule LP). BCD stops where each block is optimal with the
        others fixed, which for the max-min objective need not be a stationary point of the
        whole problem. Default (None): on when the NLP solver is IPOPT and M K N is at most
        :data:`~uavcvx.blocks.nonconvex.FULL_MAX_LINKS`. With hybrid it replaces the joint
        trajectory-power polish. IPOPT's settings for it: ``[ipopt_full]`` over ``[ipopt]``
        (a higher iteration cap). A round whose full step is rejected takes the joint
        trajectory-power step instead, on the full NLP's compiled model with the schedule held
        (:meth:`~uavcvx.blocks.nonconvex.NonconvexFullBlock.schedule_fixed`), and on the joint
        block's own model only if that gives no usable point. With a ``time_limit`` it starts only if
        :data:`FULL_POLISH_ROOM` of the limit is left.
    coarsen : int, optional
        sca and hybrid from a named start: first solve the scenario on ``ceil(N / coarsen)``
        slots (the same start, the start portfolio by default, and the same options), then
        interpolate that design onto the N slots and run the BCD there from it
        (:mod:`uavcvx.multilevel`; the refined point is feasible by construction). The
        coarse run is summarised in ``Solution.options["coarse"]``; ``Solution.history`` is the
        fine run's; ``max_iter`` bounds each of the two runs. With a ``time_limit`` the coarse
        run gets :data:`COARSE_SHARE` of it. Not applied (and recorded so) when the coarse
        scenario would have fewer than :data:`~uavcvx.multilevel.MIN_COARSE_SLOTS` slots.
        1: off. Default (None): off, or :data:`SCALE_COARSEN` for sca and hybrid from a named
        start from :data:`COARSEN_MIN_LINKS` links M K N on (:func:`scale_defaults`). The
        options a solve took by size are named in ``Solution.options["scale_defaults"]``.
    joint_step : bool, "full" or "staged", optional
        sca and hybrid: the SCA trajectory step moves the power too, in one convex step in
        the trajectory and the log-power (:class:`~uavcvx.blocks.joint.SCAJointBlock`; [23]'s
        power step still follows it in each iteration). Default (None): on wherever it applies
        (:func:`joint_step_excluded`: Clarabel, power control, M > 1, a free-space channel, the
        "exp" trajectory bound, the direct assembly); False gives [23]'s BCD, the trajectory
        with the power fixed. "full": the schedule moves in the same step as well
        (:class:`~uavcvx.blocks.joint_schedule.SCAFullBlock`; the links near served slots in
        the program, each step about twice the joint one's cost; the schedule LP still
        follows). "staged": the joint step until the stopping rule fires, then the full step
        (:class:`~uavcvx.blocks.joint_schedule.SCAStagedBlock`; the switch recorded as
        ``bound_switch="full"``). True, "full" or "staged" where the joint step does not apply
        raises ``OptionsError``.
    handovers : bool or "coarse", optional
        sca and hybrid: before each trajectory step, try one on the latest schedule with its
        drifting hand-overs moved on a few slots, kept only if the objective (after the
        schedule LP at the new point) rose (:meth:`BCDDriver.handover_step`,
        :mod:`uavcvx.handovers`). True: in every run (the coarse run of ``coarsen`` too);
        "coarse": in the coarse run of ``coarsen`` only; False: in none. With ``threads`` of 2
        or more, a run working alone (a single start, the race's last member) takes the
        iteration's own trajectory step beside each trial, on a copy of its state, and keeps it
        only if the trial is not kept: the same iterates, in less time. Default (None): "coarse"
        where there is a coarse run (so by size from :data:`COARSEN_MIN_LINKS` links on, with
        either trajectory bound, and with a given ``coarsen`` above 1), otherwise False
        (measured in solvers/README.md, "Hand-over extrapolation" and "Hand-over trials in the
        coarse run": in every run, higher answers more often than lower at more time; in the
        coarse run only, higher answers in less time at 4 x 30 x 400 and 5 x 20 x 400, and at
        10 x 50 x 400 with the soc bound higher on 5 of 6 layouts in 1.11 times the time).
    focus : bool, optional
        sca and hybrid: focused trajectory steps (:mod:`uavcvx.focus`): on two iterations of
        every three the trajectory step first moves only the UAV-slots that moved most in the
        iteration before (a smaller program), the ordinary step following where that one is
        not kept; the stopping rule turns them off once (recorded as ``focus_off``) and the run
        ends on ordinary steps. The joint and [23]'s trajectory steps with the "exp" bound
        take them; other steps ignore the option, and so does the coarse run of ``coarsen``
        (the fine run takes them). Default off.
    memory_limit : float [GB], optional
        Refuse (OptionsError, naming the size) a scenario whose estimated memory need
        (:func:`uavcvx.sizing.estimate_memory`) is above this; default: the memory available.
    power_steps : int, optional
        SCA power steps per BCD iteration (sca, hybrid, circular, static): after the first,
        more are taken at the same trajectory and schedule while each is accepted and gains at
        least ``tol``. Default: with the start portfolio, :data:`RACE_POWER_STEPS` (1) while
        the members are halved and :data:`POWER_STEPS` (6) for the finalists from then on; 1
        (as in [23]) from a single start, where more lower the circle start's result. An
        explicit value holds for the whole run. nonconvex solves its power block as an NLP and
        always takes one.
    threads : int, optional
        sca and hybrid with a start portfolio: members advanced at once while they race
        (threads; Clarabel's solve releases the GIL, its setup does not, HiGHS calls are taken
        one at a time, so two threads gain about 1.2x on two cores: ``solvers/bench_threads.py``);
        with ``handovers``, also the worker that takes a run's own trajectory step beside each
        hand-over trial once the run works alone. The answer does not depend on it. Default:
        the CPUs available (:func:`uavcvx.portfolio.available_cpus`).
        nonconvex races one member at a time (its NLP solvers are not run concurrently).
    callback : callable(IterationRecord) -> bool or None, optional
        Called after every BCD iteration (of every portfolio member while they race) with that
        iteration's typed record (:class:`uavcvx.records.IterationRecord`; ``record.start``
        names the member in a race; calls never overlap, also when members race in threads). Returning
        ``False`` stops the solve cleanly: the best point so far is returned, with
        ``Solution.status == "callback"``.

    Returns
    -------
    Solution
        Always feasible (``uavcvx.check(...).ok``) and never worse than its initial point.
        ``Solution.status`` says how it ended. The first Ctrl-C (SIGINT) in the main thread
        stops the solve after the block call under way and returns the best point so far with
        status "interrupted"; a second one raises ``KeyboardInterrupt`` (:mod:`uavcvx.interrupt`).

    Raises
    ------
    ScenarioError, OptionsError
        For invalid input only; solver faults are handled and recorded in the history.
    """
    if init is None:
        init = _DEFAULT_INIT.get(method, "circle")
    _validate(scenario, method, objective, backend, init)
    if not (isinstance(tol, (int, float)) and tol >= 0 and np.isfinite(tol)):
        raise OptionsError(f"tol: expected a non-negative number, got {tol!r}")
    if bcd_tol is not None and not (isinstance(bcd_tol, (int, float)) and not isinstance(bcd_tol, bool)
                                    and bcd_tol >= 0 and np.isfinite(bcd_tol)):
        raise OptionsError(f"bcd_tol: expected a non-negative number or None, got {bcd_tol!r}")
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 0):
        raise OptionsError(f"max_iter: expected a non-negative integer, got {max_iter!r}")
    _check_positive_int("window", window)
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and not isinstance(time_limit, bool)
                                       and time_limit > 0 and not np.isnan(time_limit)):
        raise OptionsError(f"time_limit: expected a positive number of seconds or None, got {time_limit!r}")
    if not isinstance(power_control, (bool, np.bool_)):
        raise OptionsError(f"power_control: expected True or False, got {power_control!r}")
    check_model(trajectory_model)
    if trajectory_bound is not None:
        check_bound(trajectory_bound)
    from .blocks.nonconvex import DEFAULT_NLP_SOLVER, check_nlp_solver

    nlp_solver = check_nlp_solver(DEFAULT_NLP_SOLVER if nlp_solver is None else nlp_solver)
    from .blocks.ipopt import check_derivatives

    ipopt_derivatives = check_derivatives("ad" if ipopt_derivatives is None else ipopt_derivatives)
    from .sizing import check_size

    n_starts = 1
    if isinstance(init, str) and init == "portfolio":
        from .portfolio import PORTFOLIO

        n_starts = len(PORTFOLIO)
    check_size(scenario, method, n_starts, memory_limit)
    if full_polish is not None and not isinstance(full_polish, (bool, np.bool_)):
        raise OptionsError(f"full_polish: expected True, False or None, got {full_polish!r}")
    if full_polish and method in ("nonconvex", "hybrid"):
        from .blocks.ipopt import casadi_available

        if not casadi_available():
            raise OptionsError("full_polish: the full polish needs IPOPT (pip install casadi)")
    if not (isinstance(polish_rounds, (int, np.integer)) and polish_rounds >= 0):
        raise OptionsError(f"polish_rounds: expected a non-negative integer, got {polish_rounds!r}")
    if callback is not None and not callable(callback):
        raise OptionsError(f"callback: expected a callable or None, got {type(callback).__name__}")
    _check_positive_int("power_steps", power_steps, allow_none=True)
    _check_positive_int("threads", threads, allow_none=True)
    _check_positive_int("coarsen", coarsen, allow_none=True)
    if method in ("static", "circular"):
        init = "static" if method == "static" else "circle"
    if handovers is not None and not isinstance(handovers, (bool, np.bool_)) and not (
            isinstance(handovers, str) and handovers == "coarse"):
        raise OptionsError(f"handovers: expected True, False, \"coarse\" or None, got {handovers!r}")
    if handovers and method not in ("sca", "hybrid"):
        raise OptionsError(f"handovers: the hand-over extrapolation is a step of sca and hybrid, not of {method}")
    trajectory_bound, coarsen, handovers, by_size = scale_defaults(scenario, method, backend, init,
                                                                   trajectory_bound, coarsen, handovers)
    fine_handovers = handovers is True  # the trials in the run on the scenario's own slots
    if focus is not None and not isinstance(focus, (bool, np.bool_)):
        raise OptionsError(f"focus: expected True, False or None, got {focus!r}")
    if focus and method not in ("sca", "hybrid"):
        raise OptionsError(f"focus: focused trajectory steps are a step of sca and hybrid, not of {method}")
    focus = bool(focus)
    if (joint_step is not None and not isinstance(joint_step, (bool, np.bool_))
            and joint_step not in JOINT_STAGES):
        raise OptionsError(f"joint_step: expected True, False, \"full\", \"staged\" or None, "
                           f"got {joint_step!r}")
    why_not = joint_step_excluded(scenario, method, backend, power_control, trajectory_model, trajectory_bound)
    if joint_step and why_not:
        raise OptionsError(f"joint_step: the joint trajectory-power step does not apply here ({why_not})")
    joint_step = (why_not is None if joint_step is None
                  else joint_step if joint_step in JOINT_STAGES else bool(joint_step))
    portfolio = isinstance(init, str) and init == "portfolio"
    given_power_steps = power_steps
    race_steps = power_steps
    if power_steps is None:
        power_steps = POWER_STEPS if portfolio else 1
        race_steps = RACE_POWER_STEPS if portfolio else 1
    common = dict(backend=backend, power_control=power_control, tol=tol, max_iter=max_iter, seed=seed,
                  time_limit=time_limit, polish_rounds=polish_rounds, trajectory_model=trajectory_model,
                  window=window, nlp_solver=nlp_solver, memory_limit=memory_limit,
                  trajectory_bound=trajectory_bound, threads=threads, power_steps=power_steps,
                  ipopt_derivatives=ipopt_derivatives, full_polish=full_polish, bcd_tol=bcd_tol,
                  coarsen=coarsen, joint_step=joint_step, handovers=handovers, focus=focus)
    if bcd_tol is None:
        bcd_tol = tol
    if isinstance(init, str) and init == "best":
        # every single start in turn, within one time_limit for all: each runs on what is left
        # (the first always starts), and none starts once it is spent or the user has stopped
        t_best = time.perf_counter()
        best, ran = None, []
        for name in INITS:
            left = None if time_limit is None else time_limit - (time.perf_counter() - t_best)
            if ran and ((left is not None and left <= 0) or interrupt.requested()
                        or ran[-1][2] in ("callback", "interrupted")):
                break
            sol = _solve(scenario, method, objective, name, callback=callback,
                         **dict(common, time_limit=left if left is None else max(left, 1e-3)))
            ran.append([name, float(sol.objective), sol.status])
            if best is None or sol.objective > best.objective:
                best = sol
        best.options["init"] = f"best ({best.options['init']})"
        best.options["scale_defaults"] = by_size
        best.options["best_of"] = ran  # [start, objective, status] of each start run
        best.options["time_limit"] = time_limit
        best.solve_time = time.perf_counter() - t_best
        return best
    t0 = time.perf_counter()
    p0 = np.full((scenario.n_uavs, scenario.n_slots), scenario.p_max)
    options = {"method": method, "objective": objective,
               "init": init if isinstance(init, str) else "array", **common, "scale_defaults": by_size}
    coarse_stop = None
    if coarsen is not None and coarsen > 1 and method in ("sca", "hybrid") and isinstance(init, str):
        # the coarse run takes ordinary trajectory steps: its programs are small, and focused
        # ones there moved the fine run's start (solvers/README.md, "Focused trajectory steps")
        refined, record = _coarse_start(scenario, objective, init, coarsen, callback,
                                        {**common, "power_steps": given_power_steps, "focus": False,
                                         "handovers": bool(handovers)})
        options["coarse"] = record
        if refined is not None:
            init, p0 = refined
            race_steps = power_steps  # the fine run goes on as the coarse run's survivor did
            coarse_stop = record["status"] if record["status"] in ("callback", "interrupted") else None
    if isinstance(init, str) and init == "portfolio":
        from .portfolio import member_builders

        builders = member_builders(scenario, objective, seed)
    else:
        builders = [(options["init"], lambda deadline=None: initial_trajectory(scenario, init, as_rng(seed), deadline))]
    zero = np.zeros((scenario.n_uavs, scenario.n_users, scenario.n_slots))
    base_method = "sca" if method == "hybrid" else method
    drivers, starts, skipped, duplicates = [], [], [], {}
    deadline = None if time_limit is None else t0 + CONSTRUCTION_SHARE * time_limit
    slowest = 0.0  # the longest build and start of a member so far [s]
    for name, build in builders:
        if drivers and time_limit is not None and time.perf_counter() - t0 + slowest >= time_limit:
            skipped.append(name)  # no time for another start: race the members already started
            continue
        t_member = time.perf_counter()
        q0 = build(deadline)
        if scenario.variable_altitude and q0.shape[-1] != 3:  # the horizontal start at its best altitude
            q0 = with_altitude(scenario, q0, initial_altitude(scenario, q0, objective))
        same = next((n for n, q in starts if q.shape == q0.shape and np.array_equal(q, q0)), None)
        if same is not None:  # a member already started makes this run: its driver stands for both
            duplicates[name] = same
            continue
        if not check(scenario, trajectory=q0, power=p0, schedule=zero).ok:
            continue
        starts.append((name, q0))
        tb, pb = _blocks(scenario, objective, base_method, backend, power_control, trajectory_model,
                         nlp_solver, trajectory_bound, ipopt_derivatives, joint_step)
        drv = BCDDriver(scenario, objective, tb, pb, backend,
                        fallback=_fallback_factory(scenario, objective, base_method, backend, trajectory_model,
                                                   nlp_solver, trajectory_bound, ipopt_derivatives, joint_step),
                        tol=bcd_tol, max_iter=max_iter, time_limit=time_limit, window=window,
                        callback=callback, label=name if len(builders) > 1 else None,
                        power_steps=1 if base_method == "nonconvex" else race_steps,
                        handovers=fine_handovers, focus=focus)
        drivers.append(drv.start(q0, p0, t_start=t0))
        slowest = max(slowest, time.perf_counter() - t_member)
    if not drivers:
        raise OptionsError("init: the initial trajectory violates the speed, periodicity or "
                           "collision constraints")
    if len(builders) > 1:
        from .portfolio import RACE_POLICIES, available_cpus, race

        n_threads = 1 if method == "nonconvex" else min(threads or available_cpus(), len(drivers))
        if n_threads > 1 and callback is not None:
            shared = _serialised(callback)
            for d in drivers:
                d.callback = shared
        copies = [1 + sum(same == n for same in duplicates.values()) for n, _ in starts]
        winner, record = race(drivers, [n for n, _ in starts], threads=n_threads,
                              final_power_steps=None if base_method == "nonconvex" else power_steps,
                              copies=copies, **RACE_POLICIES["default"])
        record["race_power_steps"] = 1 if base_method == "nonconvex" else race_steps
        record["threads"] = n_threads
        record["not_started"] = skipped
        record["duplicates"] = duplicates
        options["portfolio"] = record
    else:
        winner = 0
        if coarse_stop is None:
            from .portfolio import available_cpus

            n_threads = 1 if method == "nonconvex" or not fine_handovers else (threads or available_cpus())
            if n_threads > 1:  # the own trajectory step beside each hand-over trial
                with ThreadPoolExecutor(max_workers=1) as spare:
                    drivers[0].spare = spare
                    try:
                        drivers[0].advance()
                    finally:
                        drivers[0].spare = None
            else:
                drivers[0].advance()
        else:  # the user stopped the coarse run: the refined point is the answer
            drivers[0].stopped = drivers[0].history[-1]["stopped"] = coarse_stop
    driver = drivers[winner]
    if driver.stopped is None:  # the race itself was cut short: say why on the returned run
        why = "interrupted" if interrupt.requested() else next(
            (r for r in ("interrupted", "callback", "time_limit") if any(d.stopped == r for d in drivers)), None)
        if why is not None:
            driver.stopped = driver.history[-1]["stopped"] = why
    q, p, a, history = driver.state["q"], driver.state["p"], driver.state["a"], driver.history
    full = method in ("nonconvex", "hybrid") and _full_polish_applies(scenario, full_polish, nlp_solver)
    options["full_polish"] = full
    options["bcd_tol"] = bcd_tol
    smooth = scenario.channel.smoothed()
    if method in ("nonconvex", "hybrid") and smooth is not scenario.channel:
        # the channel the NLPs were built on (every reported value is the scenario's own)
        options["nlp_channel"] = smooth.to_dict()
    driver.tol = tol  # the polish's own rule
    left = driver.remaining()  # with a time limit the polish's model build cannot be cut short
    room = left is None or left >= FULL_POLISH_ROOM * time_limit
    if full and room and not interrupt.requested() and driver.stopped not in ("time_limit", "callback", "interrupted"):
        from .blocks.nonconvex import NonconvexFullBlock

        joint = power_control and scenario.n_uavs > 1
        full_block = NonconvexFullBlock(scenario, objective, power=joint, ipopt_derivatives=ipopt_derivatives)
        # a rejected full step falls back to the BCD's schedule: first on the full block's own
        # compiled model (no build), then, should that fail too, on the joint block's own model
        chain = [full_block, full_block.schedule_fixed(),
                 IfFailed(_polish_block(scenario, objective, joint, nlp_solver, ipopt_derivatives))]
        q, p, a, history = driver.polish(chain, rounds=polish_rounds)
    elif method == "hybrid" and not interrupt.requested():
        blk = _polish_block(scenario, objective, power_control and scenario.n_uavs > 1, nlp_solver, ipopt_derivatives)
        q, p, a, history = driver.polish(blk, rounds=polish_rounds)
    rates = channel.user_rates(scenario, q, p, a)
    return Solution(scenario=scenario, trajectory=q, power=p, schedule=a, user_rates=rates,
                    objective=scenario.objective(objective).value(rates), objective_name=objective,
                    method=method, history=history, options=options,
                    solve_time=time.perf_counter() - t0)


#: With ``coarsen`` and a ``time_limit``: the share of the limit the coarse run may take.
COARSE_SHARE = 0.6


def _coarse_start(scenario, objective, init, factor, callback, options):
    """Solve the coarse scenario of ``coarsen=factor`` and refine its design onto the scenario's
    slots (:mod:`uavcvx.multilevel`).

    Returns ``((trajectory (M, N, D) [m], power (M, N) [W]) or None, record)``: None when the
    coarsening is not applied (``record["applied"]`` False and ``record["why"]``); the record
    (JSON-ready) has the coarse slots, separation, whether the coarse run tried hand-overs,
    objective, iterations, status, time, and the coarse race's record when it raced a portfolio.
    """
    from .multilevel import MIN_COARSE_SLOTS, coarse_scenario, coarse_slots, refine

    nc = coarse_slots(scenario, factor)
    record = {"factor": int(factor), "n_slots": nc, "applied": False}
    if nc < MIN_COARSE_SLOTS:
        record["why"] = f"{nc} coarse slots (fewer than {MIN_COARSE_SLOTS})"
        return None, record
    try:
        coarse_sc = coarse_scenario(scenario, factor)
    except ScenarioError as exc:
        record["why"] = f"no coarse scenario: {exc}"
        return None, record
    t = time.perf_counter()
    sub = dict(options, coarsen=1, full_polish=False)
    if options.get("time_limit") is not None:
        sub["time_limit"] = COARSE_SHARE * options["time_limit"]
    if callback is not None:  # the callback sees the coarse run's iterations as phase "coarse"
        user_callback = callback

        def callback(rec):
            return user_callback(dataclasses.replace(rec, phase="coarse"))
    coarse = _solve(coarse_sc, "sca", objective, init, callback=callback, **sub)
    q, p = refine(coarse.positions, coarse.power, scenario.n_slots)  # (M, N, 3) at a variable altitude
    zero = np.zeros((scenario.n_uavs, scenario.n_users, scenario.n_slots))
    record.update(d_min=float(coarse_sc.d_min), handovers=bool(sub["handovers"]),
                  objective=float(coarse.objective),
                  iterations=int(coarse.iterations), status=str(coarse.status),
                  time=time.perf_counter() - t)
    if "portfolio" in coarse.options:
        record["portfolio"] = coarse.options["portfolio"]
    if not check(scenario, trajectory=q, power=p, schedule=zero).ok:  # not expected (module docstring)
        record["why"] = "the refined design failed the feasibility check"
        return None, record
    record["applied"] = True
    return (q, p), record


class IfFailed:
    """A member of a polish chain (:meth:`BCDDriver.polish`) tried only if the member before it
    gave no usable point (none, or one infeasible by check), not when that point was merely no
    better: ``block`` solves the same program on a model of its own."""

    def __init__(self, block):
        self.block = block


def _polish_block(scenario, objective, joint, nlp_solver, ipopt_derivatives):
    """The hybrid's polish block for the BCD's schedule: trajectory and power jointly, or the
    trajectory alone (one UAV, or full power)."""
    from .blocks.nonconvex import NonconvexJointBlock, NonconvexTrajectoryBlock

    return (NonconvexJointBlock if joint else NonconvexTrajectoryBlock)(scenario, objective, nlp_solver,
                                                                       ipopt_derivatives)


def scale_defaults(scenario, method, backend="clarabel", init="portfolio", trajectory_bound=None, coarsen=None,
                   handovers=None):
    """The trajectory bound, coarsening factor and hand-over trials of a solve, the ones not
    given (None) set by size: for sca and hybrid, :data:`SCALE_COARSEN` from a named start from
    :data:`COARSEN_MIN_LINKS` links M K N on, and "soc" (:data:`SCALE_BOUND`; with Clarabel,
    where [23]'s convex bound applies) from :data:`SOC_MIN_LINKS` on; otherwise 1 (off) and
    "exp". ``handovers`` not given is "coarse" (trials in the coarse run only) wherever there
    is a coarse run (``coarsen`` above 1, by size or given), with either bound; otherwise False.

    Returns ``(trajectory_bound, coarsen, handovers, by_size)``, ``handovers`` True, False or
    "coarse", ``by_size`` the names (of "trajectory_bound", "coarsen", "handovers") that took
    their large-network value here.
    """
    links = scenario.n_links if method in ("sca", "hybrid") else 0
    by_size = []
    if trajectory_bound is None:
        trajectory_bound = "exp"
        if links >= SOC_MIN_LINKS and backend == "clarabel" and sca_bound_applies(scenario):
            trajectory_bound = SCALE_BOUND
            by_size.append("trajectory_bound")
    if coarsen is None:
        coarsen = 1
        if links >= COARSEN_MIN_LINKS and isinstance(init, str):
            coarsen = SCALE_COARSEN
            by_size.append("coarsen")
    if handovers is None:
        coarse_run = coarsen > 1 and method in ("sca", "hybrid") and isinstance(init, str)
        handovers = "coarse" if coarse_run else False
        if handovers and "coarsen" in by_size:
            by_size.append("handovers")
    return trajectory_bound, coarsen, handovers if handovers == "coarse" else bool(handovers), by_size


def _own_time_limit(res):
    """Whether a block's solver stopped at its own time limit (a profile's, not the solve's):
    Clarabel's "MaxTime", or SCS's "reached time_limit_secs" (its point may still be usable)."""
    return res.extras.get("raw_status") == "MaxTime" or bool(res.extras.get("own_time_limit"))


def _full_polish_applies(scenario, full_polish, nlp_solver):
    """Whether the full polish runs (``solve``'s ``full_polish``; None: the default rule: IPOPT,
    and at most :data:`~uavcvx.blocks.nonconvex.FULL_MAX_LINKS` links)."""
    if full_polish is not None:
        return bool(full_polish)
    from .blocks.ipopt import casadi_available
    from .blocks.nonconvex import DEFAULT_NLP_SOLVER, FULL_MAX_LINKS

    return (nlp_solver or DEFAULT_NLP_SOLVER) == "ipopt" and casadi_available() and scenario.n_links <= FULL_MAX_LINKS


def _check_positive_int(name, value, allow_none=False):
    """Refuse (OptionsError) a ``value`` that is not a positive integer (or None if allowed)."""
    if allow_none and value is None:
        return
    if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1):
        raise OptionsError(f"{name}: expected a positive integer{' or None' if allow_none else ''}, got {value!r}")


def _serialised(callback):
    """``callback`` behind a lock, so that calls from racing threads never overlap; once it
    has returned False it is not called again (a member still finishing its iteration in
    another thread is told False at once)."""
    lock = threading.Lock()
    said_stop = []

    def call(rec):
        with lock:
            if said_stop:
                return False
            out = callback(rec)
            if out is False:
                said_stop.append(True)
            return out
    return call


@functools.wraps(_solve)
def solve(*args, **kwargs) -> Solution:
    # the first Ctrl-C stops the run with the best point so far (status "interrupted")
    with interrupt.interrupt_guard():
        return _solve(*args, **kwargs)
