"""Every study's ``--quick`` run at two checkouts of the package, alternating, each in a fresh
interpreter and a fresh output directory.

    python -m solvers.bench_studies --other PATH [--repeats 2] [--studies a,b,...]
                                    [--out solvers/results/bench_studies.csv]

``PATH`` is another checkout of the repository (for example ``git worktree add /tmp/old
<commit>``); this checkout is the one the command runs from. For each study present in both,
the two are run one after the other, ``--repeats`` times, so they share the machine's load
(``--workers 0``: in-process, one core). Printed and written per study and checkout: the median
wall time of the whole command (interpreter start and imports included) and the ratio of this
checkout's to the other's, with each run's CSV rows and a hash of their case ids (a study whose
quick grid changed between the two is marked so: its times do not compare). The quick versions
are the CI-sized grids, not the committed studies.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from solvers._csv import append_row

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["study", "checkout", "commit", "run", "time_s", "returncode", "rows", "cases_hash"]


def studies_in(path):
    """Names of the study modules of the checkout at ``path``."""
    return sorted(p.stem for p in (Path(path) / "studies").glob("*.py") if not p.stem.startswith("_"))


def commit_of(path):
    out = subprocess.run(["git", "-C", str(path), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def time_study(path, study):
    """``(wall time [s], return code, rows, cases hash)`` of ``python -m studies.<study> --quick``
    at ``path``: the rows of its CSV and a hash of their sorted case ids, so that the two
    checkouts' grids can be seen to be the same."""
    env = {**os.environ, "PYTHONPATH": str(path), "MPLBACKEND": "Agg"}
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", f"studies.{study}", "--quick", "--workers", "0",
                              "--no-progress", "--out-dir", out], env=env, cwd=path, capture_output=True, text=True)
        dt = time.perf_counter() - t
        ids = []
        f = Path(out) / f"{study}.csv"
        if f.exists():
            with f.open(newline="") as fh:
                ids = sorted(r.get("case_id", "") for r in csv.DictReader(fh))
        return dt, res.returncode, len(ids), hashlib.sha1("\n".join(ids).encode()).hexdigest()[:10]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", type=Path, required=True, help="another checkout of the repository")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--studies", default="", help="comma-separated names (default: every study in both)")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_studies.csv")
    a = ap.parse_args(argv)
    here = Path(__file__).resolve().parent.parent
    other = a.other.resolve()
    names = [s for s in studies_in(here) if s in set(studies_in(other))]
    if a.studies:
        want = [s.strip() for s in a.studies.split(",") if s.strip()]
        unknown = set(want) - set(names)
        if unknown:
            ap.error(f"--studies: not in both checkouts: {sorted(unknown)}")
        names = want
    commits = {p: commit_of(p) for p in (other, here)}
    times, grids = {}, {}
    for study in names:
        for run in range(a.repeats):
            for p in (other, here):
                dt, rc, n, h = time_study(p, study)
                times.setdefault((study, p), []).append(dt)
                grids[study, p] = (n, h)
                append_row(a.out, FIELDS, {"study": study, "checkout": "other" if p == other else "this",
                                           "commit": commits[p], "run": run, "time_s": round(dt, 3),
                                           "returncode": rc, "rows": n, "cases_hash": h})
                print(f"{study:20s} {commits[p]:10s} run {run}  {dt:7.1f} s  rc {rc}  rows {n}", flush=True)
    print(f"\n| study | {commits[other]} [s] | {commits[here]} [s] | ratio | rows | same cases |")
    print("|---|---|---|---|---|---|")
    for study in names:
        t_o = statistics.median(times[study, other])
        t_h = statistics.median(times[study, here])
        same = "yes" if grids[study, other] == grids[study, here] else "no"
        print(f"| {study} | {t_o:.1f} | {t_h:.1f} | {t_h / t_o:.2f} | {grids[study, other][0]} / "
              f"{grids[study, here][0]} | {same} |")


if __name__ == "__main__":
    main()
