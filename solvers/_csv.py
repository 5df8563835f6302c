"""The one CSV-row appender of the benchmarks that keep their own CSV (not a sweep's)."""
from __future__ import annotations

import csv


def append_row(path, fields, row):
    """Append ``row`` (a dict) to the CSV at ``path`` (a Path) with columns ``fields``,
    writing the header first when the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        if new:
            w.writeheader()
        w.writerow(row)


def done_keys(path, key):
    """The set of ``key(row)`` over the rows of the CSV at ``path`` (empty when there is no
    file yet): what a resumed run skips."""
    if not path.exists():
        return set()
    with path.open() as fh:
        return {key(r) for r in csv.DictReader(fh)}
