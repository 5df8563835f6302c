"""The default start (the raced portfolio) against the single starts it races, side by side.

    python -m solvers.bench_portfolio [--quick] [--workers N] [--report-only]

Grid: 20 random layouts (K = 6 users uniform in a 2 km square, seed = layout index, as in
``studies/sca_baselines``) x M in {2, 3} x T in {60, 90, 210} s, N = 2T, max-min rate, sca with
Clarabel and power control, max_iter 60. Each (layout, M, T) runs three starts in the same
sweep: ``circle`` ([23]'s circle packing), ``kmeans`` (the seed's K-means + GA tour) and
``portfolio`` (the default). Cells run in order of cost (T = 60 s first), the three starts of a
layout together, so a run cut short leaves paired results; it resumes from the CSV.

The report (printed, and written beside the CSV as ``bench_portfolio.md``) gives, per cell and
over all cases: how often the portfolio is within 0.5 % of the better single start or above
it, the median and spread of its gain over that better start and over today's default before
the portfolio existed (the ``sca (pc)`` rows of ``studies/results/sca_baselines.csv``: circles,
the CVXPY models and the one-iteration stopping rule, on the same layouts), and its time
against the slower single start (median of the per-case ratios, and the ratio of medians).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import uavcvx
from uavcvx.sweep import Case, read_rows, run_sweep

RESULTS = Path(__file__).resolve().parent / "results"
BASELINES = Path(__file__).resolve().parent.parent / "studies" / "results" / "sca_baselines.csv"
INITS = ("circle", "kmeans", "portfolio")
#: the portfolio "matches" a single start when within this fraction of it
MATCH = 0.005


def cases(quick=False):
    layouts = 2 if quick else 20
    cells = [(2, 20.0), (3, 20.0)] if quick else [(m, t) for t in (60.0, 90.0, 210.0) for m in (2, 3)]
    max_iter = 8 if quick else 60
    out = []
    for m, t in cells:
        for lay in range(layouts):
            sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay).to_dict()
            for init in INITS:
                out.append(Case(scenario=sc, method="sca", init=init, max_iter=max_iter,
                                tags={"layout": lay, "bench": "portfolio"}))
    return out


def _num(row, key):
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def _baseline():
    """(layout, M, T) -> objective of today's default (circles) from the sca_baselines CSV."""
    out = {}
    for r in read_rows(BASELINES):
        if r["method"] == "sca" and r["backend"] == "clarabel" and r["power_control"] == "True" \
                and not r.get("error"):
            out[(int(r["layout"]), int(r["n_uavs"]), float(r["period"]))] = _num(r, "objective")
    return out


def _q(v):
    v = np.asarray([x for x in v if np.isfinite(x)])
    if not len(v):
        return "n/a"
    return f"{np.median(v):+.2%} [{np.min(v):+.2%}, {np.max(v):+.2%}]"


def report(rows):
    """The markdown report of the rows so far."""
    base = _baseline()
    by = {}
    for r in rows:
        key = (int(r["layout"]), int(r["n_uavs"]), float(r["period"]))
        by.setdefault(key, {})[r["init"]] = r
    cells = sorted({(k[1], k[2]) for k in by}, key=lambda c: (c[1], c[0]))
    lines = ["| M | T [s] | cases | portfolio within 0.5 % of the better single start or above | "
             "gain over the better single start, median [min, max] | gain over today's default (circles) | "
             "median objective circle / kmeans / portfolio | time: median per-case ratio to the slower single start | "
             "time: ratio of medians | median portfolio time [s] | winners |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, t in cells + [(None, None)]:
        if m is None:
            keys = [k for k in by if len(by[k]) == 3]
            label = ("all", "")
        else:
            keys = [k for k in by if (k[1], k[2]) == (m, t) and len(by[k]) == 3]
            label = (str(m), f"{t:g}")
        if not keys:
            continue
        ok, gain, gain_old, ratio, tp, ts, winners = 0, [], [], [], [], [], {}
        objs = {i: [] for i in INITS}
        for k in keys:
            c = {i: _num(by[k][i], "objective") for i in INITS}
            for i in INITS:
                objs[i].append(c[i])
            best = max(c["circle"], c["kmeans"])
            ok += c["portfolio"] >= (1 - MATCH) * best
            gain.append(c["portfolio"] / best - 1)
            if k in base:
                gain_old.append(c["portfolio"] / base[k] - 1)
            t_p = _num(by[k]["portfolio"], "time_s")
            t_s = max(_num(by[k]["circle"], "time_s"), _num(by[k]["kmeans"], "time_s"))
            ratio.append(t_p / t_s)
            tp.append(t_p)
            ts.append(t_s)
        for k in keys:
            w = by[k]["portfolio"].get("start_winner", "")
            if w:
                winners[w] = winners.get(w, 0) + 1
        med = " / ".join(f"{np.median(objs[i]):.4f}" for i in INITS)
        win = ", ".join(f"{w} {n}" for w, n in sorted(winners.items(), key=lambda x: -x[1])) or "n/a"
        lines.append(f"| {label[0]} | {label[1]} | {len(keys)} | {ok}/{len(keys)} ({ok / len(keys):.0%}) | "
                     f"{_q(gain)} | {_q(gain_old)} ({len(gain_old)} cases) | {med} | {np.median(ratio):.2f} | "
                     f"{np.median(tp) / np.median(ts):.2f} | {np.median(tp):.1f} | {win} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or RESULTS / ("bench_portfolio_quick.csv" if args.quick else "bench_portfolio.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    cs = cases(args.quick)
    if not args.report_only:
        run_sweep(cs, out, workers=args.workers, config={"bench": "portfolio", "quick": args.quick},
                  solutions_dir=None)
    ids = {c.case_id for c in cs}
    rows = [r for r in read_rows(out) if r["case_id"] in ids]
    text = report(rows)
    out.with_suffix(".md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
