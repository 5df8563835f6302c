"""The non-convex polish under each channel: how many IPOPT iterations it takes, what it costs,
what it gains.

    python -m solvers.bench_polish_channels [--quick] [--layouts 3]
                                            [--channels free-space,suburban,...]
                                            [--out solvers/results/bench_polish_channels.csv]
    python -m solvers.bench_polish_channels --report-only [--out CSV]
    python -m solvers.bench_polish_channels --pair BEFORE.csv AFTER.csv
    python -m solvers.bench_polish_channels --slopes 2.5e-4,5e-4,1e-3,2e-3,4e-3 [--layouts 4]
                                            [--out solvers/results/bench_polish_slopes.csv]

Cases: ``Scenario.random(6, M, T, side=S, rng=layout, channel=C)`` for two geometries (M = 3,
T = 20 s, N = 40 in a 500 m square; M = 2, T = 60 s, N = 120 in a 1 km square), every channel
of :data:`uavcvx.CHANNELS`' environments, at the fixed default altitude and with the altitude a
variable in [60, 200] m. Variants, each solved with the package's defaults otherwise:

- ``hybrid``: the default hybrid (the start portfolio, then the full polish with IPOPT);
- ``hybrid (no full polish)``: ``full_polish=False``, so the polish is the joint
  trajectory-power NLP at the BCD's schedule (the hybrid's polish with trust-constr too);
- ``nonconvex``: the seed's method (IPOPT blocks from the K-means + GA tour, then the full polish).

Per solve: wall time, objective, the objective where the BCD stopped (before any polish), the
IPOPT iterations in the polish and in the BCD's own NLP blocks, and how many IPOPT calls ended at
their iteration cap (``[ipopt]``'s 300 in the blocks, ``[ipopt_full]``'s 3000 in the full
polish). Each solve runs in this process, one after the other; a row is appended as it finishes
and a rerun skips the rows already there. ``--report-only`` prints the table per channel;
``--pair`` compares two such CSVs (two checkouts' runs) case by case: per channel and variant,
the ratio of the exact objectives and of the times, wins and losses at 0.05 %, and the capped
IPOPT calls of each.

``--slopes`` probes :data:`uavcvx.channels.SMOOTH_MIN_SLOPE`, the peak slope from which the
NLPs take the smoothed gain: for each slope ``dP/dtheta`` at 90 degrees [1/deg], a custom
probabilistic-LoS environment with the high-rise one's ``b`` and losses and the ``a`` that gives
that slope, ``nonconvex`` (the most NLP-bound method) on the first geometry at the fixed altitude,
once on the exact gain (the threshold set to infinity) and once on the smoothed one (set to 0).
Its report: per slope, the capped IPOPT calls and times of both and the smoothed run's exact
objective against the exact run's.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import time
from pathlib import Path

import uavcvx
from solvers._csv import append_row, done_keys

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["geometry", "M", "K", "N", "channel", "altitude", "layout", "variant", "time_s", "objective",
          "bcd_objective", "polish_rounds", "polish_ipopt_iterations", "polish_capped", "bcd_ipopt_iterations",
          "bcd_capped", "status", "feasible"]
#: name -> (M, T [s], side [m])
GEOMETRIES = {"3x6x40": (3, 20.0, 500.0), "2x6x120": (2, 60.0, 1000.0)}
QUICK_GEOMETRIES = {"2x4x16": (2, 8.0, 400.0)}
ALTITUDES = {"fixed": None, "60-200": (60.0, 200.0)}
#: name -> solve keyword arguments
VARIANTS = {"hybrid": {"method": "hybrid"},
            "hybrid (no full polish)": {"method": "hybrid", "full_polish": False},
            "nonconvex": {"method": "nonconvex"}}


def _ipopt_calls(record):
    """The IPOPT results of one history record: each block result whose backend is IPOPT, the
    polish's attempts one by one."""
    out = []
    for res in (record.get("blocks") or {}).values():
        if not isinstance(res, dict):
            continue
        for r in res.get("attempts", [res]):
            if r.get("backend") == "ipopt":
                out.append(r)
    return out


def summarise(sol):
    """The polish and BCD figures of one solution (``FIELDS``' solver columns)."""
    bcd = [h for h in sol.history if h.get("phase") != "polish"]
    pol = [h for h in sol.history if h.get("phase") == "polish"]

    def its(records):
        calls = [c for h in records for c in _ipopt_calls(h)]
        return (sum(max(int(c.get("iterations", 0)), 0) for c in calls),
                sum(1 for c in calls if c.get("status") == "iteration_limit"))

    pi, pc = its(pol)
    bi, bc = its(bcd)
    return {"bcd_objective": bcd[-1]["objective"] if bcd else float("nan"), "polish_rounds": len(pol),
            "polish_ipopt_iterations": pi, "polish_capped": pc, "bcd_ipopt_iterations": bi, "bcd_capped": bc}


def cases(quick, layouts, channels):
    geos = QUICK_GEOMETRIES if quick else GEOMETRIES
    for geo, (m, period, side) in geos.items():
        for ch in channels:
            for alt_name, alt in ALTITUDES.items():
                for layout in range(layouts):
                    kw = {"channel": ch} if alt is None else {"channel": ch, "altitude": list(alt)}
                    sc = uavcvx.Scenario.random(6 if not quick else 4, m, period, side=side, rng=layout, **kw)
                    yield {"geometry": geo, "M": m, "K": sc.n_users, "N": sc.n_slots, "channel": ch,
                           "altitude": alt_name, "layout": layout}, sc


def run(out, quick, layouts, channels, variants):
    key = lambda r: (r["geometry"], r["channel"], r["altitude"], str(r["layout"]), r["variant"])  # noqa: E731
    done = done_keys(out, key)
    for base, sc in cases(quick, layouts, channels):
        for name in variants:
            row = {**base, "variant": name}
            if key({k: str(v) for k, v in row.items()}) in done:
                continue
            opts = dict(VARIANTS[name])
            method = opts.pop("method")
            t0 = time.perf_counter()
            sol = uavcvx.solve(sc, method, "min", **opts)
            row.update(time_s=round(time.perf_counter() - t0, 3), objective=sol.objective,
                       status=str(sol.status), feasible=uavcvx.check(sc, sol).ok, **summarise(sol))
            append_row(out, FIELDS, row)
            print(f"{row['geometry']} {row['channel']:>11} {row['altitude']:>6} layout {row['layout']} "
                  f"{name:<24} {row['time_s']:7.1f} s  {row['objective']:.5f} (BCD {row['bcd_objective']:.5f})  "
                  f"polish {row['polish_ipopt_iterations']} IPOPT its, {row['polish_capped']} capped", flush=True)


def report(out):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    print("| channel | variant | solves | median time [s] | max time [s] | polish gain over the BCD, median "
          "[min, max] | median polish IPOPT iterations | capped IPOPT calls (polish / BCD) | all feasible |")
    print("|---|---|---|---|---|---|---|---|---|")
    chans = list(dict.fromkeys(r["channel"] for r in rows))
    for ch in chans:
        for name in VARIANTS:
            sel = [r for r in rows if r["channel"] == ch and r["variant"] == name]
            if not sel:
                continue
            t = [float(r["time_s"]) for r in sel]
            g = [float(r["objective"]) / float(r["bcd_objective"]) - 1 for r in sel]
            it = [int(r["polish_ipopt_iterations"]) for r in sel]
            pc = sum(int(r["polish_capped"]) for r in sel)
            bc = sum(int(r["bcd_capped"]) for r in sel)
            feas = all(r["feasible"] == "True" for r in sel)
            print(f"| {ch} | {name} | {len(sel)} | {statistics.median(t):.1f} | {max(t):.1f} | "
                  f"{100 * statistics.median(g):+.2f} % [{100 * min(g):+.2f}, {100 * max(g):+.2f}] | "
                  f"{statistics.median(it):.0f} | {pc} / {bc} | {'yes' if feas else 'no'} |")


#: The custom environments of ``--slopes``: the high-rise ``b`` and losses; ``a`` from the slope.
SLOPE_ENV = {"b": 0.08, "eta_los_db": 2.3, "eta_nlos_db": 34.0}
SLOPE_FIELDS = ["slope", "a", "layout", "mode", "time_s", "objective", "capped", "ipopt_iterations", "feasible"]


def slope_environment(slope):
    """The ``channel`` dict of a probabilistic-LoS environment whose peak slope is ``slope`` [1/deg]."""
    from scipy.optimize import brentq

    from uavcvx.channels import ProbabilisticLoS

    env = dict(SLOPE_ENV)
    a = brentq(lambda a: ProbabilisticLoS(a, **env).peak_slope() - slope, 0.5, 35.0, xtol=1e-10)  # rising on it
    return {"name": "probabilistic-los", "a": a, **env}


def run_slopes(out, slopes, layouts):
    from uavcvx import channels

    m, period, side = GEOMETRIES["3x6x40"]
    key = lambda r: (str(float(r["slope"])), str(r["layout"]), r["mode"])  # noqa: E731
    done = done_keys(out, key)
    saved = channels.SMOOTH_MIN_SLOPE
    try:
        for slope in slopes:
            env = slope_environment(slope)
            for layout in range(layouts):
                sc = uavcvx.Scenario.random(6, m, period, side=side, rng=layout, channel=env)
                for mode, threshold in (("exact", float("inf")), ("smoothed", 0.0)):
                    row = {"slope": slope, "a": round(env["a"], 6), "layout": layout, "mode": mode}
                    if key({k: str(v) for k, v in row.items()}) in done:
                        continue
                    channels.SMOOTH_MIN_SLOPE = threshold
                    t0 = time.perf_counter()
                    sol = uavcvx.solve(sc, "nonconvex", "min")
                    fig = summarise(sol)
                    row.update(time_s=round(time.perf_counter() - t0, 3), objective=sol.objective,
                               capped=fig["bcd_capped"] + fig["polish_capped"],
                               ipopt_iterations=fig["bcd_ipopt_iterations"] + fig["polish_ipopt_iterations"],
                               feasible=uavcvx.check(sc, sol).ok)
                    append_row(out, SLOPE_FIELDS, row)
                    print(f"slope {slope:g} (a {env['a']:.3f}) layout {layout} {mode:<8} {row['time_s']:6.1f} s "
                          f"{row['objective']:.6f}, {row['capped']} capped IPOPT calls", flush=True)
    finally:
        channels.SMOOTH_MIN_SLOPE = saved


def report_slopes(out):
    rows = _read(out)
    print("| slope dP/dtheta [1/deg] | a | layouts | capped IPOPT calls, exact / smoothed | layouts with a cap "
          "(exact) | median time exact / smoothed [s] | smoothed / exact objective, median [min, max] "
          "| higher / lower / tied | all feasible |")
    print("|---|---|---|---|---|---|---|---|---|")
    for slope in dict.fromkeys(r["slope"] for r in rows):
        by = {(r["layout"], r["mode"]): r for r in rows if r["slope"] == slope}
        lays = [lay for lay, mode in by if mode == "exact" and (lay, "smoothed") in by]
        ex, sm = [by[(lay, "exact")] for lay in lays], [by[(lay, "smoothed")] for lay in lays]
        ratio = sorted(float(b["objective"]) / float(a["objective"]) for a, b in zip(ex, sm))
        up, down = sum(x > 1 + TIE for x in ratio), sum(x < 1 - TIE for x in ratio)
        feas = all(r["feasible"] == "True" for r in ex + sm)
        print(f"| {float(slope):.1e} | {float(ex[0]['a']):.2f} | {len(lays)} | {sum(int(r['capped']) for r in ex)} / "
              f"{sum(int(r['capped']) for r in sm)} | {sum(int(r['capped']) > 0 for r in ex)} | "
              f"{statistics.median(float(r['time_s']) for r in ex):.1f} / "
              f"{statistics.median(float(r['time_s']) for r in sm):.1f} | {statistics.median(ratio):.4f} "
              f"[{ratio[0]:.4f}, {ratio[-1]:.4f}] | {up} / {down} / {len(lays) - up - down} | {'yes' if feas else 'no'} |")


#: Relative objective difference counted as a tie by ``--pair``.
TIE = 5e-4


def _read(path):
    with Path(path).open() as fh:
        return list(csv.DictReader(fh))


def pair(before, after):
    key = lambda r: (r["geometry"], r["channel"], r["altitude"], r["layout"], r["variant"])  # noqa: E731
    old = {key(r): r for r in _read(before)}
    rows = [(old[key(r)], r) for r in _read(after) if key(r) in old]
    print(f"{len(rows)} cases in both ({before} -> {after})")
    print("| channel | variant | cases | objective after / before, median [min, max] | higher / lower / tied "
          "| time after / before, median [min, max] | median time before / after [s] | capped IPOPT calls "
          "before / after | all feasible |")
    print("|---|---|---|---|---|---|---|---|---|")
    for ch in dict.fromkeys(a["channel"] for a, _ in rows):
        for name in VARIANTS:
            sel = [(a, b) for a, b in rows if a["channel"] == ch and a["variant"] == name]
            if not sel:
                continue
            ratio = sorted(float(b["objective"]) / float(a["objective"]) for a, b in sel)
            tr = sorted(float(b["time_s"]) / float(a["time_s"]) for a, b in sel)
            up, down = sum(x > 1 + TIE for x in ratio), sum(x < 1 - TIE for x in ratio)
            cap = [sum(int(r["polish_capped"]) + int(r["bcd_capped"]) for r in side) for side in zip(*sel)]
            feas = all(r["feasible"] == "True" for a, b in sel for r in (a, b))
            print(f"| {ch} | {name} | {len(sel)} | {statistics.median(ratio):.4f} [{ratio[0]:.4f}, {ratio[-1]:.4f}] "
                  f"| {up} / {down} / {len(sel) - up - down} | {statistics.median(tr):.2f} [{tr[0]:.2f}, {tr[-1]:.2f}] "
                  f"| {statistics.median(float(a['time_s']) for a, _ in sel):.1f} / "
                  f"{statistics.median(float(b['time_s']) for _, b in sel):.1f} | {cap[0]} / {cap[1]} "
                  f"| {'yes' if feas else 'no'} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--layouts", type=int, default=3)
    ap.add_argument("--channels", default="free-space,suburban,urban,dense-urban,high-rise")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--pair", nargs=2, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--slopes", help="comma-separated peak slopes [1/deg]: the smoothing threshold's probe")
    args = ap.parse_args(argv)
    if args.pair:
        pair(*args.pair)
        return
    if args.slopes:
        out = args.out or RESULTS / "bench_polish_slopes.csv"
        if not args.report_only:
            run_slopes(out, [float(x) for x in args.slopes.split(",")], args.layouts)
        report_slopes(out)
        return
    out = args.out or RESULTS / ("bench_polish_channels_quick.csv" if args.quick else "bench_polish_channels.csv")
    if not args.report_only:
        variants = [v for v in args.variants.split(",") if v]
        unknown = [v for v in variants if v not in VARIANTS]
        if unknown:
            ap.error(f"unknown variant(s) {unknown}; expected some of {list(VARIANTS)}")
        run(out, args.quick, 1 if args.quick else args.layouts, args.channels.split(","), variants)
    report(out)


if __name__ == "__main__":
    main()
