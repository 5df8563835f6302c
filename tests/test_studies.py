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
