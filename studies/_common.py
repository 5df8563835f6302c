"""What every study shares: the command line, the random layouts, running the sweep, and
reading its CSV back for figures and tables.

Each study module defines ``NAME``, ``cases(quick) -> (list of Case, config dict)``,
``plot(rows, path)`` and ``table(rows) -> str`` (Markdown), and calls :func:`main`.
Outputs, in ``--out-dir`` (default ``studies/results``, or ``studies/results/quick`` with
``--quick``): ``NAME.csv`` (one row per case), ``NAME.csv.json`` (versions, commit,
configuration), ``NAME.png`` and ``NAME.md``. Figures and tables are made from the CSV only, so
``--plot-only`` redraws them without solving anything.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

import uavcvx
from uavcvx.sweep import Case, read_rows, run_sweep

RESULTS = Path(__file__).resolve().parent / "results"

#: Paper defaults for the random layouts: K users uniform in a 2 km square, seed = layout index.
SIDE = 2000.0


def layout(index, n_users=6, n_uavs=2, period=90.0, **fields):
    """The scenario dict of random layout ``index`` (users uniform in a 2 km square, N = 2T)."""
    sc = uavcvx.Scenario.random(n_users, n_uavs, period, side=SIDE, rng=int(index), **fields)
    return sc.to_dict()


def case(index, n_users, n_uavs, period, method, **kw):
    """A Case on random layout ``index``, tagged with ``layout``.

    sca and hybrid cases without an ``init`` start from [23]'s circles, named explicitly: the
    package's default start is the raced portfolio, which a study asks for by name
    (``init="portfolio"``). Rows written before the portfolio existed, when circles were the
    default, were relabelled ``init="circle"`` (see studies/README.md).

    sca and hybrid cases take [23]'s steps (``joint_step=False``) unless their ``options`` say
    otherwise: every committed row was made before the joint trajectory-power step existed, and
    such a case keeps its identity (:attr:`uavcvx.sweep.Case.case_id`); a study asks for the
    joint step by name (``options={"joint_step": None}``, the package's default).
    """
    if method in ("sca", "hybrid") and kw.get("init") is None:
        kw["init"] = "circle"
    if method in ("sca", "hybrid"):
        kw["options"] = {"joint_step": False, **dict(kw.get("options") or {})}
    tags = dict(kw.pop("tags", {}))
    tags.setdefault("layout", int(index))
    return Case(scenario=layout(index, n_users, n_uavs, period), method=method, tags=tags, **kw)


def label(row):
    """A readable method label: sca (pc), sca (full power), nonconvex, ..."""
    m = row["method"]
    if m in ("sca", "hybrid") and row.get("init") == "portfolio":
        return f"{m} (portfolio)" if row.get("power_control") != "False" else f"{m} (portfolio, full power)"
    if m in ("sca", "hybrid", "nonconvex") and row.get("power_control") == "False":
        return f"{m} (full power)"
    if m == "sca":
        return "sca (pc)"
    return m


def fnum(row, key):
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return math.nan


def group(rows, *keys):
    out = {}
    for r in rows:
        out.setdefault(tuple(r[k] if not callable(k) else k(r) for k in keys), []).append(r)
    return out


def wins(pairs, tie):
    """(wins, losses, ties) over (x, y) objective pairs; a tie is |x - y| <= tie * |y|."""
    w = l = t = 0
    for x, y in pairs:
        if abs(x - y) <= tie * max(abs(y), 1e-12):
            t += 1
        elif x > y:
            w += 1
        else:
            l += 1
    return w, l, t


def history(row):
    """The true objective after each BCD iteration (iteration 0 = the start), from a CSV row."""
    return [float(x) for x in row["history"].split(";") if x]


def iteration_axis(ax, title):
    """Title, labels, grid and legend of an objective-against-iteration panel."""
    ax.set_title(title)
    ax.set_xlabel("iteration")
    ax.set_ylabel("max-min rate [bps/Hz]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def stats(values):
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "median": math.nan, "min": math.nan, "max": math.nan}
    return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(str(x) for x in r) + " |")
    return "\n".join(lines) + "\n"


def figure(nrows=1, ncols=1, size=(6.4, 4.2)):
    from matplotlib.figure import Figure
    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), dpi=90)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def main(module, argv=None):
    ap = argparse.ArgumentParser(prog=f"python -m studies.{module.NAME}", description=module.__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a small version of the study (for CI)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run the cases on this Dask distributed scheduler")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPUs; 0: in-process)")
    ap.add_argument("--out-dir", type=Path, default=None,
                    help="where the CSV, sidecar, figure and table go (default studies/results[/quick])")
    ap.add_argument("--plot-only", action="store_true", help="redraw the figure and table from the CSV")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    out_dir = args.out_dir or (RESULTS / "quick" if args.quick else RESULTS)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{module.NAME}.csv"
    cases, config = module.cases(args.quick)
    config = dict(config, quick=args.quick, study=module.NAME)
    if args.plot_only:
        wanted = {c.case_id for c in cases}
        rows = [r for r in read_rows(csv_path) if r["case_id"] in wanted]
    else:
        extra = {}
        if getattr(module, "SAVE_SOLUTIONS", False):
            extra["solutions_dir"] = out_dir / f"{module.NAME}_solutions"
        rows = run_sweep(cases, csv_path, workers=args.workers, scheduler=args.scheduler, config=config,
                         progress=not args.no_progress, **extra)
        if hasattr(module, "after_sweep"):
            module.after_sweep(rows, out_dir)
    if not rows:
        print(f"{csv_path}: no rows for this study's cases", file=sys.stderr)
        return 1
    fig = module.plot(rows, out_dir)
    fig.savefig(out_dir / f"{module.NAME}.png")
    text = module.table(rows)
    (out_dir / f"{module.NAME}.md").write_text(text)
    print(text)
    print(f"wrote {csv_path}, {out_dir / (module.NAME + '.png')}, {out_dir / (module.NAME + '.md')}")
    return 0
