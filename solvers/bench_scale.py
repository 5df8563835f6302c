"""Scale: sca on large networks, and the time per BCD iteration against M, K and N.

    python -m solvers.bench_scale [--quick] [--parts targets,slopes] [--init kmeans]
                                  [--bounds exp,soc] [--coarsen 1,2] [--sizes 5x20x400]
                                  [--layouts 2027,1,2] [--out solvers/results/bench_scale.csv]
                                  [--report-only]
                                  [--timeout 3600]

``targets``: sca (and ``static`` for reference) on M = 5, K = 20, N = 400; M = 10, K = 50,
N = 400; M = 10, K = 100, N = 400 (T = 200 s, users in a 2 km square, seed 2027, or each seed of
``--layouts``: column ``rng``). Each solve runs in its own process, so ``peak_mb`` is that
process's peak resident memory.

``--bounds exp,soc`` runs the sca targets with each trajectory bound (``trajectory_bound``;
method "sca-soc" in the CSV; "sca" is "exp"), one after the other, ``default`` with the
package's defaults (method "sca (default)": ``coarsen=4`` from M K N = 40 000 links on, the
soc bound from 200 000; ``uavcvx.bcd.scale_defaults``); ``--coarsen 1,2`` each but the default with each
coarsening factor (``solve(coarsen=)``; method "sca coarsen 2" in the CSV, its coarse run's time
and iterations in ``coarse_s`` and ``coarse_iterations``; ``init_s`` then includes the coarse run).

``slopes``: three one-factor sweeps around M = 3, K = 10, N = 200 (N in 100-800, K in 5-40,
M in 1-8), sca from the given start for 4 iterations, on each of ``--layouts``; the time per
iteration is the BCD loop's time (history) divided by the iterations. Fits log-log slopes to
the median over the layouts at each size and draws them (the PNG beside the CSV; none when the
CSV has no slope rows). The report also splits each block's time per BCD iteration into its
solver's iterations (``blocks_iterations``: Clarabel's interior-point iterations, HiGHS's
simplex iterations) and the time per solver iteration, with a slope for each, so that a
superlinear slope can be traced to the solver's iteration count or to its cost per iteration.

Every row is appended to the CSV as it finishes; a rerun skips the rows already there.
"""
from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from solvers._csv import append_row

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["part", "M", "K", "N", "method", "init", "max_iter", "objective", "static_objective",
          "time_s", "init_s", "iterations", "s_per_iteration", "peak_mb", "feasible", "blocks_s", "error",
          "coarse_s", "coarse_iterations", "rng", "blocks_iterations"]
TARGETS = [(5, 20, 400), (10, 50, 400), (10, 100, 400)]
QUICK_TARGETS = [(2, 6, 40)]
BASE = (3, 10, 200)
SWEEPS = {"N": [100, 200, 400, 800], "K": [5, 10, 20, 40], "M": [1, 2, 4, 8]}
QUICK_SWEEPS = {"N": [20, 40], "K": [3, 6], "M": [1, 2]}
LAYOUT = 2027  # the seed of Scenario.random's layout unless --layouts names others

_CHILD = r"""
import json, resource, sys, time
from collections import defaultdict
import uavcvx
m, k, n, method, init, max_iter, rng = json.loads(sys.argv[1])
sc = uavcvx.Scenario.random(k, m, n / 2.0, rng=rng)
kw = {}
if method == "sca (default)":  # the package's defaults (by size: uavcvx.bcd.scale_defaults)
    method = "sca"
elif method != "static":  # "sca", "sca-soc", "sca coarsen 2": each option named, 1 and exp if not
    method, _, factor = method.partition(" coarsen ")
    method, _, bound = method.partition("-")
    kw = {"trajectory_bound": bound or "exp", "coarsen": int(factor or 1)}
t = time.perf_counter()
sol = uavcvx.solve(sc, method, init=init, max_iter=max_iter, **kw)
dt = time.perf_counter() - t
blocks, solver_iterations = defaultdict(float), defaultdict(int)
for h in sol.history[1:]:
    for b, r in (h.get("blocks") or {}).items():
        for a in r.get("attempts", [r]) + r.get("repeats", []):  # a power step's repeats too
            blocks[b] += a.get("build_time", 0.0) + a.get("solve_time", 0.0)
            solver_iterations[b] += int(a.get("iterations") or 0)
loop = sol.history[-1]["time"] - sol.history[0]["time"]
print(json.dumps({"objective": sol.objective, "time_s": dt, "init_s": sol.history[0]["time"],
                  "iterations": sol.iterations,
                  "s_per_iteration": loop / max(sol.iterations, 1),
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "feasible": bool(uavcvx.check(sc, sol).ok),
                  "blocks_s": {b: round(v, 4) for b, v in blocks.items()},
                  "blocks_iterations": dict(solver_iterations),
                  **({"coarse_s": sol.options["coarse"].get("time"), "coarse_iterations": sol.options["coarse"].get("iterations")}
                     if "coarse" in sol.options else {})}))
"""


def _run(m, k, n, method, init, max_iter, timeout=3600.0, rng=LAYOUT):
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps([m, k, n, method, init, max_iter, rng])],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"stopped unfinished after the {timeout:.0f} s timeout"}
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["exit %d" % proc.returncode])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _done(path):
    if not path.exists():
        return set()
    with path.open() as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames != FIELDS:
            raise SystemExit(f"{path} has the columns of another version of this benchmark; "
                             "give a new --out")
        return {(r["part"], int(r["M"]), int(r["K"]), int(r["N"]), r["method"], r["init"], int(r["max_iter"]),
                 int(r["rng"])) for r in reader}


def _append(path, row):
    append_row(path, FIELDS, row)


def _case(path, part, m, k, n, method, init, max_iter, extra=None, timeout=3600.0, rng=LAYOUT):
    key = (part, m, k, n, method, init, max_iter, rng)
    if key in _done(path):
        return
    res = _run(m, k, n, method, init, max_iter, timeout, rng)
    row = {"part": part, "M": m, "K": k, "N": n, "method": method, "init": init, "max_iter": max_iter, "rng": rng,
           **{f: res.get(f, "") for f in FIELDS if f in res}, **(extra or {})}
    for f in ("blocks_s", "blocks_iterations"):
        if isinstance(row.get(f), dict):
            row[f] = json.dumps(row[f])
    row["error"] = res.get("error", "")
    _append(path, row)
    print({k_: row[k_] for k_ in ("part", "M", "K", "N", "method", "init") if k_ in row},
          {f: res.get(f) for f in ("objective", "time_s", "iterations", "s_per_iteration", "peak_mb",
                                   "feasible", "error") if f in res}, flush=True)


def run(parts, quick, init, out, bounds=("exp",), targets=None, timeout=3600.0, coarsens=(1,), layouts=(LAYOUT,)):
    targets = targets or (QUICK_TARGETS if quick else TARGETS)
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    if "targets" in parts:
        for rng in layouts:
            for (m, k, n) in targets:
                _case(out, "targets", m, k, n, "static", "static", 60, timeout=timeout, rng=rng)
                for b in bounds:
                    for f in coarsens if b != "default" else (1,):
                        label = {"exp": "sca", "default": "sca (default)"}.get(b, f"sca-{b}") + (
                            "" if f == 1 else f" coarsen {f}")
                        _case(out, "targets", m, k, n, label, init, 60, timeout=timeout, rng=rng)
    if "slopes" in parts:
        for rng in layouts:
            for var, values in sweeps.items():
                for v in values:
                    m, k, n = BASE if not quick else (2, 4, 40)
                    m, k, n = {"M": (v, k, n), "K": (m, v, n), "N": (m, k, v)}[var]
                    _case(out, f"slope_{var}", m, k, n, "sca", init, 4, rng=rng)


def _ratios(rows, base="sca", tie=5e-4):
    """Print, per size and method, its objective and time over ``base``'s on the same layout:
    median [min, max], and the layouts where it is higher / lower by more than ``tie``."""
    by = {}
    for r in rows:
        if r["objective"] and r["time_s"]:
            by[(r["M"], r["K"], r["N"], r.get("rng", LAYOUT), r["method"])] = r
    out = {}
    for (m, k, n, rng, meth), r in by.items():
        b = by.get((m, k, n, rng, base))
        if b is None or meth in (base, "static"):
            continue
        out.setdefault((m, k, n, meth), []).append(
            (float(r["objective"]) / float(b["objective"]), float(r["time_s"]) / float(b["time_s"])))
    if not out:
        return
    print(f"\n| M | K | N | method | layouts | objective / {base}, median [min, max] | higher / lower "
          f"| time / {base}, median [min, max] |")
    print("|---|---|---|---|---|---|---|---|")
    for (m, k, n, meth), v in sorted(out.items()):
        o, t = np.array(v).T
        print(f"| {m} | {k} | {n} | {meth} | {len(v)} | {np.median(o):.4f} [{o.min():.4f}, {o.max():.4f}] "
              f"| {int((o > 1 + tie).sum())} / {int((o < 1 - tie).sum())} "
              f"| {np.median(t):.2f} [{t.min():.2f}, {t.max():.2f}] |")


def report(out):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    print("\n| layout | M | K | N | method | init | objective | time [s] | iterations | s / iteration | peak [MB] | feasible |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["part"] == "targets":
            print(f"| {r.get('rng', LAYOUT)} | {r['M']} | {r['K']} | {r['N']} | {r['method']} | {r['init']} "
                  f"| {float(r['objective'] or 'nan'):.4f} "
                  f"| {float(r['time_s'] or 'nan'):.1f} | {r['iterations']} | {float(r['s_per_iteration'] or 'nan'):.2f} "
                  f"| {float(r['peak_mb'] or 'nan'):.0f} | {r['feasible']} {r['error']} |")
    _ratios([r for r in rows if r["part"] == "targets"])
    slopes = {}
    if not any(r["part"].startswith("slope_") for r in rows):
        return None  # targets only: no figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, var in zip(axes, ("N", "K", "M")):
        x, y = _slope_points(rows, var, lambda r: float(r["s_per_iteration"]) if r["s_per_iteration"] else None)
        if len(x) < 2:
            continue
        slope, icpt = np.polyfit(np.log(x), np.log(y), 1)
        slopes[var] = slope
        ax.loglog(x, y, "o-")
        ax.loglog(x, np.exp(icpt) * x**slope, "k--", lw=1, label=f"slope {slope:.2f}")
        ax.set_xticks(x, [f"{v:g}" for v in x])  # the sizes measured; no crowded minor labels
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(var)
        ax.set_ylabel("s per BCD iteration")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    plt.close(fig)
    n_layouts = len({r.get("rng", LAYOUT) for r in rows if r["part"].startswith("slope_")})
    print("\n| sweep | points | layouts | fitted slope (log median time per iteration / log size) |")
    print("|---|---|---|---|")
    for var, s in slopes.items():
        print(f"| {var} | {len(_slope_points(rows, var, lambda r: 1.0)[0])} | {n_layouts} | {s:.2f} |")
    _slope_causes(rows)
    return out.with_suffix(".png")


def _slope_points(rows, var, value):
    """The sizes of sweep ``var`` and, at each, the median of ``value(row)`` over its layouts
    (rows where it is None left out): two arrays, by size."""
    at = {}
    for r in rows:
        if r["part"] == f"slope_{var}" and not r["error"]:
            v = value(r)
            if v is not None and np.isfinite(v):
                at.setdefault(float(r[var]), []).append(v)
    x = np.array(sorted(at))
    return x, np.array([np.median(at[v]) for v in x])


def _slope_causes(rows):
    """Per sweep and block: the fitted slopes of the block's time per BCD iteration, of its
    solver iterations per BCD iteration, and of its time per solver iteration. With one layout
    the first is the sum of the other two; with several, each is fitted to its own medians, so
    the sum holds about. From rows with ``blocks_iterations`` only."""
    rows = [r for r in rows if r.get("blocks_iterations")]
    if not rows:
        return
    print("\n| sweep | block | time per BCD iteration: slope | solver iterations per BCD iteration: slope "
          "| time per solver iteration: slope | at the smallest / largest size: solver iterations per BCD "
          "iteration, ms per solver iteration |")
    print("|---|---|---|---|---|---|")
    for var in ("N", "K", "M"):
        for blk in ("schedule", "trajectory", "power"):
            def per(r, what):
                t = json.loads(r["blocks_s"] or "{}").get(blk)
                k = json.loads(r["blocks_iterations"]).get(blk)
                its = max(int(r["iterations"] or 0), 1)
                if not t or not k:
                    return None
                return {"time": t / its, "iterations": k / its, "per": t / k}[what]
            pts = {w: _slope_points(rows, var, lambda r, w=w: per(r, w)) for w in ("time", "iterations", "per")}
            if any(len(x) < 2 for x, _ in pts.values()):
                continue  # the block does not run at two sizes (no power block at M = 1)
            fit = {w: np.polyfit(np.log(x), np.log(y), 1)[0] for w, (x, y) in pts.items()}
            (x, k), (_, t) = pts["iterations"], pts["per"]
            print(f"| {var} | {blk} | {fit['time']:.2f} | {fit['iterations']:.2f} | {fit['per']:.2f} "
                  f"| {var} = {x[0]:g}: {k[0]:.0f}, {1e3 * t[0]:.2f} ms; {var} = {x[-1]:g}: {k[-1]:.0f}, "
                  f"{1e3 * t[-1]:.2f} ms |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", default="targets,slopes")
    ap.add_argument("--init", default="kmeans", help="sca's start (default kmeans; 'portfolio' is the package default)")
    ap.add_argument("--bounds", default="exp",
                    help="trajectory bounds of the sca target runs, e.g. exp,soc (method 'sca-soc' in the CSV); "
                         "'default': the package's defaults (method 'sca (default)')")
    ap.add_argument("--coarsen", default="1", help="coarsening factors of the sca targets, comma-separated (1: off)")
    ap.add_argument("--sizes", default=None, help="target sizes MxKxN,... (default: the three targets)")
    ap.add_argument("--layouts", default=str(LAYOUT),
                    help=f"seeds of Scenario.random's layouts for the targets, comma-separated (default {LAYOUT})")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--report-only", action="store_true", help="print the tables of --out's rows; run nothing")
    ap.add_argument("--timeout", type=float, default=3600.0,
                    help="seconds one solve's process may run before it is stopped and recorded unfinished")
    args = ap.parse_args(argv)
    sizes = [tuple(int(v) for v in s_.split("x")) for s_ in args.sizes.split(",")] if args.sizes else None
    out = args.out or RESULTS / ("bench_scale_quick.csv" if args.quick else "bench_scale.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        run(args.parts.split(","), args.quick, args.init, out, tuple(args.bounds.split(",")), sizes, args.timeout,
            tuple(int(x) for x in args.coarsen.split(",")), tuple(int(x) for x in args.layouts.split(",")))
    fig = report(out)
    written = ([] if args.report_only else [str(out)]) + ([str(fig)] if fig else [])
    if written:
        print("wrote " + ", ".join(written))


if __name__ == "__main__":
    main()
