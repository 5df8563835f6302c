"""What the benchmarks that keep their own CSV (not a sweep's) share: the one CSV-row appender,
the rows already done, and the commit of the checkout a row was measured at.

Each CSV written through :func:`append_row` gets a sidecar ``<csv>.json`` (as a sweep's CSV
does): ``runs``, one entry per process that appended to it, with the commit of the checkout the
benchmark ran from, the package and solver versions, when it started and last wrote, and the
rows before and after it. So a CSV filled by several runs says which code and which installed
solvers wrote which of its rows."""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

from uavcvx.fileio import atomic_write_text
from uavcvx.sweep import checkout_commit as sweep_commit, versions

#: This process's entry in each sidecar it writes, by the CSV's resolved path.
_RUNS = {}


def append_row(path, fields, row):
    """Append ``row`` (a dict) to the CSV at ``path`` (a Path) with columns ``fields``,
    writing the header first when the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        if new:
            w.writeheader()
        w.writerow(row)
    record_run(path)


def _rows(path):
    """Data rows in the CSV at ``path``."""
    with path.open(newline="") as fh:
        return sum(1 for _ in csv.DictReader(fh))


def record_run(path, appended=1, fresh=False):
    """Update this process's entry in the sidecar of the CSV at ``path`` (a Path), just after
    ``appended`` rows were written to it, keeping the entries of earlier runs; ``fresh``: this
    process rewrote the CSV from its header, so the earlier runs' entries are dropped (read at
    this process's first call only). :func:`append_row` calls it; a benchmark that writes its
    CSV itself calls it after each write."""
    side = Path(str(path) + ".json")
    now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    run = _RUNS.get(str(path.resolve()))
    if run is None:
        try:
            earlier = [] if fresh else json.loads(side.read_text()).get("runs", [])
        except (OSError, ValueError):
            earlier = []
        rows = _rows(path)  # read once; later calls count the rows this process appends
        run = {"git_commit": checkout_commit(Path(__file__).resolve().parent), "versions": versions(),
               "started": now, "updated": now, "rows_before": rows - appended, "rows_after": rows,
               "earlier": earlier}
        _RUNS[str(path.resolve())] = run
    else:
        run["rows_after"] += appended
    run["updated"] = now
    mine = {k: v for k, v in run.items() if k != "earlier"}
    atomic_write_text(str(side), json.dumps({"csv": path.name, "runs": run["earlier"] + [mine]}, indent=1))


def done_keys(path, key):
    """The set of ``key(row)`` over the rows of the CSV at ``path`` (empty when there is no
    file yet): what a resumed run skips."""
    if not path.exists():
        return set()
    with path.open() as fh:
        return {key(r) for r in csv.DictReader(fh)}


def checkout_commit(path):
    """The short commit of the git checkout at ``path``, with "+changes" when tracked files differ
    from it ("?" outside a checkout): :func:`uavcvx.sweep.checkout_commit` in the form the
    benchmarks' CSVs and sidecars have always had."""
    return sweep_commit(path, short=True, mark="+changes", missing="?")
