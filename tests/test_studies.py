"""Each study's --quick run produces its CSV (one feasible row per case), figure and table."""
import importlib

import pytest

from uavcvx.sweep import read_rows

STUDIES = ["rate_vs_period", "trajectories", "sca_vs_nonconvex", "initialisation", "objectives", "convergence",
           "sca_baselines", "iteration_cap", "altitude", "network_size"]


@pytest.mark.slow
@pytest.mark.parametrize("name", STUDIES)
def test_quick_study(name, tmp_path):
    from studies import _common

    mod = importlib.import_module(f"studies.{name}")
    rc = _common.main(mod, ["--quick", "--out-dir", str(tmp_path), "--workers", "2", "--no-progress"])
    assert rc == 0
    cases, _ = mod.cases(True)
    rows = read_rows(tmp_path / f"{name}.csv")
    assert {r["case_id"] for r in rows} == {c.case_id for c in cases}
    assert all(r["feasible"] == "True" and r["error"] == "" for r in rows), [r["error"] for r in rows]
    assert all(float(r["objective"]) >= float(r["initial_objective"]) - 1e-9 * abs(float(r["initial_objective"]))
               for r in rows)
    png = tmp_path / f"{name}.png"
    assert png.exists() and png.stat().st_size > 5000
    assert (tmp_path / f"{name}.md").read_text().count("\n") >= 3
    assert (tmp_path / f"{name}.csv.json").exists()
    # the figure is redrawn from the CSV alone
    png.unlink()
    assert _common.main(mod, ["--quick", "--out-dir", str(tmp_path), "--plot-only"]) == 0
    assert png.exists()


def test_network_size_compares_sca_rows_layout_by_layout():
    from studies.network_size import versus_earlier

    def row(m, lay, obj, t, method="sca"):
        return {"n_uavs": str(m), "layout": str(lay), "method": method, "objective": str(obj), "time_s": str(t)}

    new = [row(2, 0, 1.1, 5.0), row(2, 1, 0.9, 20.0), row(2, 2, 1.0, 10.0), row(3, 0, 2.0, 1.0),
           row(2, 0, 9.0, 1.0, "static")]
    old = [row(2, 0, 1.0, 10.0), row(2, 1, 1.0, 10.0), row(2, 2, 1.0, 10.0), row(4, 0, 1.0, 1.0),
           row(2, 0, 1.0, 1.0, "static")]
    lines = versus_earlier(new, old)
    assert len(lines) == 2  # M = 2 (M = 3 and 4 have no pair; static rows are not compared)
    assert lines[0].startswith("M = 2: 3 layouts, objective +0.00 % median [-10.00, +10.00], higher 1, lower 1")
    assert "time ratio 1.00 median [0.50, 2.00]" in lines[0]
    assert lines[1] == "all: 3 layouts, higher 1, lower 1, median +0.00 %"
