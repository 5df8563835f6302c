"""The two interference bounds of the SCA trajectory step, side by side: [23]'s ("exp",
exponential cones) and the tangent bound ("soc", second-order cones only).

    python -m solvers.bench_bound [--quick] [--layouts 20] [--uavs 2,3] [--periods 90] [--init kmeans]

Per (layout, M, T), in one process one after the other: sca from the same start with
``trajectory_bound="exp"`` and with ``"soc"`` (K = 6 users in a 2 km square, seed = layout
index, N = 2T, max-min rate, power control, max_iter 60). Rows are appended to
``results/bench_bound.csv`` as they finish, and a rerun skips the cases already there. The
report gives, per (M, T), the wins, ties (within 0.1 %) and losses of soc against exp, the median
and range of the objective ratio, and the median per-case time ratio and trajectory-block time
per call.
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
FIELDS = ["layout", "M", "T", "init", "bound", "objective", "time_s", "iterations", "trajectory_calls",
          "trajectory_s_per_call", "feasible"]
TIE = 1e-3


def _traj_time(sol):
    calls, tot = 0, 0.0
    for rec in sol.records[1:]:
        blk = rec.blocks.get("trajectory")
        if isinstance(blk, dict):
            for att in blk.get("attempts") or [blk]:
                calls += 1
                tot += att.get("build_time", 0.0) + att.get("solve_time", 0.0)
    return calls, tot / max(calls, 1)


def run(out, layouts, uavs, periods, init, max_iter):
    done = set()
    if out.exists():
        with out.open() as fh:
            done = {(int(r["layout"]), int(r["M"]), float(r["T"]), r["init"], r["bound"]) for r in csv.DictReader(fh)}
    for t in periods:
        for m in uavs:
            for lay in range(layouts):
                sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay)
                for bound in ("exp", "soc"):
                    if (lay, m, float(t), init, bound) in done:
                        continue
                    t0 = time.perf_counter()
                    sol = uavcvx.solve(sc, "sca", init=init, max_iter=max_iter, trajectory_bound=bound)
                    dt = time.perf_counter() - t0
                    calls, per = _traj_time(sol)
                    row = {"layout": lay, "M": m, "T": t, "init": init, "bound": bound, "objective": sol.objective,
                           "time_s": dt, "iterations": sol.iterations, "trajectory_calls": calls,
                           "trajectory_s_per_call": per, "feasible": uavcvx.check(sc, sol).ok}
                    append_row(out, FIELDS, row)
                    print(row, flush=True)


def report(out):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((int(r["M"]), float(r["T"]), r["init"]), {}).setdefault(int(r["layout"]), {})[r["bound"]] = r
    lines = ["| M | T [s] | start | layouts | soc higher / tie (0.1 %) / lower | soc / exp objective: median [min, max] | "
             "time ratio soc / exp: median [min, max] | trajectory s per call exp / soc (medians) | all feasible |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(by):
        pairs = [v for v in by[key].values() if "exp" in v and "soc" in v]
        if not pairs:
            continue
        ratio = np.array([float(v["soc"]["objective"]) / float(v["exp"]["objective"]) for v in pairs])
        tr = np.array([float(v["soc"]["time_s"]) / float(v["exp"]["time_s"]) for v in pairs])
        hi, lo = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
        pc = [np.median([float(v[b]["trajectory_s_per_call"]) for v in pairs]) for b in ("exp", "soc")]
        feas = all(v[b]["feasible"] == "True" for v in pairs for b in ("exp", "soc"))
        lines.append(f"| {key[0]} | {key[1]:g} | {key[2]} | {len(pairs)} | {hi} / {len(pairs) - hi - lo} / {lo} | "
                     f"{np.median(ratio):.4f} [{ratio.min():.4f}, {ratio.max():.4f}] | "
                     f"{np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}] | {pc[0]:.3f} / {pc[1]:.3f} | "
                     f"{'yes' if feas else 'NO'} |")
    text = "\n".join(lines)
    out.with_suffix(".md").write_text(text + "\n")
    print(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--uavs", default="2,3")
    ap.add_argument("--periods", default="90")
    ap.add_argument("--init", default="kmeans")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or RESULTS / ("bench_bound_quick.csv" if args.quick else "bench_bound.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        if args.quick:
            run(out, 2, [2], [20.0], args.init, 6)
        else:
            run(out, args.layouts, [int(v) for v in args.uavs.split(",")],
                [float(v) for v in args.periods.split(",")], args.init, 60)
    report(out)


if __name__ == "__main__":
    main()
