"""The start portfolio: several initial trajectories raced by successive halving.

Which local optimum BCD reaches depends mostly on where it starts, and no single start is
best on every layout ([23]'s circles lose to K-means tours on most random layouts, and the
``mean`` objective with one UAV is solved exactly only by hovering above a user). The
portfolio starts BCD from each member and races them (:func:`race`, default policy): every
member runs ``rung`` = 2 iterations and the better half (by the exact objective) goes on, but
never fewer than :data:`FINALISTS` = 3 (so with four members one leaves after the first rung).
The finalists then run on ``rung`` iterations at a time, and a trailing finalist is dropped as
soon as even its optimistic projection (its current gain per iteration kept up for the
iterations left, at most :data:`PRUNE_HORIZON` = 20) falls below the leader's objective; the
survivor runs to the end. In threads, the finalists' rounds overlap (one that has ended a
round goes on into the next, one leaves as soon as it is behind, :func:`_prune`) so that three finalists keep two
threads busy; the decisions are still those of rounds run in turn. Each member's run is the one it would have made alone, so the
winner's history is a complete BCD history. The policy was chosen by replaying every member's
single-start history through this function (``solvers/bench_portfolio.py``) and then measured
live against the policy before it (two finalists, no horizon) on the 120-case race grid
(``solvers/bench_power_steps.py --policy``; ``solvers/README.md``).

A member whose start is exactly an earlier member's makes exactly that member's run, so it is
not run again (:func:`uavcvx.solve` lists it under ``duplicates`` in the race record): the
earlier member's driver stands for both (``race(copies=)``), so the race decides as if both had
run.

Because every member's objective is non-decreasing and members leave the race only behind a
better one, the result is never below any member's value at any point it reached, including
its start.
"""
from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

import numpy as np

from .init import hover_above_user_trajectory, initial_trajectory
from .scenario import as_rng

__all__ = ["PORTFOLIO", "portfolio_members", "member_builders", "race", "RUNG_ITERATIONS", "FINALISTS",
           "PRUNE_HORIZON", "RACE_POLICIES", "available_cpus"]

#: Named members raced by ``init="portfolio"`` (see :data:`uavcvx.init.INITS`).
PORTFOLIO = ("circle", "kmeans", "kmeans_circles", "hover_tour")

#: Iterations of the first rung (and of each step of the finalists' pruning).
RUNG_ITERATIONS = 2
#: Members left when halving stops; they race on with pruning (2 before the third finalist
#: was measured to keep the circle member on M = 3 layouts where it is the best start).
FINALISTS = 3
#: The pruning's projection counts at most this many iterations ahead (``race(horizon=)``;
#: None: all those left before ``max_iter``, as before), so that a third finalist far behind
#: leaves early.
PRUNE_HORIZON = 20

#: Race policies (keyword arguments of :func:`race`) compared by ``solvers/bench_portfolio``;
#: "default" is the one :func:`uavcvx.solve` uses.
RACE_POLICIES = {
    "default": {},
    "2 finalists, pruned (the default before)": {"finalists": 2, "horizon": None},
    "before (rung 3, halving to one)": {"rung": 3, "finalists": 1, "prune": False},
    "rung 5": {"rung": 5, "finalists": 1, "prune": False},
    "rung 3, 2 finalists": {"rung": 3, "finalists": 2, "prune": False},
    "rung 2, 2 finalists": {"rung": 2, "finalists": 2, "prune": False},
    "rung 3, 2 finalists, pruned": {"rung": 3, "finalists": 2, "prune": True, "horizon": None},
    "rung 2, 3 finalists, pruned": {"rung": 2, "finalists": 3, "prune": True, "horizon": None},
    "rung 2, growth 4": {"rung": 2, "growth": 4, "finalists": 1, "prune": False},
    "rung 2, growth 6": {"rung": 2, "growth": 6, "finalists": 1, "prune": False},
    "rung 3, growth 4": {"rung": 3, "growth": 4, "finalists": 1, "prune": False},
    "rung 3, growth 5": {"rung": 3, "growth": 5, "finalists": 1, "prune": False},
    "rung 1, growth 8": {"rung": 1, "growth": 8, "finalists": 1, "prune": False},
    "all to the end": {"finalists": len(PORTFOLIO), "horizon": None},
    "deferred power steps": {"finalists": 2, "horizon": None, "defer_power_steps": True},
    "3 finalists, deferred power steps": {"finalists": 3, "horizon": None, "defer_power_steps": True},
    "3 finalists, horizon 20": {"finalists": 3, "horizon": 20},
}


def portfolio_members(scenario, objective, seed=0):
    """The portfolio's members: a list of ``(name, trajectory (M, N, 2) [m])``.

    :data:`PORTFOLIO`, each built from its own generator seeded by ``seed`` (so a member is the
    start that ``init=name, seed=seed`` gives); for a linear objective (mean, weighted sum) with
    one UAV, also a hover above each user ("hover_user_k"), one of which is optimal for ``mean``.
    """
    return [(name, build()) for name, build in member_builders(scenario, objective, seed)]


def member_builders(scenario, objective, seed=0):
    """The members of :func:`portfolio_members` unbuilt: ``(name, build)`` pairs, ``build()``
    giving the trajectory, so that a caller with a time limit can stop building;
    ``build(deadline)`` passes a deadline to the construction (:func:`uavcvx.init.initial_trajectory`)."""
    out = [(name, lambda deadline=None, name=name: initial_trajectory(scenario, name, as_rng(seed), deadline))
           for name in PORTFOLIO]
    if scenario.objective(objective).kind == "linear" and scenario.n_uavs == 1:
        out += [(f"hover_user_{k}", lambda deadline=None, k=k: hover_above_user_trajectory(scenario, k, as_rng(seed)))
                for k in range(scenario.n_users)]
    return out


def available_cpus():
    """CPUs this process may run on (its affinity set where the platform has one)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # no affinity call here (macOS, Windows)
        return max(os.cpu_count() or 1, 1)


def race(drivers, names, rung=RUNG_ITERATIONS, finalists=FINALISTS, growth=2, prune=True, threads=1,
         final_power_steps=None, defer_power_steps=False, horizon=PRUNE_HORIZON, copies=None):
    """Successive halving over started :class:`~uavcvx.bcd.BCDDriver` runs.

    Parameters
    ----------
    drivers : list of BCDDriver, each already ``start``-ed from its member's trajectory
    names : list of str, the members' names
    rung : int, iterations of the first rung
    finalists : int, members that run to the end (the best of them wins); halving stops when
        this many are left and never keeps fewer
    growth : int, each rung ends after ``growth`` times the iterations of the one before
    prune : bool, with several finalists: advance them ``rung`` iterations at a time, and drop
        a trailing finalist once even its optimistic projection (its current objective plus its
        gain per iteration over the last ``rung`` iterations, times the iterations it has left
        before ``max_iter``, or at most ``horizon`` of them) is below the leader's current
        objective, or once it has stopped
    threads : int, members advanced at once (the answer does not depend on it)
    final_power_steps : int, optional, the power steps per iteration
        (:attr:`~uavcvx.bcd.BCDDriver.power_steps`) of the finalists from the end of the
        halving on (through the pruning and the run to the end); None: each driver keeps its own
    defer_power_steps : bool, with ``final_power_steps``: the finalists take them only once
        they have converged at their own power steps (:attr:`~uavcvx.bcd.BCDDriver.later_power_steps`),
        so that each finalist's answer is never below the one its own steps reach
    copies : list of int, optional, how many members each driver stands for (default one
        each): members with the very same start make the very same run, so one driver runs it
        and the halving counts and ranks it that many times in a row. The halving's decisions,
        the finalists' power steps and the answer are then those of the race in which every
        copy ran on its own (which could differ only where another member's score equals theirs
        exactly); only the copies' repeated work is saved.

    Returns
    -------
    winner : int, index of the surviving driver, run to its end
    record : dict, JSON-ready: ``members`` (name, start objective, objective at the end of
        each rung it ran, the rung it left at), ``rungs`` (the cumulative iteration count of
        each rung and who survived it), ``winner`` and ``policy`` (this call's rung,
        finalists, growth, prune, defer_power_steps and horizon)
    """
    alive = list(range(len(drivers)))
    members = [{"name": n, "start": float(d.history[0]["objective"]), "rungs": [], "left_at": None}
               for n, d in zip(names, drivers)]
    rungs = []
    user_stop = lambda: any(d.stopped in ("callback", "interrupted") for d in drivers)  # noqa: E731
    halt = lambda: any(d.stopped in ("time_limit", "callback", "interrupted") for d in drivers)  # noqa: E731
    pool = ThreadPoolExecutor(max_workers=int(threads)) if int(threads) > 1 else None
    if pool is not None:
        for d in drivers:  # a callback stop in one member halts the others mid-rung
            d.halt = user_stop
    try:
        def advance(jobs, stop=user_stop):
            """Advance ``(index, iterations or None)`` pairs, at once when there is a pool;
            one after another, a member is not started once ``stop()`` holds."""
            jobs = [(i, k) for i, k in jobs if k is None or k > 0]
            if pool is None or len(jobs) < 2:
                for i, k in jobs:
                    if not stop():
                        drivers[i].spare = pool  # alone: the pool's workers are free for it
                        try:
                            drivers[i].advance(k)
                        finally:
                            drivers[i].spare = None
                return
            if stop():
                return
            for fut in [pool.submit(drivers[i].advance, k) for i, k in jobs]:
                fut.result()

        count = list(copies) if copies is not None else [1] * len(drivers)
        budget = rung
        r = 0
        while sum(count[i] for i in alive) > finalists:
            r += 1
            advance([(i, max(budget - drivers[i].iteration, 0)) for i in alive])
            for i in alive:
                members[i]["rungs"].append(float(drivers[i].state["objective"]))
            order = sorted(alive, key=lambda i: (-_score(drivers[i]), i))
            seats = [i for i in order for _ in range(count[i])]  # every member a driver stands for
            seats = seats[: max(1, finalists, len(seats) // 2)]
            keep = [i for i in order if i in seats]
            for i in keep:
                count[i] = seats.count(i)
            for i in order[len(keep):]:
                members[i]["left_at"] = r
            rungs.append({"iterations": budget, "survivors": [names[i] for i in keep]})
            alive = keep
            if halt():
                break
            budget *= growth
        if final_power_steps is not None:  # the finalists run on with their own power steps
            for i in alive:
                if defer_power_steps:
                    drivers[i].later_power_steps = int(final_power_steps)
                else:
                    drivers[i].power_steps = int(final_power_steps)
        if prune and len(alive) > 1 and not halt():
            alive = _prune(drivers, alive, members, rung, horizon, pool, int(threads), halt)
        advance([(i, None) for i in alive])  # the finalists, each run to its end
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    for i in alive:
        members[i]["final"] = float(drivers[i].state["objective"])
    winner = max(alive, key=lambda i: (_score(drivers[i]), -i))
    # by construction the winner is the best; guard against a tie broken the other way (a
    # pruned member is behind the winner by construction, and may have run a round past its
    # pruning: its state is not the one the race recorded)
    best = max((i for i in range(len(drivers)) if members[i]["left_at"] != "pruned"),
               key=lambda i: (_score(drivers[i]), -i))
    if _score(drivers[best]) > _score(drivers[winner]):
        winner = best
    policy = {"rung": int(rung), "finalists": int(finalists), "growth": growth, "prune": bool(prune),
              "defer_power_steps": bool(defer_power_steps), "horizon": horizon}
    return winner, {"members": members, "rungs": rungs, "winner": names[winner], "policy": policy}


def _prune(drivers, alive, members, rung, horizon, pool, workers, halt):
    """The finalists' pruning of :func:`race`; returns the finalists left.

    Round ``r`` takes each finalist to ``r * rung`` iterations past where the pruning found it
    (or to its stop); once every finalist has ended the round, the leader (best objective there)
    stays, and so does every other finalist that has not stopped and whose projection
    (:func:`_projection`) there reaches the leader's objective. The pruning ends with one
    finalist, or when those kept have all stopped, or at ``halt()``.

    Work flows: with a pool (of ``workers`` threads), the finalists advance one iteration at a
    time, the one fewest iterations into the pruning first, and one that has ended the
    undecided round goes on into the next (one round ahead at most) while the others catch
    up, so that no worker idles while three finalists share two. (Running the finalist furthest
    ahead first instead, without a limit, was no faster live on the default scenario and up to
    1.56 times slower than rounds in turn on a replay of the 120-case race grid, where this
    order took a median 0.92 of their time: ``solvers/bench_race_order.py``.) Every decision is read from the
    finalists' histories at the round's end, never from a point past it, so the decisions,
    the record and the answer are those of rounds run one after another. A finalist that has
    ended the undecided round leaves as soon as its projection there (or its objective, if it
    stopped) is below the objective another finalist has already reached within the round: the
    objectives never fall, so the round's leader will be at least as far ahead, and the
    decision at the round's end would be the same. A finalist pruned while ahead has its record
    (``final``) at the round where it left; the iterations it ran past it are lost work.
    """
    base = {i: drivers[i].iteration for i in alive}
    running = {}  # finalist -> (the future of the one iteration it runs, its iteration at the submit)
    decided = 0   # rounds decided

    def ready():
        """The finalists that may run their next iteration, the one fewest iterations into the
        pruning first: on one worker only those within the undecided round (nothing is gained
        there by running ahead), on more also those one round past it."""
        rounds = decided + (1 if workers < 2 else 2)
        return [i for _, i in sorted((drivers[i].iteration - base[i], i) for i in alive
                                     if i not in running and drivers[i].stopped is None
                                     and drivers[i].iteration < base[i] + rounds * rung)]

    def known(i):
        """Finalist ``i``'s last iteration that is settled (not being run) and if it stopped there."""
        if i in running:
            return running[i][1], False
        return drivers[i].iteration, drivers[i].stopped is not None

    def at_end(i, end):
        """Finalist ``i`` at iteration ``end`` or its stop before: (iteration, stopped there), or
        None while it has not got there."""
        it, stopped = known(i)
        if it < end and not stopped:
            return None
        return min(it, end), stopped and it <= end

    def leave(i, at):
        """Finalist ``i`` is pruned; its record is its objective after iteration ``at``."""
        members[i]["left_at"] = "pruned"
        members[i]["final"] = float(drivers[i].history[at]["objective"])

    def decide():
        """Take every decision the settled iterations allow; True when the pruning is over."""
        nonlocal alive, decided
        while len(alive) > 1 and not halt():
            end = {i: base[i] + (decided + 1) * rung for i in alive}
            ends = {i: at_end(i, end[i]) for i in alive}
            reached = {i: _score(drivers[i], min(known(i)[0], end[i])) for i in alive}
            for i in [i for i in alive if ends[i] is not None]:
                # its best hope: its objective if it stopped there, else its projection
                own = _score(drivers[i], ends[i][0]) if ends[i][1] else \
                    _projection(drivers[i], rung, horizon, at=ends[i][0])
                if own < max(reached[j] for j in alive if j != i):  # behind already: it leaves
                    leave(i, ends[i][0])
                    alive = [j for j in alive if j != i]
                    if len(alive) == 1:
                        return True
            if any(ends[i] is None for i in alive):
                return False  # the round is not complete
            score = {i: _score(drivers[i], ends[i][0]) for i in alive}
            lead = max(alive, key=lambda i: (score[i], -i))
            keep = [i for i in alive if i == lead or (not ends[i][1] and _projection(
                drivers[i], rung, horizon, at=ends[i][0]) >= score[lead])]
            for i in alive:
                if i not in keep:
                    leave(i, ends[i][0])
            decided += 1
            alive = keep
            if all(ends[i][1] for i in keep):
                return True
        return True

    try:
        while not decide():
            todo = ready()
            for i in todo[: max(workers - len(running), 0)]:
                if pool is None:
                    before = drivers[i].iteration
                    drivers[i].advance(1)
                    if drivers[i].iteration == before and drivers[i].stopped is None:
                        return alive  # it would not move (a stop asked for): no round can end
                else:
                    running[i] = (pool.submit(drivers[i].advance, 1), drivers[i].iteration)
            if pool is None:
                if not todo:
                    return alive
                continue
            if not running:
                return alive  # nothing can move and no round can end (a stop asked for)
            done, _ = wait([f for f, _ in running.values()], return_when=FIRST_COMPLETED)
            for i in [i for i, (f, _) in running.items() if f in done]:
                f, before = running.pop(i)
                f.result()
                if drivers[i].iteration == before and drivers[i].stopped is None:
                    return alive  # it would not move (a stop asked for): no round can end
    finally:
        for f, _ in running.values():  # finalists pruned mid-iteration, or a failure: let them end
            f.exception()
    return alive


def _projection(driver, span, horizon=None, at=None):
    """An optimistic final objective: the objective at iteration ``at`` (default: the current
    one) plus the mean gain per iteration over the ``span`` iterations before it, for every
    iteration left there before ``max_iter`` (at most ``horizon`` of them, if given)."""
    it = driver.iteration if at is None else int(at)
    back = driver.history[max(it - span, 0)]["objective"]
    now = _score(driver, it)
    rate = max(now - float(back), 0.0) / max(min(span, it), 1)
    left = max(driver.max_iter - it, 0)
    return now + rate * (left if horizon is None else min(left, int(horizon)))


def _score(driver, at=None):
    """The objective (-inf if not finite) now, or after iteration ``at`` of the history."""
    v = driver.state["objective"] if at is None else driver.history[int(at)]["objective"]
    return float(v) if np.isfinite(v) else -np.inf
