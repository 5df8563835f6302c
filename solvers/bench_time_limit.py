"""How closely ``solve(time_limit=...)`` is kept: wall time of the whole call against the limit.

    python -m solvers.bench_time_limit [--quick] [--out solvers/results/bench_time_limit.csv]
                                       [--cases "default sca,20x100x400 sca"]

Cases: the default scenario (M = 3, K = 6, T = 90 s) with sca from the start portfolio,
nonconvex with IPOPT (its default derivatives, the slot-wise automatic ones; the analytic ones,
the slot-wise and the whole-expression automatic ones named explicitly) and with trust-constr, and hybrid; M = 5, K = 20,
N = 400, M = 10, K = 50, N = 400 and M = 20, K = 100, N = 400 (T = 200 s, users in a 2 km square,
seed 2027) with sca from the portfolio and from K-means + GA (at M = 20 the start's
construction and first schedule LP alone take longer than the limits). Each limit is below the case's unlimited run time, so every
case has to be cut short. The wall time is that of the whole ``uavcvx.solve`` call (after one
warm-up solve, so imports are not counted); ``over`` is wall / limit - 1. Every returned
solution is checked with ``uavcvx.check``.

Every row is appended to the CSV as it finishes; a rerun skips the rows already there.
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row
from uavcvx.scenario import default_scenario

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["case", "M", "K", "N", "method", "init", "nlp_solver", "ipopt_derivatives", "time_limit", "wall_s", "over",
          "status", "iterations", "objective", "feasible"]


def cases(quick):
    """``(name, scenario, solve keyword arguments, limits [s])``."""
    d = default_scenario()
    if quick:
        small = uavcvx.Scenario.random(4, 2, 20.0, rng=1)
        return [("small sca", small, {"method": "sca"}, [1.0]),
                ("small nonconvex ipopt", small, {"method": "nonconvex", "nlp_solver": "ipopt"}, [1.0])]
    mid = uavcvx.Scenario.random(20, 5, 200.0, rng=2027)
    big = uavcvx.Scenario.random(50, 10, 200.0, rng=2027)
    huge = uavcvx.Scenario.random(100, 20, 200.0, rng=2027)
    return [
        ("default sca", d, {"method": "sca"}, [2.0, 5.0]),
        ("default nonconvex ipopt", d, {"method": "nonconvex", "nlp_solver": "ipopt"}, [2.0, 5.0]),
        ("default nonconvex ipopt analytic", d, {"method": "nonconvex", "nlp_solver": "ipopt",
                                                 "ipopt_derivatives": "analytic"}, [2.0, 5.0]),
        ("default nonconvex ipopt ad", d, {"method": "nonconvex", "nlp_solver": "ipopt",
                                           "ipopt_derivatives": "ad"}, [2.0, 5.0]),
        ("default nonconvex ipopt ad-whole", d, {"method": "nonconvex", "nlp_solver": "ipopt",
                                                 "ipopt_derivatives": "ad-whole"}, [2.0, 5.0]),
        ("default nonconvex trust-constr", d, {"method": "nonconvex", "nlp_solver": "trust-constr"}, [5.0, 20.0]),
        ("default hybrid", d, {"method": "hybrid"}, [5.0, 10.0]),
        ("5x20x400 sca", mid, {"method": "sca"}, [10.0, 30.0]),
        ("5x20x400 sca kmeans", mid, {"method": "sca", "init": "kmeans"}, [10.0, 30.0]),
        ("10x50x400 sca kmeans", big, {"method": "sca", "init": "kmeans", "trajectory_bound": "soc"}, [30.0, 60.0]),
        ("10x50x400 sca", big, {"method": "sca", "trajectory_bound": "soc"}, [20.0, 60.0]),
        ("20x100x400 sca", huge, {"method": "sca", "trajectory_bound": "soc"}, [5.0, 20.0]),
        ("20x100x400 sca kmeans", huge, {"method": "sca", "init": "kmeans", "trajectory_bound": "soc"}, [5.0, 20.0]),
    ]


def run(quick=False, out=None, only=None):
    out = Path(out) if out else RESULTS / ("bench_time_limit_quick.csv" if quick else "bench_time_limit.csv")
    done = set()
    if out.exists():
        with out.open() as fh:
            done = {(r["case"], float(r["time_limit"])) for r in csv.DictReader(fh)}
    warm = uavcvx.Scenario.random(3, 1, 5.0, rng=0)
    uavcvx.solve(warm, "sca", max_iter=1)
    uavcvx.solve(warm, "nonconvex", max_iter=1)
    for name, sc, kw, limits in cases(quick):
        if only and name not in only:
            continue
        for lim in limits:
            if (name, lim) in done:
                continue
            t0 = time.perf_counter()
            sol = uavcvx.solve(sc, time_limit=lim, **kw)
            wall = time.perf_counter() - t0
            row = {"case": name, "M": sc.n_uavs, "K": sc.n_users, "N": sc.n_slots, "method": kw["method"],
                   "init": sol.options["init"], "nlp_solver": kw.get("nlp_solver", ""),
                   "ipopt_derivatives": sol.options["ipopt_derivatives"] if kw["method"] != "sca" else "",
                   "time_limit": lim,
                   "wall_s": round(wall, 3), "over": round(wall / lim - 1.0, 4), "status": sol.status,
                   "iterations": sol.iterations, "objective": round(float(sol.objective), 6),
                   "feasible": bool(uavcvx.check(sc, sol).ok)}
            append_row(out, FIELDS, row)
            print(f"{name:32s} limit {lim:5.1f} s  wall {wall:7.2f} s  over {100 * (wall / lim - 1):+6.1f} %  "
                  f"{sol.status:10s} {sol.iterations:3d} it  {sol.objective:.4f}  feasible {row['feasible']}",
                  flush=True)
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    over = np.array([float(r["over"]) for r in rows])
    if over.size:
        print(f"\n{len(rows)} runs: overrun median {100 * np.median(over):+.1f} %, worst {100 * over.max():+.1f} %; "
              f"within 10 %: {int(np.sum(over <= 0.10))}/{len(rows)}; "
              f"feasible: {sum(r['feasible'] == 'True' for r in rows)}/{len(rows)}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--cases", default=None, help="comma-separated case names to run (default: all)")
    args = ap.parse_args(argv)
    run(args.quick, args.out, args.cases.split(",") if args.cases else None)


if __name__ == "__main__":
    main()
