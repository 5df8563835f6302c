"""The default solve (the built-in scenario, every option at its default) at two checkouts of the
package, alternating, each run in a fresh interpreter.

    python -m solvers.bench_default_solve --other PATH [--repeats 3]

``PATH`` is another checkout of the repository (for example ``git worktree add /tmp/old
<commit>``); this checkout is the one the command runs from. The two are run one after the other,
``--repeats`` times, so they share the machine's load. Printed per checkout: the median wall time
of ``uavcvx.solve(default_scenario())`` (imports excluded), every run's time, the objective and
the returned run's iterations.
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
sc = default_scenario()
t = time.perf_counter()
s = uavcvx.solve(sc)
print(json.dumps([time.perf_counter() - t, float(s.objective), s.iterations]))
"""


def run(paths, repeats):
    res = {p: [] for p in paths}
    for _ in range(repeats):
        for p in paths:
            env = {**os.environ, "PYTHONPATH": str(p)}
            out = subprocess.run([sys.executable, "-c", _CODE], env=env, cwd=p, capture_output=True,
                                 text=True, check=True)
            res[p].append(json.loads(out.stdout.strip().splitlines()[-1]))
    for p, v in res.items():
        print(f"{str(p):40s} median {statistics.median(x[0] for x in v):6.2f} s  runs "
              f"{[round(x[0], 2) for x in v]}  objective {v[0][1]:.4f}  iterations {v[0][2]}")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", type=Path, required=True, help="another checkout of the repository")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    here = Path(__file__).resolve().parent.parent
    run([a.other.resolve(), here], a.repeats)


if __name__ == "__main__":
    main()
