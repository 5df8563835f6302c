"""The sweep runner: rows complete and unique after a kill, resume, Dask = local."""
import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import uavcvx
from uavcvx.sweep import CORE_FIELDS, Case, read_rows, run_sweep


def _cases(n=6):
    out = []
    for i in range(n):
        sc = uavcvx.Scenario.random(3, 1 + i % 2, 10.0, rng=i)
        out.append(Case(scenario=sc.to_dict(), method="circular" if i % 3 else "static", max_iter=3,
                        tags={"layout": i}))
    return out


def _key(rows):
    return {r["case_id"]: (r["objective"], r["iterations"], r["feasible"], r["history"], r["statuses"])
            for r in rows}


def _all_lines_complete(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    width = len(rows[0])
    return all(len(r) == width for r in rows)


def test_rows_and_sidecar(tmp_path):
    out = tmp_path / "s.csv"
    rows = run_sweep(_cases(3), out, workers=0, progress=False, config={"what": "test"})
    assert len(rows) == 3
    assert all(r["feasible"] == "True" and r["error"] == "" for r in rows)
    header = next(csv.reader(open(out)))
    assert header[:len(CORE_FIELDS)] == CORE_FIELDS and "layout" in header
    import json
    meta = json.loads(open(str(out) + ".json").read())
    assert meta["n_cases"] == 3 and meta["n_done"] == 3 and meta["config"] == {"what": "test"}
    assert meta["versions"]["cvxpy"] and len(meta["cases"]) == 3
    # a second run computes nothing and returns the same rows
    again = run_sweep(_cases(3), out, workers=0, progress=False)
    assert _key(again) == _key(rows)
    assert len(read_rows(out)) == 3


def test_sidecar_keeps_every_run(tmp_path):
    """A resumed sweep appends its run to the sidecar's ``runs``; the earlier runs stay, each
    with the rows it found and left, and an old sidecar without ``runs`` becomes one entry."""
    import json
    out = tmp_path / "s.csv"
    run_sweep(_cases(2), out, workers=0, progress=False)
    side = tmp_path / "s.csv.json"
    meta = json.loads(side.read_text())
    assert [(r["rows_before"], r["rows_after"]) for r in meta["runs"]] == [(0, 2)]
    # an older sidecar: one commit and time, no runs
    old = {k: v for k, v in meta.items() if k != "runs"}
    old.update(git_commit="abc", started="2026-01-01T00:00:00+0000")
    side.write_text(json.dumps(old))
    run_sweep(_cases(4), out, workers=0, progress=False)
    runs = json.loads(side.read_text())["runs"]
    assert runs[0]["git_commit"] == "abc" and runs[0]["rows_after"] == 2
    assert (runs[1]["rows_before"], runs[1]["rows_after"]) == (2, 4)
    run_sweep(_cases(4), out, workers=0, progress=False)
    runs = json.loads(side.read_text())["runs"]
    assert len(runs) == 3 and (runs[2]["rows_before"], runs[2]["rows_after"]) == (4, 4)
    assert runs[0]["started"] == "2026-01-01T00:00:00+0000"


def test_partial_last_line_is_repaired(tmp_path):
    out = tmp_path / "s.csv"
    ref = run_sweep(_cases(4), out, workers=0, progress=False)
    text = out.read_text()
    lines = text.splitlines(keepends=True)
    # a kill during the last write: half a line left behind
    out.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])
    assert len(read_rows(out)) == 3
    rows = run_sweep(_cases(4), out, workers=0, progress=False)
    assert _key(rows) == _key(ref)
    assert _all_lines_complete(out)
    assert len(out.read_text().splitlines()) == 5


def _signal_mid_sweep(tmp_path, out, workers, sig):
    """Run an 8-case sweep in a child process, send it ``sig`` once 2 rows are written, and
    return its exit code."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(os.path.dirname(os.path.dirname(__file__)))!r})
        from tests.test_sweep import _cases
        from uavcvx.sweep import run_sweep
        if __name__ == "__main__":  # spawned workers import this file too
            run_sweep(_cases(8), {str(out)!r}, workers={workers}, progress=False)
    """))
    proc = subprocess.Popen([sys.executable, str(script)])
    try:
        deadline = time.time() + 240
        while time.time() < deadline:
            if out.exists() and len(read_rows(out)) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(sig)
        return proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_resume_after_kill(tmp_path):
    """A sweep process killed (SIGKILL) mid-run and run again: every case exactly once, whole."""
    out = tmp_path / "s.csv"
    _signal_mid_sweep(tmp_path, out, 0, signal.SIGKILL)
    before = read_rows(out)
    assert 2 <= len(before) < 8, "the kill should land mid-sweep"
    rows = run_sweep(_cases(8), out, workers=0, progress=False)
    ids = [r["case_id"] for r in read_rows(out)]
    assert len(ids) == 8 and len(set(ids)) == 8
    assert {r["case_id"] for r in rows} == {c.case_id for c in _cases(8)}
    assert _all_lines_complete(out)
    # the rows written before the kill are kept unchanged
    assert all(_key([r]) == _key([n for n in rows if n["case_id"] == r["case_id"]]) for r in before)
    ref = run_sweep(_cases(8), tmp_path / "ref.csv", workers=0, progress=False)
    assert {k: v[:4] for k, v in _key(rows).items()} == {k: v[:4] for k, v in _key(ref).items()}


def test_sigterm_closes_cleanly(tmp_path):
    """SIGTERM mid-sweep (local worker processes): the process exits promptly, every line is
    whole, and the sidecar's n_done equals the rows written."""
    import json
    out = tmp_path / "s.csv"
    rc = _signal_mid_sweep(tmp_path, out, 2, signal.SIGTERM)
    rows = read_rows(out)
    assert rc == 128 + signal.SIGTERM
    assert 2 <= len(rows) < 8, "the signal should land mid-sweep"
    assert _all_lines_complete(out)
    meta = json.loads(open(str(out) + ".json").read())
    assert meta["n_done"] == len(rows) and meta["n_cases"] == 8


def test_local_processes_match_in_process(tmp_path):
    a = run_sweep(_cases(4), tmp_path / "a.csv", workers=0, progress=False)
    b = run_sweep(_cases(4), tmp_path / "b.csv", workers=2, progress=False)
    assert _key(a) == _key(b)


def test_dask_matches_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = run_sweep(_cases(4), tmp_path / "local.csv", workers=0, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = run_sweep(_cases(4), tmp_path / "dask.csv", scheduler=cluster.scheduler_address, progress=False)
    assert _key(dask) == _key(local)


def test_duplicate_cases_rejected(tmp_path):
    c = _cases(1)[0]
    with pytest.raises(uavcvx.errors.OptionsError):
        run_sweep([c, c], tmp_path / "s.csv", workers=0, progress=False)


def test_other_sweep_file_refused(tmp_path):
    out = tmp_path / "s.csv"
    out.write_text("a,b\n1,2\n")
    with pytest.raises(uavcvx.errors.OptionsError, match="columns differ"):
        run_sweep(_cases(1), out, workers=0, progress=False)


def test_error_recorded_not_raised(tmp_path):
    sc = uavcvx.Scenario.random(3, 1, 10.0, rng=0).to_dict()
    bad = Case(scenario=sc, method="sca", init="nonexistent")
    rows = run_sweep([bad], tmp_path / "s.csv", workers=0, progress=False)
    assert rows[0]["feasible"] == "False" and "init" in rows[0]["error"]


def test_portfolio_cases_record_the_winner_and_resume_an_older_csv(tmp_path):
    """A sweep that races starts gets a start_winner column; a CSV written before that column
    existed is resumed with its own columns (no error, no column added)."""
    sc = uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1).to_dict()
    plain = Case(scenario=sc, method="sca", init="circle", max_iter=1)
    race = Case(scenario=sc, method="sca", init="portfolio", max_iter=1)
    out = tmp_path / "new.csv"
    rows = run_sweep([plain, race], out, workers=0, progress=False)
    header = next(csv.reader(open(out)))
    assert "start_winner" in header
    by = {r["init"]: r for r in rows}
    assert by["portfolio"]["start_winner"] in ("circle", "kmeans", "kmeans_circles", "hover_tour")
    assert by["circle"]["start_winner"] == ""
    old = tmp_path / "old.csv"
    run_sweep([plain], old, workers=0, progress=False)
    before = next(csv.reader(open(old)))
    assert "start_winner" not in before
    rows = run_sweep([plain, race], old, workers=0, progress=False)
    assert next(csv.reader(open(old))) == before and len(read_rows(old)) == 2
    assert all(r["feasible"] == "True" for r in rows)


def test_a_coarse_to_fine_case_records_the_coarse_race_winner(tmp_path):
    """With ``coarsen`` the race is the coarse run's; its winner still reaches the row."""
    sc = uavcvx.Scenario.random(4, 2, 20.0, side=800.0, rng=3).to_dict()
    race = Case(scenario=sc, method="sca", init="portfolio", max_iter=2, options={"coarsen": 2})
    (row,) = run_sweep([race], tmp_path / "c.csv", workers=0, progress=False)
    sol = uavcvx.solve(uavcvx.Scenario.from_dict(sc), "sca", init="portfolio", max_iter=2, coarsen=2)
    assert sol.options["coarse"]["applied"] and "portfolio" not in sol.options
    assert row["start_winner"] == sol.race["winner"] != ""
    assert row["feasible"] == "True"


def test_second_sweep_on_the_same_csv_refused_and_stale_lock_taken_over(tmp_path):
    import json

    out = tmp_path / "s.csv"
    code = textwrap.dedent(f"""
        import uavcvx
        from uavcvx.sweep import Case, run_sweep
        cases = [Case(scenario=uavcvx.Scenario.random(6, 3, 40.0, rng=i).to_dict(), method="sca",
                      init="circle", max_iter=60) for i in range(3)]
        run_sweep(cases, {str(out)!r}, workers=0, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        lock = tmp_path / "s.csv.lock"
        for _ in range(300):
            if lock.exists():
                break
            time.sleep(0.1)
        assert lock.exists()
        with pytest.raises(uavcvx.errors.OptionsError, match="another sweep"):
            run_sweep(_cases(1), out, workers=0, progress=False)
    finally:
        proc.kill()
        proc.wait()
    # the killed sweep left its lock behind: it is stale and taken over
    assert lock.exists() and json.loads(lock.read_text())["pid"] == proc.pid
    other = tmp_path / "t.csv"
    (tmp_path / "t.csv.lock").write_text(json.dumps({"pid": proc.pid, "host": os.uname().nodename}))
    rows = run_sweep(_cases(2), other, workers=0, progress=False)
    assert len(rows) == 2 and not (tmp_path / "t.csv.lock").exists()


def test_dask_worker_killed_mid_sweep_each_case_once(tmp_path):
    """A Dask worker killed while it runs a case: the case is run again elsewhere, and every
    case's row is in the CSV exactly once."""
    distributed = pytest.importorskip("distributed")
    import threading

    cases = [Case(scenario=uavcvx.Scenario.random(5, 2, 20.0, rng=i).to_dict(), method="sca", init="circle",
                  max_iter=8, tags={"i": i}) for i in range(8)]
    out = tmp_path / "dask.csv"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        killed = []

        def killer():
            with distributed.Client(cluster.scheduler_address) as client:
                for _ in range(600):
                    busy = [w for w, tasks in client.processing().items() if tasks]
                    if busy and out.exists() and len(read_rows(out)) >= 1:
                        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
                    time.sleep(0.1)

        t = threading.Thread(target=killer)
        t.start()
        rows = run_sweep(cases, out, scheduler=cluster.scheduler_address, progress=False)
        t.join()
    assert killed, "no worker was killed while busy"
    ids = [r["case_id"] for r in csv.DictReader(open(out))]
    assert sorted(ids) == sorted(c.case_id for c in cases)  # each exactly once
    assert all(r["feasible"] == "True" for r in rows)


def test_a_case_without_the_joint_step_keeps_the_identity_of_the_rows_made_before_it():
    """Rows made before the joint trajectory-power step existed ran [23]'s steps: a case with
    ``joint_step=False`` hashes as such a case did; the joint step (None, True) is a new case."""
    sc = uavcvx.Scenario.random(3, 2, 4.0, side=600.0, rng=0).to_dict()
    before = Case(scenario=sc, init="circle", options={"tol": 1e-4})
    off = Case(scenario=sc, init="circle", options={"joint_step": False, "tol": 1e-4})
    assert off.case_id == before.case_id
    ids = {Case(scenario=sc, init="circle", options={"joint_step": j, "tol": 1e-4}).case_id for j in (None, True)}
    assert len(ids) == 2 and before.case_id not in ids
    from studies import _common
    case = _common.case(0, 3, 2, 4.0, "sca")
    assert case.options["joint_step"] is False
    assert _common.case(0, 3, 2, 4.0, "sca", options={"joint_step": None}).options["joint_step"] is None
    assert "joint_step" not in _common.case(0, 3, 2, 4.0, "nonconvex").options


def test_the_progress_line_moves_while_cases_run_and_estimates_the_time_left():
    import io
    from uavcvx.sweep import _Progress
    stream = io.StringIO()
    bar = _Progress(10, 4, stream, period=0.01)
    bar.show(2)
    deadline = time.monotonic() + 30
    while stream.getvalue().count("\r") < 4 and time.monotonic() < deadline:
        time.sleep(0.01)
    # the ticker redrew the line by itself, with the running count last shown
    assert stream.getvalue().count("\r") >= 4
    assert stream.getvalue().rsplit("\r", 1)[1].startswith("[")
    assert "4/10 done, 2 running, 4 left" in bar.line()
    # no estimate before a case of this run has finished (the 4 done came from an earlier run)
    assert "to go" not in bar.line()
    bar.done += 2
    bar.t0 -= 100.0  # as if the run had started 100 s ago
    text = bar.line()
    assert "6/10 done" in text and "s to go" in text
    seconds = float(text.split(", ")[-2].split()[0])
    to_go = float(text.split("about ")[1].split()[0])
    # 2 cases in about 100 s, 4 left: about twice as long again
    assert seconds == pytest.approx(100, abs=2)
    assert to_go == pytest.approx(2 * seconds, abs=2)
    bar.finish()
    assert stream.getvalue().endswith("\n")
    assert not bar._ticker.is_alive()
    written = len(stream.getvalue())
    time.sleep(0.05)
    assert len(stream.getvalue()) == written


def test_a_silent_progress_line_starts_no_thread():
    from uavcvx.sweep import _Progress
    bar = _Progress(3, 0, None)
    assert bar._ticker is None
    bar.show(1)
    bar.finish()


def test_benchmark_csv_sidecar_records_each_run_with_its_versions(tmp_path):
    """A benchmark's own CSV (``solvers._csv.append_row``) gets a sidecar like a sweep's: one
    entry per process that wrote rows, with the installed versions, the commit and the rows
    before and after; a rewrite from the header (``fresh``) drops the earlier entries."""
    from importlib import metadata

    from solvers import _csv

    path = tmp_path / "bench.csv"
    _csv._RUNS.clear()
    for i in range(3):
        _csv.append_row(path, ["a", "b"], {"a": i, "b": 2 * i})
    meta = json.loads((tmp_path / "bench.csv.json").read_text())
    assert meta["csv"] == "bench.csv" and len(meta["runs"]) == 1
    run = meta["runs"][0]
    assert (run["rows_before"], run["rows_after"]) == (0, 3)
    assert run["versions"]["numpy"] == metadata.version("numpy")
    assert run["versions"]["sklearn"] == metadata.version("scikit-learn")
    assert run["git_commit"]
    _csv._RUNS.clear()  # a second process resumes the file
    _csv.append_row(path, ["a", "b"], {"a": 3, "b": 6})
    runs = json.loads((tmp_path / "bench.csv.json").read_text())["runs"]
    assert [(r["rows_before"], r["rows_after"]) for r in runs] == [(0, 3), (3, 4)]
    assert runs[0] == run
    _csv._RUNS.clear()  # a third rewrites it from its header
    path.write_text("a,b\n1,2\n")
    _csv.record_run(path, fresh=True)
    runs = json.loads((tmp_path / "bench.csv.json").read_text())["runs"]
    assert [(r["rows_before"], r["rows_after"]) for r in runs] == [(0, 1)]
    _csv._RUNS.clear()


def test_checkout_commit_names_the_commit_and_marks_changes(tmp_path):
    """One helper names a checkout's commit for the sweeps ("+dirty", full hash) and the benchmarks
    ("+changes", short hash, "?" outside a checkout)."""
    from solvers._csv import checkout_commit as bench_commit
    from uavcvx.sweep import checkout_commit

    outside = tmp_path / "plain"
    outside.mkdir()
    assert checkout_commit(outside) is None and bench_commit(outside) == "?"
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    subprocess.run(git + ["init", "-q"], cwd=repo, check=True)
    (repo / "a.txt").write_text("one\n")
    subprocess.run(git + ["add", "a.txt"], cwd=repo, check=True)
    subprocess.run(git + ["commit", "-q", "-m", "first"], cwd=repo, check=True)
    full = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip()
    assert checkout_commit(repo) == full and len(full) == 40
    short = bench_commit(repo)
    assert full.startswith(short) and 4 <= len(short) < 40
    (repo / "untracked.txt").write_text("not tracked\n")  # untracked files are no change
    assert checkout_commit(repo) == full
    (repo / "a.txt").write_text("two\n")
    assert checkout_commit(repo) == full + "+dirty" and bench_commit(repo) == short + "+changes"
