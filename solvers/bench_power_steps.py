"""SCA power steps per BCD iteration (``solve(power_steps=...)``): objective and time, side by side.

    python -m solvers.bench_power_steps [--quick] [--steps 1,3,6,default] [--layouts 20] [--uavs 2,3]
                                        [--periods 90] [--init portfolio,circle,kmeans] [--out CSV]

Layouts as in ``bench_portfolio`` and the studies (K = 6 users uniform in a 2 km square, seed =
layout index, N = 2T), max-min objective, Clarabel, power control, max_iter 60. For each case
every setting runs one after the other (so they share the machine's load), from each start of
``--init`` in turn (default: the start portfolio, the package's default start). Reported per
setting against ``power_steps = 1`` ([23]'s BCD, one power step): the median objective ratio
with its range, wins / losses / ties (ties within 0.05 %), and the median time ratio; and, where
the circle and kmeans single starts ran too, the portfolio against the better of them.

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

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["layout", "M", "T", "init", "power_steps", "objective", "time_s", "iterations", "power_solves",
          "status", "winner", "feasible"]
TIE = 5e-4


def run(steps, layouts, uavs, periods, init, out):
    done = set()
    if out.exists():
        with out.open() as fh:
            done = {(int(r["layout"]), int(r["M"]), float(r["T"]), r["init"], r["power_steps"])
                    for r in csv.DictReader(fh)}
    for t in periods:
        for m in uavs:
            for lay in range(layouts):
                sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay)
                for k in steps:
                    if (lay, m, float(t), init, k) in done:
                        continue
                    t0 = time.perf_counter()
                    sol = uavcvx.solve(sc, "sca", init=init, power_steps=None if k == "default" else int(k))
                    wall = time.perf_counter() - t0
                    solves = sum(1 + len(r["blocks"]["power"].get("repeats", []))
                                 for r in sol.history[1:] if "power" in (r.get("blocks") or {}))
                    race = sol.options.get("portfolio") or {}
                    row = {"layout": lay, "M": m, "T": t, "init": init, "power_steps": k,
                           "objective": round(float(sol.objective), 6), "time_s": round(wall, 3),
                           "iterations": sol.iterations, "power_solves": solves, "status": sol.status,
                           "winner": race.get("winner", ""), "feasible": bool(uavcvx.check(sc, sol).ok)}
                    append_row(out, FIELDS, row)
                    print(f"layout {lay:2d} M {m} T {t:5.0f}  steps {k:>7s}  {sol.objective:.4f}  {wall:6.1f} s  "
                          f"{sol.iterations:2d} it  {row['winner']}", flush=True)


def report(out, steps):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((r["layout"], r["M"], r["T"], r["init"]), {})[r["power_steps"]] = r
    base = "1"
    print(f"\nagainst power_steps = {base} (cases with both):")
    print("| power_steps | cases | median objective ratio [min, max] | wins / losses / ties | median time ratio "
          "[min, max] | median iterations | feasible |")
    print("|---|---|---|---|---|---|---|")
    for k in steps:
        pairs = [(c[base], c[k]) for c in by.values() if base in c and k in c]
        if not pairs:
            continue
        ratio = np.array([float(b["objective"]) / float(a["objective"]) for a, b in pairs])
        tr = np.array([float(b["time_s"]) / float(a["time_s"]) for a, b in pairs])
        wins, losses = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
        its = np.median([int(b["iterations"]) for _, b in pairs])
        feas = sum(b["feasible"] == "True" for _, b in pairs)
        print(f"| {k} | {len(pairs)} | {np.median(ratio):.4f} [{ratio.min():.4f}, {ratio.max():.4f}] | "
              f"{wins} / {losses} / {len(pairs) - wins - losses} | {np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}] "
              f"| {its:.0f} | {feas}/{len(pairs)} |")


def singles_report(out, steps, within=5e-3):
    """For each ``power_steps`` value of the portfolio: on how many cases it is within
    ``within`` of the better of the circle and kmeans single starts at their default (one
    power step) or above (issue 14's race target), its median gain over that better start, and
    its median time over the slower one."""
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((r["layout"], r["M"], r["T"]), {})[(r["init"], r["power_steps"])] = r
    print("\nthe portfolio against the better of the circle and kmeans single starts (one power step):")
    print("| power_steps | cases | within 0.5 % or above | median gain [min, max] | median time / slower single |")
    print("|---|---|---|---|---|")
    for k in steps:
        need = {("portfolio", k), ("circle", "1"), ("kmeans", "1")}
        cases = [c for c in by.values() if need <= set(c)]
        if not cases:
            continue
        ci, km, po = ("circle", "1"), ("kmeans", "1"), ("portfolio", k)
        best = np.array([max(float(c[ci]["objective"]), float(c[km]["objective"])) for c in cases])
        port = np.array([float(c[po]["objective"]) for c in cases])
        slow = np.array([max(float(c[ci]["time_s"]), float(c[km]["time_s"])) for c in cases])
        tp = np.array([float(c[po]["time_s"]) for c in cases])
        gain = port / best - 1
        print(f"| {k} | {len(cases)} | {int(np.sum(gain >= -within))} | {100 * np.median(gain):+.2f} % "
              f"[{100 * gain.min():+.2f}, {100 * gain.max():+.2f}] | {np.median(tp / slow):.2f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", default="1,3,6", help="power_steps values, comma-separated; 'default' "
                    "runs solve's default (with the portfolio: one step in the race, six after)")
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--uavs", default="2,3")
    ap.add_argument("--periods", default="90")
    ap.add_argument("--init", default="portfolio", help="starts, comma-separated (e.g. portfolio,circle,kmeans)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    steps = a.steps.split(",")  # integers, or "default" (power_steps=None)
    if a.quick:
        layouts, uavs, periods = 1, [2], [20.0]
    else:
        layouts, uavs, periods = a.layouts, [int(x) for x in a.uavs.split(",")], [float(x) for x in a.periods.split(",")]
    out = Path(a.out) if a.out else RESULTS / ("bench_power_steps_quick.csv" if a.quick else "bench_power_steps.csv")
    for init in a.init.split(","):
        run(steps, layouts, uavs, periods, init, out)
    report(out, steps)
    singles_report(out, steps)


if __name__ == "__main__":
    main()
