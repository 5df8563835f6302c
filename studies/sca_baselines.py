"""Max-min rate of static, circular and SCA (with / without power control) on random layouts.

    python -m studies.sca_baselines [--layouts 20] [--uavs 1,2,3] [--periods 60,90,210]
                                    [--backends clarabel,osqp] [--out studies/results/sca_baselines.csv]

One CSV row per case, appended as each case finishes; a rerun skips the cases already in the
file, so an interrupted sweep resumes where it stopped. Layouts: K = 6 users uniform in a 2 km
square (seed = layout index), MODEL.md defaults, N = 2T.
"""
from __future__ import annotations

import argparse
import csv
import os
import time

import numpy as np

import uavcvx

FIELDS = ["layout", "n_uavs", "period", "method", "backend", "power_control", "objective",
          "initial", "iterations", "time_s", "feasible", "faults"]


def cases(layouts, uavs, periods, backends):
    for m in uavs:
        for t in periods:
            for lay in range(layouts):
                yield lay, m, t, "static", "clarabel", True
                yield lay, m, t, "circular", "clarabel", True
                for be in backends:
                    yield lay, m, t, "sca", be, False
                    if m > 1:
                        yield lay, m, t, "sca", be, True


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--uavs", default="1,2,3")
    ap.add_argument("--periods", default="60,90,210")
    ap.add_argument("--backends", default="clarabel,osqp")
    ap.add_argument("--max-iter", type=int, default=60)
    ap.add_argument("--out", default="studies/results/sca_baselines.csv")
    args = ap.parse_args(argv)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    done = set()
    if os.path.exists(args.out):
        with open(args.out) as fh:
            for row in csv.DictReader(fh):
                done.add((int(row["layout"]), int(row["n_uavs"]), float(row["period"]), row["method"],
                          row["backend"], row["power_control"] == "True"))
    new = not os.path.exists(args.out)
    with open(args.out, "a", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        if new:
            w.writeheader()
        for lay, m, t, meth, be, pc in cases(args.layouts, [int(x) for x in args.uavs.split(",")],
                                              [float(x) for x in args.periods.split(",")],
                                              args.backends.split(",")):
            key = (lay, m, float(t), meth, be, pc)
            if key in done:
                continue
            sc = uavcvx.Scenario.random(6, m, t, rng=lay)
            t0 = time.perf_counter()
            sol = uavcvx.solve(sc, meth, "min", backend=be, power_control=pc, max_iter=args.max_iter)
            w.writerow({"layout": lay, "n_uavs": m, "period": t, "method": meth, "backend": be,
                        "power_control": pc, "objective": f"{sol.objective:.6f}",
                        "initial": f"{sol.initial_objective:.6f}", "iterations": sol.iterations,
                        "time_s": f"{time.perf_counter() - t0:.2f}",
                        "feasible": uavcvx.check(sc, sol).ok, "faults": len(sol.faults())})
            fh.flush()
            print(f"{key}: {sol.objective:.4f} ({sol.iterations} it, {time.perf_counter() - t0:.1f} s)",
                  flush=True)


def summarise(path="studies/results/sca_baselines.csv"):
    """Median / min / max objective, iterations and time per (M, T, method, backend, pc)."""
    rows = list(csv.DictReader(open(path)))
    groups = {}
    for r in rows:
        key = (r["n_uavs"], r["period"], r["method"], r["backend"], r["power_control"])
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in sorted(groups.items()):
        obj = np.array([float(r["objective"]) for r in rs])
        it = np.array([int(r["iterations"]) for r in rs])
        tm = np.array([float(r["time_s"]) for r in rs])
        feas = all(r["feasible"] == "True" for r in rs)
        out.append((*key, len(rs), np.median(obj), obj.min(), obj.max(), np.median(it), np.median(tm), feas))
    return out


if __name__ == "__main__":
    main()
