"""The order in which the race's finalists share the threads, replayed on the race grid.

    python -m solvers.bench_race_order [--scale 0.03] [--threads 2] [--cases N]

Every case of ``results/bench_race_joint.csv`` (20 layouts x M in {2, 3} x T in {60, 90,
210} s, each portfolio member's single-start history with the time after every iteration) is
raced twice through :func:`uavcvx.portfolio.race` in ``--threads`` threads, each member's
iterations replayed as sleeps of ``--scale`` times their recorded time (so the members run in
parallel without a lock between them, as if every core were free): once as the package races
(``uavcvx.portfolio._prune``: the finalists one iteration at a time, rounds overlapping), once
with the finalists' pruning in barrier rounds (every finalist runs its ``rung`` iterations,
all wait for the last, then the round is decided: the race before ``7f44731``). The halving
before is the same code in both. Printed: per M and over all cases, the median [min, max] of
the per-case makespan ratio (package / barrier), the cases faster, the cases above 1.05, and
the cases whose winner and answer agree (they must, every one).
"""
from __future__ import annotations

import argparse
import csv
import statistics
import time
from collections import defaultdict
from concurrent.futures import wait
from pathlib import Path

from solvers.bench_portfolio import Replayed
from uavcvx import portfolio

GRID = Path(__file__).resolve().parent / "results" / "bench_race_joint.csv"


class Slept(Replayed):
    """A replayed member whose iterations take ``scale`` times their recorded time."""

    def __init__(self, objectives, times, max_iter, scale):
        super().__init__(objectives, times, max_iter)
        self.scale = scale

    def advance(self, n=None):
        todo = self.last - self.iteration if n is None else min(int(n), self.last - self.iteration)
        for _ in range(max(todo, 0)):
            time.sleep(max(self.times[self.iteration + 1] - self.times[self.iteration], 0.0) * self.scale)
            self.iteration += 1


def barrier_prune(drivers, alive, members, rung, horizon, pool, workers, halt):
    """The finalists' pruning in barrier rounds (the reference; same signature and decisions
    as :func:`uavcvx.portfolio._prune`)."""
    score, projection = portfolio._score, portfolio._projection
    while len(alive) > 1 and not halt():
        jobs = [i for i in alive if drivers[i].stopped is None]
        if pool is None or len(jobs) < 2:
            for i in jobs:
                drivers[i].advance(rung)
        else:
            wait([pool.submit(drivers[i].advance, rung) for i in jobs])
        lead = max(alive, key=lambda i: (score(drivers[i]), -i))
        keep = [i for i in alive if i == lead or (drivers[i].stopped is None
                                                  and projection(drivers[i], rung, horizon) >= score(drivers[lead]))]
        for i in alive:
            if i not in keep:
                members[i]["left_at"] = "pruned"
                members[i]["final"] = float(drivers[i].state["objective"])
        alive = keep
        if all(drivers[i].stopped is not None for i in keep):
            break
    return alive


def _cases(limit=None):
    by = defaultdict(dict)
    with open(GRID, newline="") as f:
        for r in csv.DictReader(f):
            by[(int(r["n_uavs"]), float(r["period"]), int(r["layout"]))][r["init"]] = r
    keys = sorted(k for k, v in by.items() if all(n in v for n in portfolio.PORTFOLIO))
    return [(k, by[k]) for k in keys[:limit]]


def _race(rows, scale, threads, prune):
    names = list(portfolio.PORTFOLIO)
    ds = [Slept([float(v) for v in rows[n]["history"].split(";")],
                [float(v) for v in rows[n]["history_time"].split(";")], int(rows[n]["max_iter"]), scale)
          for n in names]
    own = portfolio._prune
    portfolio._prune = prune or own
    try:
        t = time.perf_counter()
        w, rec = portfolio.race(ds, names, threads=threads)
        return (time.perf_counter() - t) / scale, rec["winner"], ds[w].state["objective"]
    finally:
        portfolio._prune = own


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1].strip())
    ap.add_argument("--scale", type=float, default=0.03, help="sleep this fraction of each recorded iteration time")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", type=int, default=None, help="only the first N cases (by M, T, layout)")
    args = ap.parse_args(argv)
    ratios, agree = defaultdict(list), 0
    cases = _cases(args.cases)
    for (m, period, layout), rows in cases:
        ours = _race(rows, args.scale, args.threads, None)
        ref = _race(rows, args.scale, args.threads, barrier_prune)
        ratios[m].append(ours[0] / ref[0])
        agree += ours[1:] == ref[1:]
        print(f"M {m} T {period:5.0f} layout {layout:2d}: {ours[0]:6.2f} s against {ref[0]:6.2f} s in barrier rounds, "
              f"winner {ours[1]}{'' if ours[1:] == ref[1:] else ' (DIFFERS: ' + ref[1] + ')'}", flush=True)
    every = [r for m in sorted(ratios) for r in ratios[m]]
    print("\n| M | cases | makespan / barrier rounds, median [min, max] | faster | above 1.05 |")
    print("|---|---|---|---|---|")
    for label, rs in [*((str(m), ratios[m]) for m in sorted(ratios)), ("all", every)]:
        print(f"| {label} | {len(rs)} | {statistics.median(rs):.3f} [{min(rs):.2f}, {max(rs):.2f}] | "
              f"{sum(r < 1 for r in rs)} | {sum(r > 1.05 for r in rs)} |")
    print(f"\nwinner and answer equal on {agree} of {len(cases)} cases")
    return 0 if agree == len(cases) else 1


if __name__ == "__main__":
    raise SystemExit(main())
