"""The SCA trajectory block's two ways to pose its program, side by side on the same expansion
point: assembled directly as a Clarabel cone program without CVXPY (``direct``, the default)
and the CVXPY model rebuilt at every call with constant data (``cvxpy``, the reference).

    python -m solvers.bench_models [--quick] [--sizes 2x6x40,3x10x400] [--modes cvxpy,direct]
                                   [--repeats 3] [--mem-limit-gb 12]

(``results/bench_dpp*.csv`` are from this benchmark's earlier form, which also measured a CVXPY
model built once with parameters, "dpp", and called the CVXPY rebuild "constant"; the dpp mode
was dropped because it never paid: see ``solvers/README.md``.)

Each (size, mode) runs in a fresh process, so the peak memory is that run's own. The state is
the circle initialisation at full power with its schedule optimised (nothing else runs before
the block, so the peak is the block's); the block is then called ``--repeats`` times from that
same state, with a 100 m trust radius. Per run: the first call's time, the mean time of the
later calls, the peak resident memory, the lower-bound objective of the step (the two modes
must agree) and how many direct calls fell back to CVXPY. A run that exceeds
``--mem-limit-gb`` of address space is recorded as out of memory instead of taking the machine
down. Writes ``results/bench_models.csv``.
"""
from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
SIZES = [(2, 6, 100), (3, 6, 240), (3, 10, 400), (5, 20, 400)]
QUICK_SIZES = [(2, 4, 16)]
FIELDS = ["M", "K", "N", "mode", "first_call_s", "later_call_s", "peak_rss_mb", "objective", "direct_failed",
          "raw_status", "status"]


def _run(spec):
    """One (size, mode) run, in its own process."""
    limit = int(spec["mem_limit_gb"] * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    row = {k: spec[k] for k in ("M", "K", "N", "mode")}
    try:
        import numpy as np

        import uavcvx
        from uavcvx.blocks.trajectory import SCATrajectoryBlock

        from uavcvx.init import initial_trajectory

        sc = uavcvx.Scenario.random(spec["K"], spec["M"], spec["N"] / 2.0, rng=0)
        q0 = initial_trajectory(sc, "circle")
        p0 = np.full((sc.n_uavs, sc.n_slots), sc.p_max)
        a0, _ = uavcvx.optimize_schedule(sc, q0, p0, "min")
        blk = SCATrajectoryBlock(sc, "min", model=spec["mode"])
        times, objs, failed = [], [], 0
        for _ in range(spec["repeats"]):
            t0 = time.perf_counter()
            q, res = blk.solve(q0, p0, a0, 100.0)
            times.append(time.perf_counter() - t0)
            if q is None:
                raise RuntimeError(f"block failed: {res.status}")
            objs.append(res.objective)
            failed += "direct_status" in res.extras  # the direct program failed, CVXPY solved it
            row["raw_status"] = res.extras.get("raw_status", "")
        row.update(first_call_s=times[0], later_call_s=float(np.mean(times[1:])) if len(times) > 1 else float("nan"),
                   objective=objs[-1], direct_failed=failed, status="ok")
    except MemoryError:
        row.update(status="out of memory")
    except Exception as exc:  # recorded, so one failing size does not lose the others
        row.update(status=f"{type(exc).__name__}: {exc}"[:200])
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def main(argv=None):
    from solvers._csv import record_run  # here: the runs' fresh processes need not import it
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None, help="MxKxN,... (default: the built-in list)")
    ap.add_argument("--modes", default="cvxpy,direct")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mem-limit-gb", type=float, default=12.0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.repeats < 2:
        ap.error("--repeats must be at least 2 (the first call is reported apart)")
    modes = args.modes.split(",")
    if not modes or not set(modes) <= {"cvxpy", "direct"} or "cvxpy" not in modes:
        ap.error("--modes: cvxpy, or cvxpy,direct")
    sizes = ([tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")] if args.sizes
             else QUICK_SIZES if args.quick else SIZES)
    out = args.out or RESULTS / ("bench_models_quick.csv" if args.quick else "bench_models.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS, lineterminator="\n")
        w.writeheader()
        for m, k, n in sizes:
            for mode in modes:
                spec = {"M": m, "K": k, "N": n, "mode": mode, "repeats": args.repeats,
                        "mem_limit_gb": args.mem_limit_gb}
                with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
                    r = pool.submit(_run, spec).result()
                rows.append(r)
                w.writerow({f: (f"{r[f]:.6g}" if isinstance(r.get(f), float) else r.get(f, "")) for f in FIELDS})
                fh.flush()
                record_run(out, fresh=True)
                print(f"M={m} K={k} N={n} {mode:8s}: first {r.get('first_call_s', float('nan')):7.2f} s, "
                      f"later {r.get('later_call_s', float('nan')):6.2f} s, peak {r['peak_rss_mb']:7.0f} MB, "
                      f"objective {r.get('objective', float('nan')):.8f}, direct failed {r.get('direct_failed', '')}, "
                      f"{r['status']}", flush=True)
            done = {r["mode"]: r for r in rows if (r["M"], r["K"], r["N"]) == (m, k, n) and r["status"] == "ok"}
            c = done.get("cvxpy")
            for mode, d in done.items():
                if c is None or mode == "cvxpy":
                    continue
                print(f"  {mode} / cvxpy: first call {d['first_call_s'] / c['first_call_s']:.2f}x, later calls "
                      f"{d['later_call_s'] / c['later_call_s']:.2f}x, peak memory {d['peak_rss_mb'] / c['peak_rss_mb']:.2f}x, "
                      f"objective difference {abs(d['objective'] - c['objective']) / abs(c['objective']):.1e} relative")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
