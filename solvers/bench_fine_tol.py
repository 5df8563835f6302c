"""A looser stopping tolerance for the fine run of a coarse-to-fine solve, replayed.

    python -m solvers.bench_fine_tol [--sizes 5x20x400] [--layouts 1,2,3] [--mults 1,2,3,4,8]
                                     [--out CSV] [--report-only]

With ``coarsen`` (the default from :data:`uavcvx.bcd.COARSEN_MIN_LINKS` links on) the fine
run's iterations cost about ``coarsen`` times the coarse run's, and they gain little each. Would
a looser ``tol`` for the fine run alone buy time at a small price? The fine run's iterates do
not depend on its stopping rule (the rule only says when to stop, unless it resets collapsed
trust regions), so one default solve per layout answers it for every tolerance: its fine history
is recorded, and the stopping rule of :meth:`uavcvx.bcd.BCDDriver.advance` (mean relative gain
per iteration over the last :data:`uavcvx.bcd.STOP_WINDOW` iterations below ``tol``) is replayed
on it with ``tol`` times each of ``--mults``. A replayed stop where the trust region had
collapsed (the real run would have reset it instead) is flagged.

Each layout (``Scenario.random(K, M, 200.0, rng=layout)``, sca's package defaults) is solved
once in this process, one after the other; one row per fine iteration is appended to the CSV
as each solve finishes, and a rerun skips the layouts already there. The report compares the
replayed objective and time with the full run's, and the objective with the "sca" rows (exp
bound, no coarsening) of ``results/bench_scale_defaults.csv`` where that file has the layout.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import time
from pathlib import Path

import uavcvx
from solvers._csv import append_row, done_keys
from uavcvx.bcd import STOP_WINDOW

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["M", "K", "N", "layout", "iteration", "objective", "time_s", "radius_q", "trust_region_reset",
          "stopped", "total_s", "coarse_s", "feasible"]
REFERENCE = RESULTS / "bench_scale_defaults.csv"


def _size(text):
    m, k, n = (int(v) for v in text.split("x"))
    return m, k, n


def run(sizes, layouts, out):
    done = done_keys(out, lambda r: (int(r["M"]), int(r["K"]), int(r["N"]), int(r["layout"])))
    for m, k, n in sizes:
        for lay in layouts:
            if (m, k, n, lay) in done:
                continue
            sc = uavcvx.Scenario.random(k, m, 200.0, rng=lay)
            if sc.n_slots != n:
                raise SystemExit(f"{m}x{k}x{n}: Scenario.random gives N = {sc.n_slots}, not {n}")
            t = time.perf_counter()
            sol = uavcvx.solve(sc)
            total = time.perf_counter() - t
            feasible = bool(uavcvx.check(sc, sol).ok)
            coarse = sol.options.get("coarse") or {}
            for rec in sol.history:
                append_row(out, FIELDS, {
                    "M": m, "K": k, "N": n, "layout": lay, "iteration": rec["iteration"],
                    "objective": rec["objective"], "time_s": rec.get("time"), "radius_q": rec.get("radius_q"),
                    "trust_region_reset": bool(rec.get("trust_region_reset")), "stopped": rec.get("stopped") or "",
                    "total_s": total, "coarse_s": coarse.get("time", ""), "feasible": feasible})
            print(f"{m}x{k}x{n} layout {lay}: {sol.objective:.5f} in {total:.1f} s "
                  f"({sol.iterations} fine iterations, coarse {coarse.get('time', float('nan')):.1f} s)", flush=True)


def replay_stop(objectives, tol, window=STOP_WINDOW):
    """The iteration at which the stopping rule fires on ``objectives`` (record 0: the start),
    or the last one when it never does."""
    for i in range(window, len(objectives)):
        before = objectives[i - window]
        if (objectives[i] - before) / max(abs(before), 1e-12) < tol * window:
            return i
    return len(objectives) - 1


def report(out, mults, tol=1e-4):
    runs = {}
    with out.open() as fh:
        for r in csv.DictReader(fh):
            runs.setdefault((r["M"], r["K"], r["N"], int(r["layout"])), []).append(r)
    ref = {}
    if REFERENCE.exists():
        with REFERENCE.open() as fh:
            ref = {(r["M"], r["K"], r["N"], int(r["rng"])): float(r["objective"])
                   for r in csv.DictReader(fh) if r["method"] == "sca" and r["objective"]}
    print(f"window {STOP_WINDOW}, base tol {tol:g}; {len(runs)} runs from {out}")
    print("| fine tol | runs | objective / full run, median [min, max] | objective / sca, median [min, max] "
          "| time / full run, median [min, max] | time [s], median [min, max] | under 60 s | flagged |")
    print("|---|---|---|---|---|---|---|---|")
    for mult in mults:
        obj_full, obj_sca, t_full, t_abs, flagged = [], [], [], [], 0
        for key, rows in sorted(runs.items()):
            rows.sort(key=lambda r: int(r["iteration"]))
            objs = [float(r["objective"]) for r in rows]
            i = replay_stop(objs, tol * mult)
            r0, last = rows[0], rows[-1]
            if float(rows[i]["radius_q"]) <= float(r0["radius_q"]) / 64 or any(
                    r["trust_region_reset"] == "True" for r in rows[:i + 1]):
                flagged += 1
            total = float(last["total_s"])
            t = float(rows[i]["time_s"]) + (total - float(last["time_s"]))
            obj_full.append(objs[i] / objs[-1])
            t_full.append(t / total)
            t_abs.append(t)
            if key in ref:
                obj_sca.append(objs[i] / ref[key])

        def cell(v, fmt):
            return f"{fmt % statistics.median(v)} [{fmt % min(v)}, {fmt % max(v)}]" if v else "-"

        print(f"| {mult:g} x {tol:g} | {len(obj_full)} | {cell(obj_full, '%.4f')} | {cell(obj_sca, '%.4f')} "
              f"| {cell(t_full, '%.2f')} | {cell(t_abs, '%.1f')} | {sum(v < 60 for v in t_abs)} / {len(t_abs)} "
              f"| {flagged} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="5x20x400", help="MxKxN,...")
    ap.add_argument("--layouts", default="1,2,3,4,5,6,7", help="seeds of Scenario.random, comma-separated")
    ap.add_argument("--mults", default="1,2,3,4,8", help="multiples of tol replayed for the fine run")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_fine_tol.csv")
    ap.add_argument("--report-only", action="store_true", help="replay --out's rows; solve nothing")
    args = ap.parse_args(argv)
    if not args.report_only:
        run([_size(s) for s in args.sizes.split(",")], [int(v) for v in args.layouts.split(",")], args.out)
    report(args.out, [float(v) for v in args.mults.split(",")])


if __name__ == "__main__":
    main()
