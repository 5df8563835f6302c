import subprocess
import sys

import pytest

import uavcvx
from uavcvx.cli import main


def test_cli_solves_a_toml_and_writes_outputs(tmp_path, capsys):
    sc = uavcvx.Scenario.random(3, 2, 8.0, side=800.0, rng=1)
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    out, fig = tmp_path / "r.json", tmp_path / "f.png"
    rc = main(["solve", str(path), "--method", "sca", "--max-iter", "3", "--out", str(out),
               "--plot", str(fig)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "objective" in text and "feasible" in text
    sol = uavcvx.Solution.load(out)
    assert uavcvx.check(sol.scenario, sol).ok
    assert fig.stat().st_size > 1000
    assert main(["check", str(out)]) == 0
    # the figure again, from the saved result
    again = tmp_path / "again.svg"
    assert main(["plot", str(out), "--out", str(again)]) == 0
    assert again.read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("args,needle", [
    (["solve", "missing.toml"], "does not exist"),
    (["solve", "--method", "nope"], "invalid choice"),
    (["solve", "--objective", "max"], "invalid choice"),
    (["solve", "--init", "spiral"], "init"),
    (["solve", "--max-iter", "-1"], "max-iter"),
    (["check", "missing.json"], "does not exist"),
    (["plot", "missing.json", "--out", "f.png"], "does not exist"),
    (["plot", "not_a_result.json", "--out", "f.png"], "not a uavcvx solution file"),
    (["plot", "missing.json"], "--out"),
])
def test_cli_bad_input_one_line_exit_2(args, needle, tmp_path):
    (tmp_path / "not_a_result.json").write_text('{"hello": 1}')
    proc = subprocess.run([sys.executable, "-m", "uavcvx", *args], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_cli_plot_unknown_format(tmp_path):
    sc = uavcvx.Scenario.random(3, 1, 6.0, side=800.0, rng=1)
    out = tmp_path / "r.json"
    uavcvx.solve(sc, "circular").save(out)
    proc = subprocess.run([sys.executable, "-m", "uavcvx", "plot", str(out), "--out", str(tmp_path / "f.xyz")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "not supported" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_cli_bad_toml_field(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("users = [[0, 0], [1, 1]]\nn_uavs = 2\nperiod = -3\n")
    proc = subprocess.run([sys.executable, "-m", "uavcvx", "solve", str(path)], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert "period" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
