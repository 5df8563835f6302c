"""The LoS trajectory QP (:class:`uavcvx.blocks.trajectory.QPTrajectoryBlock`) under Clarabel
against OSQP, in whole sca solves.

    python -m solvers.bench_los_qp [--quick] [--layouts 2] [--out solvers/results/bench_los_qp.csv]
    python -m solvers.bench_los_qp --report-only [--out CSV]

Under a probabilistic LoS channel [23]'s trajectory bound does not hold, and sca's trajectory
step is the linearised QP of ``QPTrajectoryBlock``. Cases: ``Scenario.random(6, M, T,
rng=layout, channel=C)`` for (M, T) in {(2, 60 s), (3, 90 s)}, every named LoS environment of
:data:`uavcvx.CHANNELS` (suburban, urban, dense-urban, high-rise), at the fixed default altitude and with the altitude a variable in
[30, 400] m. Each case is solved twice by ``uavcvx.solve(sc)`` (the default sca, the start
portfolio), once with the QP's default solver (Clarabel) and once with the block built with
``qp_solver="osqp"`` (the solver before; this script swaps the class ``uavcvx.bcd`` builds for
that run only), in turns (the order reversed on odd layouts). Per solve: wall time,
objective, iterations, the QP calls and their solver iterations, feasibility. A row is appended
as it finishes and a rerun skips the rows already there (one warm-up solve first, so that no
row pays the imports); ``--report-only`` prints the table.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import time
from pathlib import Path

import uavcvx
from solvers._csv import append_row, done_keys
from uavcvx import bcd
from uavcvx.blocks.trajectory import QPTrajectoryBlock

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["M", "K", "T", "channel", "altitude", "layout", "qp_solver", "time_s", "objective", "iterations",
          "qp_calls", "qp_solver_iterations", "status", "feasible"]
GEOMETRIES = [(2, 60.0), (3, 90.0)]
QUICK_GEOMETRIES = [(2, 10.0)]
ALTITUDES = {"fixed": None, "30-400": (30.0, 400.0)}
SOLVERS = ("clarabel", "osqp")
TIE = 5e-4


def _los_channels():
    """The named LoS environments (not free space, nor the generic family's own entry)."""
    return [name for name in uavcvx.CHANNELS if name not in ("free-space", "probabilistic-los")]


def run_one(sc, qp_solver):
    """One default sca solve with the LoS trajectory QP on ``qp_solver``; a row's measurements."""
    built = bcd.QPTrajectoryBlock
    bcd.QPTrajectoryBlock = lambda *args, **kw: QPTrajectoryBlock(*args, **{**kw, "qp_solver": qp_solver})
    try:
        t0 = time.perf_counter()
        sol = uavcvx.solve(sc)
        wall = time.perf_counter() - t0
    finally:
        bcd.QPTrajectoryBlock = built
    calls = its = 0
    for rec in sol.history:
        blk = (rec.get("blocks") or {}).get("trajectory")
        for att in (blk or {}).get("attempts", []):
            if att.get("backend") == qp_solver:
                calls += 1
                its += max(int(att.get("iterations") or 0), 0)
    return {"time_s": round(wall, 3), "objective": sol.objective, "iterations": sol.iterations,
            "qp_calls": calls, "qp_solver_iterations": its, "status": str(sol.status),
            "feasible": uavcvx.check(sc, sol).ok}


def run(out, layouts, quick):
    geos = QUICK_GEOMETRIES if quick else GEOMETRIES
    chans = _los_channels()[:1] if quick else _los_channels()
    uavcvx.solve(uavcvx.Scenario.random(3, 2, 4.0, rng=0, channel="suburban"), max_iter=1)  # warm-up: imports
    done = done_keys(out, lambda r: (r["M"], r["T"], r["channel"], r["altitude"], r["layout"], r["qp_solver"]))
    for m, period in geos:
        for chan in chans:
            for alt_name, alt in ALTITUDES.items():
                for layout in range(layouts):
                    kw = {"channel": chan} if alt is None else {"channel": chan, "altitude": alt}
                    sc = uavcvx.Scenario.random(6, m, period, rng=layout, **kw)
                    order = SOLVERS if layout % 2 == 0 else SOLVERS[::-1]
                    for qp in order:
                        key = (str(m), str(period), chan, alt_name, str(layout), qp)  # as the CSV holds them
                        if key in done:
                            continue
                        row = {"M": m, "K": 6, "T": period, "channel": chan, "altitude": alt_name,
                               "layout": layout, "qp_solver": qp, **run_one(sc, qp)}
                        append_row(out, FIELDS, row)
                        print(f"M={m} T={period:g} {chan} {alt_name} layout {layout} {qp}: "
                              f"{row['objective']:.5f} in {row['time_s']:.1f} s, {row['qp_calls']} QP calls, "
                              f"{row['qp_solver_iterations']} solver iterations, feasible {row['feasible']}", flush=True)


def report(out):
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((r["M"], r["T"], r["channel"], r["altitude"], r["layout"]), {})[r["qp_solver"]] = r
    pairs = [v for v in by.values() if all(s in v for s in SOLVERS)]
    print(f"{len(pairs)} cases with both solvers ({out})")
    print("| channel | altitude | cases | objective clarabel / osqp, median [min, max] | higher / lower / tied (0.05 %) "
          "| time clarabel / osqp, median [min, max] | median time clarabel / osqp [s] | solver iterations per QP call, clarabel / osqp (median) | all feasible |")
    print("|---|---|---|---|---|---|---|---|---|")
    groups = {}
    for v in pairs:
        groups.setdefault((v["clarabel"]["channel"], v["clarabel"]["altitude"]), []).append(v)
    groups[("all", "")] = pairs
    for (chan, alt), vs in groups.items():
        ratio = [float(v["clarabel"]["objective"]) / float(v["osqp"]["objective"]) for v in vs]
        times = [float(v["clarabel"]["time_s"]) / float(v["osqp"]["time_s"]) for v in vs]
        hi = sum(r > 1 + TIE for r in ratio)
        lo = sum(r < 1 - TIE for r in ratio)
        per_call = {s: statistics.median([int(v[s]["qp_solver_iterations"]) / max(int(v[s]["qp_calls"]), 1) for v in vs])
                    for s in SOLVERS}
        feas = all(v[s]["feasible"] == "True" for v in vs for s in SOLVERS)
        print(f"| {chan} | {alt} | {len(vs)} | {statistics.median(ratio):.4f} [{min(ratio):.4f}, {max(ratio):.4f}] "
              f"| {hi} / {lo} / {len(vs) - hi - lo} | {statistics.median(times):.2f} [{min(times):.2f}, {max(times):.2f}] "
              f"| {statistics.median(float(v['clarabel']['time_s']) for v in vs):.1f} / "
              f"{statistics.median(float(v['osqp']['time_s']) for v in vs):.1f} "
              f"| {per_call['clarabel']:.0f} / {per_call['osqp']:.0f} | {'yes' if feas else 'no'} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--layouts", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    out = args.out or RESULTS / ("bench_los_qp_quick.csv" if args.quick else "bench_los_qp.csv")
    if not args.report_only:
        run(out, 1 if args.quick else args.layouts, args.quick)
    report(out)


if __name__ == "__main__":
    main()
