"""The default solve (the built-in scenario, every option at its default) at two checkouts of the
package, or with several sets of options, alternating, each run in a fresh interpreter.

    python -m solvers.bench_default_solve --other PATH [--repeats 3]
    python -m solvers.bench_default_solve --options '{}' '{"coarsen": 4}' [--repeats 3]

``PATH`` is another checkout of the repository (for example ``git worktree add /tmp/old
<commit>``); this checkout is the one the command runs from. ``--options`` instead runs this
checkout once per JSON object of keyword arguments of :func:`uavcvx.solve` (``{}``: the
default). The runs take turns, ``--repeats`` times, so they share the machine's load. Printed
per checkout or options: the median wall time of ``uavcvx.solve(default_scenario(), **options)``
(imports excluded), every run's time, the objective and the returned run's iterations.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_CODE = """
import json, time
import uavcvx
from uavcvx.scenario import default_scenario
import sys
sc = default_scenario()
kw = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
t = time.perf_counter()
s = uavcvx.solve(sc, **kw)
print(json.dumps([time.perf_counter() - t, float(s.objective), s.iterations]))
"""


def run(paths, repeats, options=("{}",)):
    """Run every (checkout, options) pair ``repeats`` times, in turns; returns their results."""
    cases = [(p, o) for p in paths for o in options]
    res = {c: [] for c in cases}
    for _ in range(repeats):
        for p, o in cases:
            env = {**os.environ, "PYTHONPATH": str(p)}
            out = subprocess.run([sys.executable, "-c", _CODE, o], env=env, cwd=p, capture_output=True,
                                 text=True, check=True)
            res[(p, o)].append(json.loads(out.stdout.strip().splitlines()[-1]))
    for (p, o), v in res.items():
        label = str(p) if len(options) == 1 else o
        print(f"{label:40s} median {statistics.median(x[0] for x in v):6.2f} s  runs "
              f"{[round(x[0], 2) for x in v]}  objective {v[0][1]:.4f}  iterations {v[0][2]}")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", type=Path, help="another checkout of the repository")
    ap.add_argument("--options", nargs="+", default=None, metavar="JSON",
                    help="keyword arguments of uavcvx.solve, one JSON object per variant ('{}': the default)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    if (a.other is None) == (a.options is None):
        ap.error("give either --other PATH or --options JSON [JSON ...]")
    for o in a.options or ():
        try:
            ok = isinstance(json.loads(o), dict)
        except json.JSONDecodeError:
            ok = False
        if not ok:
            ap.error(f"--options: not a JSON object: {o!r}")
    here = Path(__file__).resolve().parent.parent
    if a.options is not None:
        run([here], a.repeats, a.options)
    else:
        run([a.other.resolve(), here], a.repeats)


if __name__ == "__main__":
    main()
