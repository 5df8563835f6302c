"""The max-min schedule LP two ways, side by side: one LP for HiGHS (``maxmin_lp``) and column
generation over per-slot matchings (``maxmin_colgen``).

    python -m solvers.bench_schedule [--quick] [--sizes 3x6x180,5x20x400,10x50x400,10x100x400]
                                     [--layouts 1] [--out CSV]

Per size ``MxKxN`` (users uniform in a 2 km square, seed = layout, T = N / 2 s) and layout, in one
process one after the other: the rates at the K-means + GA start at full power, solved cold
by each; then the rates after a move of every trajectory point by N(0, (20 m)^2) per
coordinate (a stand-in for one BCD step), solved warm by each (the LP from the first solve's
optimal basis, column generation from its matchings). Reported per row: time, the max-min
rate, the relative difference of the two optima, rounds or simplex/IPM iterations, and the
nonzero links of each schedule (the terms the next trajectory step models).

Every row is appended to the CSV as it finishes; a rerun skips the rows already there.
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row, done_keys
from uavcvx.blocks.scheduling import maxmin_colgen, maxmin_lp
from uavcvx.init import initial_trajectory

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["M", "K", "N", "layout", "phase", "solver", "time_s", "objective", "status", "iterations",
          "nonzero_links"]


def _value(a, r):
    return float((np.einsum("mkn,mkn->k", a, r) / r.shape[2]).min())


def run(sizes, layouts, out):
    done = done_keys(out, lambda r: (int(r["M"]), int(r["K"]), int(r["N"]), int(r["layout"])))
    for m, k, n in sizes:
        for lay in range(layouts):
            if (m, k, n, lay) in done:
                continue
            sc = uavcvx.Scenario.random(k, m, n / 2.0, side=2000.0, rng=lay)
            q = initial_trajectory(sc, "kmeans", np.random.default_rng(lay))
            p = np.full((m, sc.n_slots), sc.p_max)
            moved = q + np.random.default_rng(100 + lay).normal(scale=20.0, size=q.shape)
            rates = {"cold": uavcvx.channel.rates(sc, q, p), "warm": uavcvx.channel.rates(sc, moved, p)}
            ones = np.ones(k)
            warm = {}
            for phase in ("cold", "warm"):
                r = rates[phase]
                for solver in ("highs-lp", "colgen"):
                    t0 = time.perf_counter()
                    if solver == "highs-lp":
                        a, info = maxmin_lp(r, ones, basis=warm.get(solver))
                        its = info["iterations"]
                    else:
                        a, info = maxmin_colgen(r, ones, pool=warm.get(solver))
                        its = info["iterations"]
                    dt = time.perf_counter() - t0
                    if phase == "cold":
                        warm[solver] = info.get("basis") if solver == "highs-lp" else info.get("pool")
                    row = {"M": m, "K": k, "N": n, "layout": lay, "phase": phase, "solver": solver,
                           "time_s": round(dt, 4), "objective": _value(a, r) if a is not None else float("nan"),
                           "status": str(info["status"]), "iterations": its,
                           "nonzero_links": int(np.sum(a > 1e-9)) if a is not None else -1}
                    append_row(out, FIELDS, row)
                    print(f"{m}x{k}x{n} layout {lay} {phase} {solver:9s} {dt:8.2f} s  {row['objective']:.9f}  "
                          f"{row['status']}  {its} it  {row['nonzero_links']} links", flush=True)


def report(out):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((int(r["M"]), int(r["K"]), int(r["N"]), r["phase"]), {}).setdefault(int(r["layout"]), {})[r["solver"]] = r
    print("| M | K | N | phase | layouts | LP time [s] | colgen time [s] | LP / colgen | max relative difference of the optima "
          "| LP iterations | colgen rounds | nonzero links LP / colgen |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key in sorted(by, key=lambda x: (x[0] * x[1] * x[2], x[3])):
        pairs = [v for v in by[key].values() if "highs-lp" in v and "colgen" in v]
        if not pairs:
            continue
        tl = np.median([float(v["highs-lp"]["time_s"]) for v in pairs])
        tc = np.median([float(v["colgen"]["time_s"]) for v in pairs])
        diff = max(abs(float(v["colgen"]["objective"]) / float(v["highs-lp"]["objective"]) - 1) for v in pairs)
        il = np.median([int(v["highs-lp"]["iterations"]) for v in pairs])
        ic = np.median([int(v["colgen"]["iterations"]) for v in pairs])
        nl = np.median([int(v["highs-lp"]["nonzero_links"]) for v in pairs])
        nc = np.median([int(v["colgen"]["nonzero_links"]) for v in pairs])
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {len(pairs)} | {tl:.3f} | {tc:.3f} | {tl / tc:.1f} | "
              f"{diff:.1e} | {il:.0f} | {ic:.0f} | {nl:.0f} / {nc:.0f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default="3x6x180,5x20x400,10x50x400,10x100x400")
    ap.add_argument("--layouts", type=int, default=1)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out else RESULTS / ("bench_schedule_quick.csv" if a.quick else "bench_schedule.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    sizes = [(2, 4, 40)] if a.quick else [tuple(int(v) for v in s.split("x")) for s in a.sizes.split(",")]
    run(sizes, 1 if a.quick else a.layouts, out)
    report(out)


if __name__ == "__main__":
    main()
