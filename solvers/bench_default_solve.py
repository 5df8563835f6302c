"""The default solve (the built-in scenario, every option at its default) at two checkouts of the
package, or with several sets of options, alternating, each run in a fresh interpreter.

    python -m solvers.bench_default_solve --other PATH [--repeats 3]
    python -m solvers.bench_default_solve --options '{}' '{"coarsen": 4}' [--repeats 3]
    python -m solvers.bench_default_solve --other PATH --random 5x20x200 --layouts 1,2,3 [--out CSV]
    python -m solvers.bench_default_solve --other PATH --options '{"method": "hybrid"}' ...

``PATH`` is another checkout of the repository (for example ``git worktree add /tmp/old
<commit>``); this checkout is the one the command runs from. ``--options`` instead runs this
checkout once per JSON object of keyword arguments of :func:`uavcvx.solve` (``{}``: the
default); with both, every checkout runs every set of options. The runs take turns, ``--repeats`` times, so they share the machine's load. Printed
per checkout or options: the median wall time of ``uavcvx.solve(default_scenario(), **options)``
(imports excluded), every run's time, the objective and the returned run's iterations, and
the time of those iterations alone (the sum of its history's ``iteration_time``: with the start
portfolio, the winner's own iterations: what the solve would have cost had racing the other
members cost nothing; with ``{"threads": 1}`` they ran without the other members beside them).

``--random MxKxT`` solves ``Scenario.random(K, M, T, rng=layout)`` for each of ``--layouts``
instead (users in a 2 km square), the checkouts (or options) taking turns per layout, the
first in turn alternating from one layout to the next; each run is also checked feasible.
``--out`` appends every run to a CSV (with the checkouts' commits) as it finishes, and a rerun
skips the runs already there (one CSV may hold several sizes; the report is per size).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from solvers._csv import append_row, checkout_commit, done_keys

_CODE = """
import json, time
import uavcvx
from uavcvx.scenario import Scenario, default_scenario
import sys
kw = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
if len(sys.argv) > 2:  # M, K, T, layout
    m, k, period, layout = json.loads(sys.argv[2])
    sc = Scenario.random(k, m, period, rng=layout)
else:
    sc = default_scenario()
t = time.perf_counter()
s = uavcvx.solve(sc, **kw)
el = time.perf_counter() - t
own = sum(r.get("iteration_time") or 0.0 for r in s.history)  # the returned run's own iterations
print(json.dumps([el, float(s.objective), s.iterations, bool(uavcvx.check(sc, s).ok), own]))
"""
FIELDS = ["checkout", "commit", "options", "M", "K", "T", "layout", "time_s", "objective", "iterations",
          "feasible"]


def _one(path, options, case=None):
    env = {**os.environ, "PYTHONPATH": str(path)}
    args = [sys.executable, "-c", _CODE, options] + ([json.dumps(case)] if case is not None else [])
    out = subprocess.run(args, env=env, cwd=path, capture_output=True, text=True)
    if out.returncode != 0:  # say why: the run's own error, not only its exit status
        tail = "\n".join(out.stderr.strip().splitlines()[-15:])
        raise SystemExit(f"the run at {path} with {options} {case or ''} failed:\n{tail}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _size(r):
    """A row's scenario size ``(M, K, T)``."""
    return int(r["M"]), int(r["K"]), float(r["T"])


def report_random(rows, tie=5e-4):
    """Per scenario size, per (checkout, options) against the first one, over the layouts both
    ran: objective and time ratios, median [min, max], and the layouts higher / lower by more
    than ``tie``."""
    for size in dict.fromkeys(_size(r) for r in rows):
        print(f"M = {size[0]}, K = {size[1]}, T = {size[2]:g} s:")
        _report_size([r for r in rows if _size(r) == size], tie)


def _report_size(rows, tie):
    keys = list(dict.fromkeys((r["checkout"], r["options"]) for r in rows))
    by = {(r["checkout"], r["options"], int(r["layout"])): r for r in rows}
    ref = keys[0]
    print(f"against {ref[0]} {ref[1]} ({by[next(k for k in by if k[:2] == ref)]['commit']}):")
    for key in keys[1:]:
        lays = sorted(k[2] for k in by if k[:2] == key and ref + (k[2],) in by)
        if not lays:
            continue
        ro = [float(by[key + (l,)]["objective"]) / float(by[ref + (l,)]["objective"]) for l in lays]
        rt = [float(by[key + (l,)]["time_s"]) / float(by[ref + (l,)]["time_s"]) for l in lays]
        feas = all(str(by[k + (l,)]["feasible"]) == "True" for k in (key, ref) for l in lays)
        print(f"  {key[0]} {key[1]} ({by[key + (lays[0],)]['commit']}), {len(lays)} layouts: objective "
              f"{statistics.median(ro):.4f} [{min(ro):.4f}, {max(ro):.4f}], higher / lower "
              f"{sum(v > 1 + tie for v in ro)} / {sum(v < 1 - tie for v in ro)}; time "
              f"{statistics.median(rt):.2f} [{min(rt):.2f}, {max(rt):.2f}]; all feasible: {feas}")


def run_random(paths, options, size, layouts, out=None):
    """Each layout's default solve at every (checkout, options), in turns; rows to ``out``."""
    m, k, period = size
    cases = [(p, o) for p in paths for o in options]
    commits = {p: checkout_commit(p) for p in paths}
    done = done_keys(out, lambda r: (r["checkout"], r["options"], _size(r), int(r["layout"]))) if out else set()
    rows = []
    for i, lay in enumerate(layouts):
        turn = cases[i % len(cases):] + cases[:i % len(cases)]
        for p, o in turn:
            if (str(p), o, (m, k, period), lay) in done:
                continue
            t, obj, its, ok, _ = _one(p, o, [m, k, period, lay])
            row = {"checkout": str(p), "commit": commits[p], "options": o, "M": m, "K": k, "T": period,
                   "layout": lay, "time_s": t, "objective": obj, "iterations": its, "feasible": ok}
            rows.append(row)
            if out:
                append_row(out, FIELDS, row)
            print(f"layout {lay} {p} {o}: {obj:.5f} in {t:.1f} s ({its} iterations, feasible {ok})", flush=True)
    return rows


def run(paths, repeats, options=("{}",)):
    """Run every (checkout, options) pair ``repeats`` times, in turns; returns their results."""
    cases = [(p, o) for p in paths for o in options]
    res = {c: [] for c in cases}
    for _ in range(repeats):
        for p, o in cases:
            res[(p, o)].append(_one(p, o))
    for (p, o), v in res.items():
        label = str(p) if len(options) == 1 else (o if len(paths) == 1 else f"{p} {o}")
        print(f"{label:40s} median {statistics.median(x[0] for x in v):6.2f} s  runs "
              f"{[round(x[0], 2) for x in v]}  objective {v[0][1]:.4f}  iterations {v[0][2]}  "
              f"the returned run's own iterations: median {statistics.median(x[4] for x in v):.2f} s")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", type=Path, help="another checkout of the repository")
    ap.add_argument("--options", nargs="+", default=None, metavar="JSON",
                    help="keyword arguments of uavcvx.solve, one JSON object per variant ('{}': the default)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--random", default=None, metavar="MxKxT",
                    help="solve Scenario.random layouts of M UAVs, K users, period T [s] instead")
    ap.add_argument("--layouts", default="0", help="with --random: seeds, comma-separated")
    ap.add_argument("--out", type=Path, default=None, help="with --random: append the runs to this CSV")
    ap.add_argument("--report-only", action="store_true", help="print the ratios of --out's rows; run nothing")
    a = ap.parse_args(argv)
    if a.report_only:
        if a.out is None or not a.out.exists():
            ap.error("--report-only needs an existing --out CSV")
        with a.out.open() as fh:
            report_random(list(csv.DictReader(fh)))
        return
    if a.other is None and a.options is None:
        ap.error("give --other PATH, --options JSON [JSON ...], or both")
    for o in a.options or ():
        try:
            ok = isinstance(json.loads(o), dict)
        except json.JSONDecodeError:
            ok = False
        if not ok:
            ap.error(f"--options: not a JSON object: {o!r}")
    here = Path(__file__).resolve().parent.parent
    if a.random is not None:
        m, k, period = a.random.split("x")
        paths = [here] if a.other is None else [a.other.resolve(), here]
        rows = run_random(paths, a.options or ["{}"], (int(m), int(k), float(period)),
                          [int(v) for v in a.layouts.split(",")], a.out)
        if a.out is not None:
            with a.out.open() as fh:
                rows = list(csv.DictReader(fh))
        report_random(rows)
    else:
        run([here] if a.other is None else [a.other.resolve(), here], a.repeats, a.options or ("{}",))


if __name__ == "__main__":
    main()
