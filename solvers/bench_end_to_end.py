"""End-to-end benchmark: wall time, iterations, objective and peak memory of sca, hybrid and
nonconvex over a grid of (M, K, N); the speed-up over the naive reference (solvers/naive.py,
the SCA blocks rebuilt from scalar CVXPY expressions at every iteration), measured side by side
in one run; and the growth of the time per BCD iteration with N and with K.

    python -m solvers.bench_end_to_end [--quick] [--parts grid,naive,scaling]
                                       [--out solvers/results/bench_end_to_end.csv]

Every run happens in a fresh worker process, so ``peak_rss_mb`` (the process's maximum resident
memory) belongs to that run alone. The naive comparison runs both implementations through the
same BCD driver for the same number of iterations (``--naive-iters``) from the same start, so
their paths coincide and the ratio is pure modelling overhead. Writes one CSV (column ``part``
tells grid, naive and scaling rows apart) and a PNG beside it.
"""
from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

GRID = [  # (M, K, N, methods)
    (2, 6, 100, ("sca", "hybrid", "nonconvex")),
    (3, 6, 240, ("sca", "hybrid")),  # nonconvex: see the per-block benchmark (minutes per run here)
    (3, 10, 400, ("sca", "hybrid")),
    (5, 20, 400, ("sca",)),
]
NAIVE = [(3, 6, 240), (2, 6, 180)]
SCALING_N = [100, 200, 400, 700, 1000]
SCALING_K = [4, 8, 16, 32]
FIELDS = ["part", "M", "K", "N", "method", "implementation", "max_iter", "iterations", "objective",
          "wall_s", "time_per_iter_s", "later_iter_s", "peak_rss_mb", "feasible", "fallback_steps"]


def _later_iteration_time(history):
    """Mean wall time of the BCD iterations after the first."""
    t = [h["iteration_time"] for h in history[2:] if "iteration_time" in h]
    return float(np.mean(t)) if t else float("nan")


def _run(spec):
    """One benchmark run (in its own process)."""
    import uavcvx
    from uavcvx.bcd import BCDDriver, _fallback_factory
    from uavcvx.blocks.power import SCAPowerBlock
    from uavcvx.blocks.trajectory import SCATrajectoryBlock
    from uavcvx.init import initial_trajectory

    m, k, n = spec["M"], spec["K"], spec["N"]
    sc = uavcvx.Scenario.random(k, m, n / 2.0, rng=spec.get("seed", 0))
    t0 = time.perf_counter()
    if spec["implementation"] == "package" and spec["part"] != "naive":
        sol = uavcvx.solve(sc, spec["method"], max_iter=spec["max_iter"], tol=spec.get("tol", 1e-4),
                           time_limit=spec.get("time_limit"))
        hist, obj, ok = sol.history, sol.objective, uavcvx.check(sc, sol).ok
    else:  # the naive comparison: both implementations through the same driver
        if spec["implementation"] == "naive":
            from solvers.naive import NaivePowerBlock, NaiveTrajectoryBlock

            tb, pb = NaiveTrajectoryBlock(sc, "min"), NaivePowerBlock(sc, "min")
        else:
            tb, pb = SCATrajectoryBlock(sc, "min"), SCAPowerBlock(sc, "min")
        q0 = initial_trajectory(sc, "circle", np.random.default_rng(0))
        p0 = np.full((m, sc.n_slots), sc.p_max)
        drv = BCDDriver(sc, "min", tb, pb, "clarabel", fallback=_fallback_factory(sc, "min", "sca", "clarabel"),
                        tol=0.0, max_iter=spec["max_iter"])
        q, p, a, hist = drv.run(q0, p0)
        obj = hist[-1]["objective"]
        ok = uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
    wall = time.perf_counter() - t0
    iters = max(len(hist) - 1, 0)
    fb = sum(1 for h in hist for b in (h.get("blocks") or {}).values() if isinstance(b, dict) and b.get("fallback_used"))
    return dict(spec, iterations=iters, objective=obj, wall_s=wall,
                time_per_iter_s=wall / max(iters, 1), later_iter_s=_later_iteration_time(hist),
                peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, feasible=ok,
                fallback_steps=fb)


def specs(parts, quick, naive_iters, scaling_iters, sizes=None):
    out = []
    if "grid" in parts:
        grid = [(2, 4, 30, ("sca", "hybrid", "nonconvex"))] if quick else GRID
        if sizes:
            grid = [g for g in grid if g[:3] in sizes]
        for m, k, n, methods in grid:
            for meth in methods:
                out.append({"part": "grid", "M": m, "K": k, "N": n, "method": meth, "implementation": "package",
                            "max_iter": 3 if quick else (40 if meth != "nonconvex" else 15),
                            "time_limit": None if meth != "nonconvex" else 900.0})
    if "naive" in parts:
        for m, k, n in ([(2, 4, 30)] if quick else NAIVE):
            for impl in ("package", "naive"):
                out.append({"part": "naive", "M": m, "K": k, "N": n, "method": "sca", "implementation": impl,
                            "max_iter": 2 if quick else naive_iters})
    if "scaling" in parts:
        for n in ([30, 60] if quick else SCALING_N):
            out.append({"part": "scaling_N", "M": 2, "K": 6, "N": n, "method": "sca", "implementation": "package",
                        "max_iter": scaling_iters, "tol": 0.0})
        for k in ([3, 6] if quick else SCALING_K):
            out.append({"part": "scaling_K", "M": 2, "K": k, "N": 30 if quick else 200, "method": "sca",
                        "implementation": "package", "max_iter": scaling_iters, "tol": 0.0})
    return out


def plot(rows, path):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 4.2), dpi=90)
    ax = fig.subplots(1, 3)
    grid = [r for r in rows if r["part"] == "grid"]
    labels = sorted({(r["M"], r["K"], r["N"]) for r in grid})
    for j, meth in enumerate(("sca", "hybrid", "nonconvex")):
        vals = [next((r["wall_s"] for r in grid if (r["M"], r["K"], r["N"]) == lab and r["method"] == meth), np.nan)
                for lab in labels]
        ax[0].bar(np.arange(len(labels)) + 0.27 * j, vals, 0.27, label=meth)
    ax[0].set_xticks(np.arange(len(labels)) + 0.27, [f"M{m} K{k}\nN{n}" for m, k, n in labels], fontsize=7)
    ax[0].set_yscale("log")
    ax[0].set_ylabel("wall time [s]")
    ax[0].legend(fontsize=7)
    ax[0].set_title("end to end")
    nv = [r for r in rows if r["part"] == "naive"]
    labs = sorted({(r["M"], r["K"], r["N"]) for r in nv})
    for j, impl in enumerate(("package", "naive")):
        vals = [next((r["time_per_iter_s"] for r in nv if (r["M"], r["K"], r["N"]) == lab and r["implementation"] == impl),
                     np.nan) for lab in labs]
        ax[1].bar(np.arange(len(labs)) + 0.4 * j, vals, 0.4, label=impl)
    ax[1].set_xticks(np.arange(len(labs)) + 0.2, [f"M{m} K{k} N{n}" for m, k, n in labs], fontsize=7)
    ax[1].set_ylabel("seconds per BCD iteration")
    ax[1].set_title("package vs naive rebuild (sca)")
    ax[1].legend(fontsize=7)
    for part, key, col in (("scaling_N", "N", "tab:blue"), ("scaling_K", "K", "tab:red")):
        sel = sorted((r for r in rows if r["part"] == part), key=lambda r: r[key])
        if sel:
            x = np.array([r[key] for r in sel], dtype=float)
            y = np.array([r["later_iter_s"] for r in sel], dtype=float)
            ax[2].loglog(x / x[0], y / y[0], "o-", color=col, label=f"vs {key} (from {int(x[0])})")
    ax[2].loglog([1, 10], [1, 10], "k--", lw=1, label="linear")
    ax[2].set_xlabel("size / smallest size")
    ax[2].set_ylabel("time per iteration / smallest")
    ax[2].legend(fontsize=7)
    ax[2].set_title("scaling (sca, M = 2)")
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None):
    from solvers._csv import record_run  # here: the runs' fresh processes need not import it
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", default="grid,naive,scaling")
    ap.add_argument("--naive-iters", type=int, default=5)
    ap.add_argument("--scaling-iters", type=int, default=4)
    ap.add_argument("--sizes", default=None, help="grid sizes to run, e.g. 3x10x400,5x20x400 (default: all)")
    ap.add_argument("--append", action="store_true", help="add the rows to an existing CSV (plot from all)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or RESULTS / ("bench_end_to_end_quick.csv" if args.quick else "bench_end_to_end.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    sizes = {tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")} if args.sizes else None
    rows = []
    if args.append and out.exists():
        with open(out, newline="") as fh:
            for r in csv.DictReader(fh):
                rows.append({k: (r[k] if k in ("part", "method", "implementation") else
                                 r[k] == "True" if k == "feasible" else
                                 int(float(r[k])) if k in ("M", "K", "N", "max_iter", "iterations", "fallback_steps")
                                 else float(r[k])) for k in r})
    with open(out, "a" if args.append else "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS, extrasaction="ignore", lineterminator="\n")
        if not (args.append and rows):
            w.writeheader()
        for spec in specs(args.parts.split(","), args.quick, args.naive_iters, args.scaling_iters, sizes):
            with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:  # fresh process per run
                r = pool.submit(_run, spec).result()
            rows.append(r)
            w.writerow({f: (f"{v:.6g}" if isinstance(v, float) else v) for f, v in r.items() if f in FIELDS})
            fh.flush()
            record_run(out, fresh=not args.append)
            print(f"{r['part']:9s} M={r['M']} K={r['K']} N={r['N']} {r['method']:9s} {r['implementation']:7s}: "
                  f"{r['wall_s']:8.1f} s, {r['iterations']} it ({r['time_per_iter_s']:.2f} s/it, later "
                  f"{r['later_iter_s']:.2f}), obj {r['objective']:.5f}, peak {r['peak_rss_mb']:.0f} MB, "
                  f"feasible {r['feasible']}", flush=True)
    for m, k, n in sorted({(r["M"], r["K"], r["N"]) for r in rows if r["part"] == "naive"}):
        pk = next(r for r in rows if r["part"] == "naive" and (r["M"], r["K"], r["N"]) == (m, k, n)
                  and r["implementation"] == "package")
        nv = next(r for r in rows if r["part"] == "naive" and (r["M"], r["K"], r["N"]) == (m, k, n)
                  and r["implementation"] == "naive")
        print(f"naive / package at M={m} K={k} N={n}: time {nv['wall_s'] / pk['wall_s']:.1f}x, "
              f"objective difference {100 * abs(nv['objective'] - pk['objective']) / abs(pk['objective']):.3f}%")
    plot(rows, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
