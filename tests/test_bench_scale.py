"""The scale benchmark's slope report: medians over layouts, and the split of a block's time per
BCD iteration into solver iterations and time per solver iteration."""
import json
import re

import numpy as np

from solvers.bench_scale import _slope_causes, _slope_points


def _rows(noise):
    """Slope rows of sweep N on each layout of ``noise``: trajectory time per BCD iteration
    1e-4 N^1.3 s times ``noise[layout]``, with 2 N^0.3 Clarabel iterations per BCD iteration (so
    0.05 N ms per solver iteration at noise 1); two BCD iterations each."""
    rows = []
    for layout, f in noise.items():
        for n in (100, 200, 400, 800):
            t = 1e-4 * n**1.3 * f * 2
            k = 2 * n**0.3 * 2
            rows.append({"part": "slope_N", "M": "3", "K": "10", "N": str(n), "rng": str(layout), "error": "",
                         "iterations": "2", "s_per_iteration": str(t / 2),
                         "blocks_s": json.dumps({"trajectory": t}), "blocks_iterations": json.dumps({"trajectory": k})})
    return rows


def test_slope_points_take_the_median_over_layouts():
    rows = _rows({1: 1.0, 2: 1.5, 3: 3.0})  # the median layout is the one at 1.5
    x, y = _slope_points(rows, "N", lambda r: float(r["s_per_iteration"]))
    assert list(x) == [100, 200, 400, 800]
    assert np.allclose(y, 1.5e-4 * x**1.3)
    rows[0]["error"] = "stopped unfinished"  # an unfinished run is no point
    x, _ = _slope_points(rows, "N", lambda r: float(r["s_per_iteration"]))
    assert list(x) == [100, 200, 400, 800]
    assert len(_slope_points(rows[:1], "N", lambda r: 1.0)[0]) == 0


def test_slope_causes_split_the_time_slope_into_iterations_and_cost_per_iteration(capsys):
    _slope_causes(_rows({1: 1.0, 2: 1.0}))
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| N | trajectory |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    time_slope, its_slope, per_slope = (float(c) for c in cells[2:5])
    assert np.isclose(time_slope, 1.3, atol=0.005) and np.isclose(its_slope, 0.3, atol=0.005)
    assert np.isclose(per_slope, 1.0, atol=0.005)
    # the ends as printed: 2 * 100^0.3 = 8 and 2 * 800^0.3 = 15 iterations, 0.05 N ms each
    assert re.findall(r"= \d+: (\d+),", cells[5]) == ["8", "15"]
    ms = [float(v) for v in re.findall(r"([\d.]+) ms", cells[5])]
    assert np.allclose(ms, [0.05 * 100, 0.05 * 800], rtol=1e-3)
    # rows without solver iterations (an older CSV) give no table
    old = _rows({1: 1.0})
    for r in old:
        r.pop("blocks_iterations")
    _slope_causes(old)
    assert capsys.readouterr().out == ""
