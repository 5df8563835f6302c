"""What the benchmarks that keep their own CSV (not a sweep's) share: the one CSV-row appender,
the rows already done, and the commit of the checkout a row was measured at."""
from __future__ import annotations

import csv
import subprocess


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


def checkout_commit(path):
    """The short commit of the git checkout at ``path``, with "+changes" when tracked files differ
    from it ("?" outside a checkout)."""
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=path, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=path,
                           capture_output=True, text=True).stdout.strip()
    return (out.stdout.strip() or "?") + ("+changes" if dirty else "")
