import subprocess
import sys

import pytest

import uavcvx
from uavcvx.cli import main


def _scenario_file(tmp_path, sc):
    """``sc`` written to a TOML file in ``tmp_path``, and the path for a result beside it."""
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    return path, tmp_path / "r.json"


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


@pytest.mark.parametrize("nlp", ["ipopt", "trust-constr"])
def test_cli_nonconvex_with_each_nlp_solver(nlp, tmp_path, capsys):
    path, out = _scenario_file(tmp_path, uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1))
    assert main(["solve", str(path), "--method", "nonconvex", "--nlp-solver", nlp, "--max-iter", "2",
                 "--out", str(out)]) == 0
    assert f"NLP solver {nlp}" in capsys.readouterr().out
    sol = uavcvx.Solution.load(out)
    assert sol.options["nlp_solver"] == nlp and uavcvx.check(sol.scenario, sol).ok


def test_cli_ipopt_analytic_derivatives(tmp_path):
    path, out = _scenario_file(tmp_path, uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1))
    assert main(["solve", str(path), "--method", "nonconvex", "--ipopt-derivatives", "analytic",
                 "--max-iter", "2", "--out", str(out)]) == 0
    sol = uavcvx.Solution.load(out)
    assert sol.options["ipopt_derivatives"] == "analytic" and uavcvx.check(sol.scenario, sol).ok


@pytest.mark.parametrize("flag,want", [("on", True), ("off", False)])
def test_cli_full_polish_flag(flag, want, tmp_path):
    path, out = _scenario_file(tmp_path, uavcvx.Scenario.random(3, 1, 6.0, side=800.0, rng=1))
    assert main(["solve", str(path), "--method", "nonconvex", "--full-polish", flag, "--max-iter", "2",
                 "--out", str(out)]) == 0
    sol = uavcvx.Solution.load(out)
    assert sol.options["full_polish"] is want and uavcvx.check(sol.scenario, sol).ok
    assert any(h.get("phase") == "polish" for h in sol.history) is want


def test_cli_bcd_tol(tmp_path):
    path, out = _scenario_file(tmp_path, uavcvx.Scenario.random(3, 1, 6.0, side=800.0, rng=1))
    assert main(["solve", str(path), "--method", "nonconvex", "--bcd-tol", "2e-3", "--max-iter", "2",
                 "--out", str(out)]) == 0
    sol = uavcvx.Solution.load(out)
    assert sol.options["bcd_tol"] == 2e-3 and sol.options["tol"] == 1e-4


def test_cli_coarsen_runs_coarse_to_fine_and_says_so(tmp_path, capsys):
    path, out = _scenario_file(tmp_path, uavcvx.Scenario.random(4, 2, 20.0, side=1000.0, rng=2))
    assert main(["solve", str(path), "--init", "kmeans", "--coarsen", "2", "--max-iter", "3", "-v",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "first on 20 slots" in captured.out and "[coarse]" in captured.err
    sol = uavcvx.Solution.load(out)
    assert sol.options["coarse"]["applied"] and sol.options["coarsen"] == 2
    assert uavcvx.check(sol.scenario, sol).ok


def test_cli_says_which_options_a_large_network_took_by_size(tmp_path, capsys, monkeypatch):
    import uavcvx.bcd as bcd

    sc = uavcvx.Scenario.random(4, 2, 40.0, side=1000.0, rng=2)  # N = 80
    monkeypatch.setattr(bcd, "COARSEN_MIN_LINKS", sc.n_uavs * sc.n_users * sc.n_slots)
    monkeypatch.setattr(bcd, "SOC_MIN_LINKS", sc.n_uavs * sc.n_users * sc.n_slots)
    path, out = _scenario_file(tmp_path, sc)
    assert main(["solve", str(path), "--init", "kmeans", "--max-iter", "2", "--out", str(out)]) == 0
    assert "by size    trajectory_bound soc, coarsen 4, handovers coarse (" in capsys.readouterr().out
    sol = uavcvx.Solution.load(out)
    assert sol.options["scale_defaults"] == ["trajectory_bound", "coarsen", "handovers"]
    assert uavcvx.check(sc, sol).ok
    assert sol.options["handovers"] == "coarse" and sol.options["coarse"]["handovers"] is True
    # --handovers alone: trials in every run; "coarse": in the coarse run; "off": in none; each
    # is the user's, not set by size
    for flag, value, coarse in ((["--handovers"], True, True), (["--handovers", "coarse"], "coarse", True),
                                (["--handovers", "off"], False, False)):
        assert main(["solve", str(path), "--init", "kmeans", "--max-iter", "2", *flag, "--out", str(out)]) == 0
        sol = uavcvx.Solution.load(out)
        assert sol.options["handovers"] == value and sol.options["coarse"]["handovers"] is coarse
        assert sol.options["scale_defaults"] == ["trajectory_bound", "coarsen"]
    # below the soc threshold: the coarse run and its trials by size, the exp bound
    monkeypatch.setattr(bcd, "SOC_MIN_LINKS", sc.n_uavs * sc.n_users * sc.n_slots + 1)
    capsys.readouterr()
    assert main(["solve", str(path), "--init", "kmeans", "--max-iter", "2", "--out", str(out)]) == 0
    assert "by size    coarsen 4, handovers coarse (" in capsys.readouterr().out
    sol = uavcvx.Solution.load(out)
    assert sol.options["scale_defaults"] == ["coarsen", "handovers"] and sol.options["coarse"]["handovers"] is True
    # named on the command line, an option is the user's, not set by size
    assert main(["solve", str(path), "--init", "kmeans", "--max-iter", "2", "--trajectory-bound", "exp",
                 "--coarsen", "1", "--out", str(out)]) == 0
    assert "by size" not in capsys.readouterr().out
    assert uavcvx.Solution.load(out).options["scale_defaults"] == []


@pytest.mark.parametrize("args,needle", [
    (["solve", "--full-polish", "maybe"], "invalid choice"),
    (["solve", "--bcd-tol", "-1"], "bcd_tol"),
    (["solve", "--nlp-solver", "fmincon"], "invalid choice"),
    (["solve", "--ipopt-derivatives", "symbolic"], "invalid choice"),
    (["solve", "--memory-limit", "0.01"], "too large"),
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


def _start_long_solve(tmp_path, extra=()):
    """`uavcvx solve -v` on a scenario that takes well over a minute; returns the process once
    its first iteration line has appeared (so the signal lands inside the BCD loop)."""
    sc = uavcvx.Scenario.random(8, 3, 60.0, rng=3)
    path = tmp_path / "big.toml"
    sc.to_toml(path)
    proc = subprocess.Popen([sys.executable, "-m", "uavcvx", "solve", str(path), "-v", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stderr.readline()
    assert first.startswith("iter "), first
    return proc


def test_sigint_returns_the_best_point_so_far(tmp_path):
    """A real SIGINT to `uavcvx solve`: it stops at once, writes --out and --plot, exits 130."""
    import signal
    import time

    out, fig = tmp_path / "r.json", tmp_path / "f.png"
    proc = _start_long_solve(tmp_path, ["--out", str(out), "--plot", str(fig)])
    proc.send_signal(signal.SIGINT)
    t0 = time.perf_counter()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert time.perf_counter() - t0 < 30  # one block call at most, not the rest of the solve
    assert "interrupted" in err
    sol = uavcvx.Solution.load(out)
    assert sol.status == "interrupted" and uavcvx.check(sol.scenario, sol).ok
    assert sol.objective >= sol.initial_objective and fig.stat().st_size > 1000


def test_second_sigint_ends_the_command_at_once(tmp_path):
    import signal
    import time

    proc = _start_long_solve(tmp_path, ["--out", str(tmp_path / "r.json")])
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode in (-signal.SIGINT, 130)


def test_sigint_in_library_use_gives_status_interrupted(tmp_path):
    import signal
    import textwrap

    code = textwrap.dedent("""
        import sys, uavcvx
        sc = uavcvx.Scenario.random(8, 3, 60.0, rng=3)
        def tick(rec):
            print("tick", flush=True)
        sol = uavcvx.solve(sc, callback=tick)
        print(sol.status, uavcvx.check(sc, sol).ok, flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "tick"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert out.strip().splitlines()[-1] == "interrupted True"


def test_a_stop_between_iterations_ends_the_race_of_the_finalists():
    """A stop asked for between a member's iterations (here by the callback, after the fourth,
    with three finalists being pruned one at a time) ends that member's run as "interrupted",
    so the race stops too (it once went on calling the stopped members for ever). In a
    subprocess, so that a hang fails the test instead of the suite."""
    import textwrap

    code = textwrap.dedent("""
        import uavcvx
        from uavcvx import interrupt
        sc = uavcvx.Scenario.random(6, 3, 60.0, rng=3)
        def ask(rec):
            if rec.iteration == 4:
                interrupt.request()
        with interrupt.interrupt_guard():
            sol = uavcvx.solve(sc, callback=ask, threads=1)
        print(sol.status, sol.history[-1]["stopped"], len(sol.history), uavcvx.check(sc, sol).ok)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["interrupted", "interrupted", "5", "True"]


def test_cli_animate_writes_a_gif(tmp_path):
    from PIL import Image

    sc = uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1)
    res = tmp_path / "r.json"
    uavcvx.solve(sc, "circular").save(res)
    gif = tmp_path / "fly.gif"
    assert main(["animate", str(res), "--out", str(gif), "--frames", "5", "--fps", "4"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 5
    from matplotlib.animation import FFMpegWriter

    if FFMpegWriter.isAvailable():
        mp4 = tmp_path / "fly.mp4"
        assert main(["animate", str(res), "--out", str(mp4), "--frames", "3"]) == 0 and mp4.stat().st_size > 0
        mp4_case = []
    else:  # this machine has no ffmpeg: the .mp4 request is refused clearly
        mp4_case = [(["--out", str(tmp_path / "fly.mp4")], "needs ffmpeg")]
    for args, needle in mp4_case + [(["--out", str(tmp_path / "fly.avi")], "unknown animation format"),
                         (["--out", str(gif), "--fps", "0"], "--fps"),
                         (["--out", str(gif), "--frames", "0"], "--frames")]:
        proc = subprocess.run([sys.executable, "-m", "uavcvx", "animate", str(res), *args],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and needle in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    for bad, needle in [("missing.json", "does not exist"), ("not_a_result.json", "not a uavcvx solution")]:
        (tmp_path / "not_a_result.json").write_text("[]")
        proc = subprocess.run([sys.executable, "-m", "uavcvx", "animate", str(tmp_path / bad), "--out", str(gif)],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_progress_line_updates_in_place_on_a_terminal(tmp_path):
    """Without -v, a terminal gets one line rewritten in place (carriage returns), ended by a newline."""
    import os
    import pty

    toml = tmp_path / "s.toml"
    uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1).to_toml(toml)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "uavcvx", "solve", str(toml), "--max-iter", "3",
                             "--init", "circle"], stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(master)
    err = b"".join(chunks).decode()
    assert proc.returncode == 0
    assert err.count("\r") >= 2 and "iter " in err and err.rstrip(" ").endswith("\n")
    assert "objective" in proc.stdout.read()
