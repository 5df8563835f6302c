"""pf through IPOPT at this checkout against another (e.g. one before pf's lifted form), on
random small cases: nonconvex and hybrid, M = 1-3, fixed or variable altitude.

    python -m solvers.bench_pf_lifted --other PATH [--cases 24] [--out CSV]
    python -m solvers.bench_pf_lifted --report-only --out CSV

``PATH`` is another checkout of the repository (``git worktree add /tmp/old <commit>``). Case
``i`` runs nonconvex (even ``i``) or hybrid (odd) and draws from
``numpy.random.default_rng(i)``: M in {1, 2, 3}, K in 3-6, T in 10-40 s, users
in a square of 800-1500 m, and the altitude: fixed (free
space) or variable in [60, 300] m with the "urban" channel. Each solve
(``uavcvx.solve(sc, method, "pf", max_iter=20)``, every other option at its default) runs in a
fresh interpreter; the two checkouts take turns, the first alternating by case. Each row records
the time, the objective, whether the solution passes ``uavcvx.check`` and whether the history's
objective never decreases. ``--out`` appends rows as they finish; a rerun skips those done.
Printed per method: this checkout's objective and time over the other's, median [min, max], the
cases higher / lower by more than 0.05 %, and whether every run was feasible and monotone.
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

import numpy as np

from solvers._csv import append_row, checkout_commit, done_keys

_CODE = """
import json, sys, time
import uavcvx
case = json.loads(sys.argv[1])
kw = {} if case["altitude"] == "fixed" else {"altitude": (60.0, 300.0), "channel": "urban"}
sc = uavcvx.Scenario.random(case["K"], case["M"], case["T"], side=case["side"], rng=case["layout"], **kw)
t = time.perf_counter()
s = uavcvx.solve(sc, case["method"], "pf", max_iter=20)
el = time.perf_counter() - t
objs = [h["objective"] for h in s.history]
mono = all(b >= a - 1e-9 * abs(a) for a, b in zip(objs, objs[1:]))
print(json.dumps([el, float(s.objective), s.iterations, bool(uavcvx.check(sc, s).ok), mono]))
"""
FIELDS = ["checkout", "commit", "case", "method", "M", "K", "T", "side", "altitude", "layout", "time_s",
          "objective", "iterations", "feasible", "monotone"]


def draw(i):
    """Case ``i``'s parameters (a dict), from ``numpy.random.default_rng(i)``."""
    g = np.random.default_rng(i)
    return {"case": i, "method": ("nonconvex", "hybrid")[i % 2], "M": int(g.integers(1, 4)),
            "K": int(g.integers(3, 7)), "T": float(g.integers(10, 41)), "side": float(g.integers(800, 1501)),
            "altitude": str(g.choice(["fixed", "variable"])), "layout": int(g.integers(0, 10_000))}


def _one(path, case):
    env = {**os.environ, "PYTHONPATH": str(path)}
    out = subprocess.run([sys.executable, "-c", _CODE, json.dumps(case)], env=env, cwd=path,
                         capture_output=True, text=True)
    if out.returncode != 0:
        tail = "\n".join(out.stderr.strip().splitlines()[-15:])
        raise SystemExit(f"case {case} at {path} failed:\n{tail}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def report(rows, tie=5e-4):
    """This checkout (the later one in the rows) over the other, per method."""
    paths = list(dict.fromkeys(r["checkout"] for r in rows))
    if len(paths) != 2:
        print("need the rows of two checkouts")
        return
    other, here = paths
    by = {(r["checkout"], int(r["case"])): r for r in rows}
    cases = sorted({int(r["case"]) for r in rows if (other, int(r["case"])) in by and (here, int(r["case"])) in by})
    print(f"{here} ({by[(here, cases[0])]['commit']}) against {other} ({by[(other, cases[0])]['commit']}):")
    for method in ("nonconvex", "hybrid", "all"):
        sel = [c for c in cases if method == "all" or by[(here, c)]["method"] == method]
        if not sel:
            continue
        ro = [float(by[(here, c)]["objective"]) / float(by[(other, c)]["objective"]) for c in sel]
        rt = [float(by[(here, c)]["time_s"]) / float(by[(other, c)]["time_s"]) for c in sel]
        ok = all(by[(p, c)]["feasible"] == "True" and by[(p, c)]["monotone"] == "True" for p in paths for c in sel)
        print(f"  {method:9s} {len(sel):2d} cases: objective {statistics.median(ro):.4f} [{min(ro):.4f}, "
              f"{max(ro):.4f}], higher / lower {sum(v > 1 + tie for v in ro)} / {sum(v < 1 - tie for v in ro)}; "
              f"time {statistics.median(rt):.2f} [{min(rt):.2f}, {max(rt):.2f}]; all feasible and monotone: {ok}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", type=Path, help="another checkout of the repository")
    ap.add_argument("--cases", type=int, default=24)
    ap.add_argument("--out", type=Path, default=None, help="append the runs to this CSV")
    ap.add_argument("--report-only", action="store_true", help="print --out's table; run nothing")
    a = ap.parse_args(argv)
    here = Path(__file__).resolve().parent.parent
    if a.report_only:
        if a.out is None or not a.out.exists():
            ap.error("--report-only needs an existing --out CSV")
    else:
        if a.other is None:
            ap.error("give --other PATH")
        paths = [a.other.resolve(), here]
        commits = {p: checkout_commit(p) for p in paths}
        done = done_keys(a.out, lambda r: (r["checkout"], int(r["case"]))) if a.out else set()
        rows = []
        for i in range(a.cases):
            case = draw(i)
            for p in (paths if i % 2 == 0 else paths[::-1]):
                if (str(p), i) in done:
                    continue
                t, obj, its, ok, mono = _one(p, case)
                row = {"checkout": str(p), "commit": commits[p], **case, "time_s": t, "objective": obj,
                       "iterations": its, "feasible": ok, "monotone": mono}
                rows.append(row)
                if a.out:
                    append_row(a.out, FIELDS, row)
                print(f"case {i} {case['method']} M={case['M']} K={case['K']} T={case['T']:.0f} {case['altitude']} "
                      f"{p}: {obj:.5f} in {t:.1f} s (feasible {ok}, monotone {mono})", flush=True)
        if a.out is None:
            for r in rows:  # as the CSV reader gives them
                r.update({k: str(v) for k, v in r.items()})
            report(rows)
            return
    with a.out.open() as fh:
        report(list(csv.DictReader(fh)))


if __name__ == "__main__":
    main()
