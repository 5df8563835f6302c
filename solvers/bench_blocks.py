"""Per-block benchmark: model build, CVXPY compile and solver time, and iterations, for each
block and backend over a grid of (M, K, N).

    python -m solvers.bench_blocks [--quick] [--out solvers/results/bench_blocks.csv]

For each size the state is taken after two SCA iterations from the circle initialisation (a
realistic expansion point), then each block is called ``--repeats`` times from that state. Per
call: ``build`` (our NumPy coefficients and CVXPY problem construction), ``compile`` (CVXPY's
canonicalisation inside ``solve``: wall time of the backend call minus the solver's own time),
``solver`` (the time the backend reports) and the solver iterations. ``outside`` is
(build + compile) / total, the share of a call spent outside the solver. Writes a CSV and a
PNG beside it.
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import uavcvx
from uavcvx.blocks.nonconvex import NonconvexPowerBlock, NonconvexTrajectoryBlock
from uavcvx.blocks.power import QPPowerBlock, SCAPowerBlock
from uavcvx.blocks.scheduling import ScheduleBlock
from uavcvx.blocks.trajectory import QPTrajectoryBlock, SCATrajectoryBlock
from solvers._csv import record_run

RESULTS = Path(__file__).resolve().parent / "results"
GRID = [(2, 6, 100), (3, 6, 240), (3, 10, 400), (5, 20, 400)]
QUICK_GRID = [(2, 4, 30)]
FIELDS = ["M", "K", "N", "block", "backend", "call", "build_s", "compile_s", "solver_s", "total_s",
          "outside", "iterations", "status"]


def _state(sc):
    sol = uavcvx.solve(sc, "sca", max_iter=2)
    return sol.trajectory, sol.power, sol.schedule


def _blocks(sc, include_nonconvex):
    out = [("schedule", "highs", None), ("trajectory", "clarabel", SCATrajectoryBlock(sc, "min")),
           ("power", "clarabel", SCAPowerBlock(sc, "min")), ("trajectory", "osqp", QPTrajectoryBlock(sc, "min", qp_solver="osqp")),
           ("power", "osqp", QPPowerBlock(sc, "min"))]
    if include_nonconvex:
        out += [("trajectory", "trust-constr", NonconvexTrajectoryBlock(sc, "min")),
                ("power", "trust-constr", NonconvexPowerBlock(sc, "min"))]
    return out


def run(grid, repeats, nonconvex_max_n, out):
    rows = []
    for (m, k, n) in grid:
        sc = uavcvx.Scenario.random(k, m, n / 2.0, rng=0)
        q, p, a = _state(sc)
        sched = ScheduleBlock(sc, "min")
        for name, backend, blk in _blocks(sc, n <= nonconvex_max_n):
            for call in range(repeats):
                t0 = time.perf_counter()
                if name == "schedule":
                    _, res = sched.solve(q, p)
                else:
                    radius = 0.2 * sc.user_radius if name == "trajectory" else 0.5
                    _, res = blk.solve(q, p, a, radius, backend=backend)
                total = time.perf_counter() - t0
                wall = res.extras.get("wall_time", res.solve_time) if res.extras else res.solve_time
                compile_s = max(wall - res.solve_time, 0.0)
                build = max(total - wall, 0.0)
                rows.append({"M": m, "K": k, "N": n, "block": name, "backend": backend, "call": call,
                             "build_s": build, "compile_s": compile_s, "solver_s": res.solve_time,
                             "total_s": total, "outside": (build + compile_s) / total if total > 0 else 0.0,
                             "iterations": res.iterations, "status": res.status})
                r = rows[-1]
                print(f"M={m} K={k} N={n} {name:10s} {backend:12s} call {call}: total {total:7.3f} s "
                      f"(build {build:.3f}, compile {compile_s:.3f}, solver {res.solve_time:.3f}; "
                      f"outside {100 * r['outside']:.0f}%) it {res.iterations} {res.status}", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({f: (f"{v:.6g}" if isinstance(v, float) else v) for f, v in r.items()})
    record_run(out, appended=len(rows), fresh=True)
    plot(rows, out.with_suffix(".png"))
    return rows


def plot(rows, path):
    from matplotlib.figure import Figure

    later = [r for r in rows if r["call"] > 0]
    keys = sorted({(r["M"], r["K"], r["N"]) for r in later})
    combos = sorted({(r["block"], r["backend"]) for r in later})
    fig = Figure(figsize=(max(7, 1.6 * len(combos)), 3.2 * len(keys)), dpi=90)
    axes = fig.subplots(len(keys), 1, squeeze=False)
    for ax, key in zip(axes[:, 0], keys):
        x = np.arange(len(combos))
        parts = {p: [] for p in ("build_s", "compile_s", "solver_s")}
        for c in combos:
            sel = [r for r in later if (r["M"], r["K"], r["N"]) == key and (r["block"], r["backend"]) == c]
            for p_ in parts:
                parts[p_].append(np.median([r[p_] for r in sel]) if sel else np.nan)
        bottom = np.zeros(len(combos))
        for p_, col in zip(parts, ("tab:orange", "tab:red", "tab:blue")):
            vals = np.nan_to_num(np.array(parts[p_]))
            ax.bar(x, vals, bottom=bottom, color=col, label=p_[:-2])
            bottom += vals
        ax.set_xticks(x, [f"{b}\n{be}" for b, be in combos], fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel("seconds per call")
        ax.set_title(f"M={key[0]} K={key[1]} N={key[2]} (median of repeat calls)", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--nonconvex-max-n", type=int, default=240,
                    help="run the trust-constr blocks only up to this N (they take minutes beyond)")
    ap.add_argument("--sizes", default=None, help="grid sizes to run, e.g. 2x6x100,3x6x240 (default: all)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or RESULTS / ("bench_blocks_quick.csv" if args.quick else "bench_blocks.csv")
    grid = QUICK_GRID if args.quick else GRID
    if args.sizes:
        wanted = {tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")}
        grid = [g for g in grid if g in wanted]
    run(grid, 2 if args.quick else args.repeats, args.nonconvex_max_n, out)
    print(f"wrote {out} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
