"""How long the start portfolio's members take to build at scale (issue 17: starts "for M up to
20 and K up to 100, each in seconds").

    python -m solvers.bench_init [--sizes 5x20x400,10x50x400,20x100x400] [--layouts 1,2,3]
                                 [--other PATH] [--out CSV]

For each size ``MxKxN`` and layout (``Scenario.random(K, M, N / 2, rng=layout)``: T = N / 2 s,
users in a 2 km square) the members of ``init="portfolio"`` are built in the order
:func:`uavcvx.solve` builds them (:func:`uavcvx.portfolio.member_builders`), in a fresh
interpreter, scikit-learn imported beforehand (its import is not a member's cost). Printed and
appended to ``--out`` per member: its build time [s] and a checksum of its trajectory (the sum of
its coordinates), so that two checkouts can be seen to build the same starts. ``--other PATH``
(another checkout of the repository) runs the same cases there too, the two taking turns per
case; the table then gives each member's time there over here. A rerun skips the rows in
``--out``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from solvers._csv import append_row, checkout_commit, done_keys

_CODE = r"""
import json, sys, time
import numpy as np
import sklearn.cluster  # noqa: F401  (imported before the clock starts)
from uavcvx.scenario import Scenario
from uavcvx.portfolio import member_builders
m, k, n, layout = json.loads(sys.argv[1])
sc = Scenario.random(k, m, n / 2.0, rng=layout)
out = []
for name, build in member_builders(sc, "min", 0):
    t = time.perf_counter()
    q = build()
    out.append([name, time.perf_counter() - t, float(np.sum(q))])
print(json.dumps(out))
"""
FIELDS = ["checkout", "commit", "M", "K", "N", "layout", "member", "time_s", "checksum"]


def _members(path, case):
    proc = subprocess.run([sys.executable, "-c", _CODE, json.dumps(case)], cwd=path, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(path)})
    if proc.returncode != 0:
        raise SystemExit(f"{path}: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="5x20x400,10x50x400,20x100x400")
    ap.add_argument("--layouts", default="1,2,3")
    ap.add_argument("--other", type=Path, default=None, help="another checkout, run in turn with this one")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    checkouts = [here] + ([args.other.resolve()] if args.other else [])
    commits = {str(c): checkout_commit(c) for c in checkouts}
    done = done_keys(args.out, lambda r: (r["checkout"], r["M"], r["K"], r["N"], r["layout"])) if args.out else set()
    rows = []
    for s_ in args.sizes.split(","):
        m, k, n = (int(v) for v in s_.split("x"))
        for turn, layout in enumerate(int(v) for v in args.layouts.split(",")):
            order = checkouts if turn % 2 == 0 else checkouts[::-1]
            for path in order:
                key = (str(path), str(m), str(k), str(n), str(layout))
                if key in done:
                    continue
                for name, dt, checksum in _members(path, [m, k, n, layout]):
                    row = {"checkout": str(path), "commit": commits[str(path)], "M": m, "K": k, "N": n,
                           "layout": layout, "member": name, "time_s": dt, "checksum": checksum}
                    rows.append(row)
                    if args.out:
                        append_row(args.out, FIELDS, row)
                print(m, k, n, layout, path.name, {r["member"]: round(r["time_s"], 2) for r in rows
                                                   if r["checkout"] == str(path) and r["layout"] == layout
                                                   and (r["M"], r["K"], r["N"]) == (m, k, n)}, flush=True)
    if args.out and args.out.exists():
        import csv

        with args.out.open() as fh:
            rows = [{**r, "time_s": float(r["time_s"]), "checksum": float(r["checksum"])} for r in csv.DictReader(fh)]
    _table(rows, [str(c) for c in checkouts])


def _table(rows, checkouts):
    by = {}
    for r in rows:
        size, member, layout = (int(r["M"]), int(r["K"]), int(r["N"])), r["member"], int(r["layout"])
        by.setdefault(size + (member,), {}).setdefault(r["checkout"], {})[layout] = r
        whole = by.setdefault(size + ("(all members)",), {}).setdefault(r["checkout"], {}).setdefault(
            layout, {"time_s": 0.0, "checksum": 0.0})
        whole["time_s"] += r["time_s"]
        whole["checksum"] += r["checksum"]
    here = checkouts[0]
    other = checkouts[1] if len(checkouts) > 1 else None
    head = "| M | K | N | member | layouts | time here [s], median [min, max] |"
    if other:
        head += " there / here, median | same starts |"
    print("\n" + head)
    print("|" + "---|" * (head.count("|") - 1))
    for (m, k, n, member), per in sorted(by.items()):
        mine = per.get(here, {})
        if not mine:
            continue
        t = [r["time_s"] for r in mine.values()]
        line = (f"| {m} | {k} | {n} | {member} | {len(t)} | {statistics.median(t):.2f} "
                f"[{min(t):.2f}, {max(t):.2f}] |")
        if other:
            theirs = per.get(other, {})
            both = sorted(set(mine) & set(theirs))
            ratio = [theirs[l]["time_s"] / max(mine[l]["time_s"], 1e-9) for l in both]
            same = sum(theirs[l]["checksum"] == mine[l]["checksum"] for l in both)
            line += (f" {statistics.median(ratio):.2f} | {same} of {len(both)} |" if both else " - | - |")
        print(line)


if __name__ == "__main__":
    main()
