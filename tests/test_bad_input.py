"""The catalogue of bad inputs: each raises ScenarioError or a sibling UavcvxError naming the
field, from the library, and gives one line on stderr and exit code 2 from the CLI."""
import json
import os
import math
import subprocess
import sys

import numpy as np
import pytest

import uavcvx
from uavcvx.errors import OptionsError, ResultFileError, ScenarioError, UavcvxError

from .conftest import small

GOOD = "users = [[0.0, 0.0], [500.0, 100.0], [900.0, 800.0]]\nn_uavs = 2\nperiod = 10.0\n"
USERS = [[0.0, 0.0], [500.0, 100.0], [900.0, 800.0]]

# (id, scenario fields changed, needle in the message); each is also written to a TOML file
SCENARIO_CASES = [
    ("nan coordinate", {"users": [[0.0, math.nan], [1.0, 1.0]]}, "users"),
    ("infinite coordinate", {"users": [[0.0, math.inf], [1.0, 1.0]]}, "users"),
    ("wrong shape", {"users": [[0.0, 1.0, 2.0], [1.0, 1.0, 1.0]]}, "users"),
    ("no users", {"users": []}, "users"),
    ("no uavs", {"n_uavs": 0}, "n_uavs"),
    ("fractional uavs", {"n_uavs": 1.5}, "n_uavs"),
    ("zero altitude", {"altitude": 0.0}, "altitude"),
    ("negative altitude", {"altitude": -50.0}, "altitude"),
    ("zero period", {"period": 0.0}, "period"),
    ("negative period", {"period": -10.0}, "period"),
    ("zero speed", {"v_max": 0.0}, "v_max"),
    ("negative speed", {"v_max": -3.0}, "v_max"),
    ("zero power", {"p_max": 0.0}, "p_max"),
    ("negative power", {"p_max": -1.0}, "p_max"),
    ("nan noise", {"noise_dbm": math.nan}, "noise_dbm"),
    ("infinite noise", {"noise_dbm": math.inf}, "noise_dbm"),
    ("infinite gain", {"beta0_db": -math.inf}, "beta0_db"),
    ("too few slots", {"n_slots": 2}, "n_slots"),
    ("negative d_min", {"d_min": -1.0}, "d_min"),
    ("unreachable d_min", {"d_min": 1e7}, "d_min"),
    ("string count", {"n_uavs": "two"}, "n_uavs"),
]


def _toml_value(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _toml(fields):
    data = {"users": USERS, "n_uavs": 2, "period": 10.0}
    data.update(fields)
    return "".join(f"{k} = {_toml_value(v)}\n" for k, v in data.items())


def _cli(args, cwd):
    proc = subprocess.run([sys.executable, "-m", "uavcvx", *args], capture_output=True, text=True, cwd=cwd)
    return proc.returncode, proc.stderr


def _one_line_exit_2(args, cwd, needle):
    rc, err = _cli(args, cwd)
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err, err


@pytest.mark.parametrize("name,fields,needle", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_scenario_catalogue(name, fields, needle, tmp_path):
    kw = {"users": USERS, "n_uavs": 2, "period": 10.0}
    kw.update(fields)
    with pytest.raises(ScenarioError) as exc:
        uavcvx.Scenario(**kw)
    assert needle in str(exc.value)
    path = tmp_path / "bad.toml"
    path.write_text(_toml(fields))
    with pytest.raises(ScenarioError) as exc:
        uavcvx.Scenario.from_toml(path)
    assert needle in str(exc.value)
    _one_line_exit_2(["solve", str(path)], tmp_path, needle)


TOML_CASES = [
    ("malformed", "users = [[0, 0], [1, 1]\nn_uavs = 2\n", "TOML"),
    ("incomplete", "users = [[0, 0], [1, 1]]\nn_uavs = 2\n", "period"),
    ("empty", "", "users"),
    ("unknown field", GOOD + "colour = 'red'\n", "colour"),
    ("not a table", "users = 3\nn_uavs = 2\nperiod = 10.0\n", "users"),
]


@pytest.mark.parametrize("name,text,needle", TOML_CASES, ids=[c[0] for c in TOML_CASES])
def test_toml_catalogue(name, text, needle, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        uavcvx.Scenario.from_toml(path)
    assert needle in str(exc.value)
    _one_line_exit_2(["solve", str(path)], tmp_path, needle)


def test_toml_missing_or_a_directory(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        uavcvx.Scenario.from_toml(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError):
        uavcvx.Scenario.from_toml(tmp_path)
    _one_line_exit_2(["solve", str(tmp_path)], tmp_path, str(tmp_path))


OPTION_CASES = [
    ("unknown method", dict(method="gradient"), "method", ["--method", "gradient"], "--method"),
    ("unknown objective", dict(objective="max"), "objective", ["--objective", "max"], "--objective"),
    ("unknown init", dict(init="spiral"), "init", ["--init", "spiral"], "init"),
    ("unknown backend", dict(backend="mosek"), "backend", ["--backend", "mosek"], "--backend"),
    ("negative max_iter", dict(max_iter=-1), "max_iter", ["--max-iter", "-1"], "max-iter"),
    ("negative tol", dict(tol=-1.0), "tol", ["--tol", "-1"], "tol"),
    ("negative time limit", dict(time_limit=-5.0), "time_limit", ["--time-limit", "-5"], "time_limit"),
    ("bad init array shape", dict(init=np.zeros((2, 3, 2))), "init", None, None),
    ("nan init array", dict(init=np.full((2, 20, 2), np.nan)), "init", None, None),
    ("infeasible init array", dict(init=np.zeros((2, 20, 2))), "init", None, None),
    ("not a scenario", dict(scenario={"users": USERS}), "scenario", None, None),
    ("power_control not a bool", dict(power_control="yes"), "power_control", None, None),
    ("unknown trajectory model", dict(trajectory_model="cached"), "trajectory_model",
     ["--trajectory-model", "cached"], "--trajectory-model"),
]


@pytest.mark.parametrize("name,kw,needle,args,cli_needle", OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_option_catalogue(name, kw, needle, args, cli_needle, tmp_path):
    kw = dict(kw)
    sc = kw.pop("scenario", uavcvx.Scenario(USERS, 2, 10.0))
    with pytest.raises(UavcvxError) as exc:
        uavcvx.solve(sc, **kw)
    assert isinstance(exc.value, (ScenarioError, OptionsError))
    assert needle in str(exc.value)
    if args is not None:
        path = tmp_path / "s.toml"
        path.write_text(GOOD)
        _one_line_exit_2(["solve", str(path), *args], tmp_path, cli_needle)


RESULT_CASES = [
    ("missing", None, "does not exist"),
    ("empty", "", "r.json"),
    ("truncated", "TRUNCATE", "r.json"),
    ("not json", "hello", "r.json"),
    ("wrong json", "[1, 2, 3]", "r.json"),
    ("missing field", "DROP", "r.json"),
    ("binary", b"\x00\xff\xfe", "r.json"),
]


@pytest.mark.parametrize("name,content,needle", RESULT_CASES, ids=[c[0] for c in RESULT_CASES])
def test_result_file_catalogue(name, content, needle, tmp_path):
    path = tmp_path / "r.json"
    if content in ("TRUNCATE", "DROP"):
        sc = uavcvx.Scenario(USERS, 2, 10.0)
        uavcvx.solve(sc, "static", max_iter=1).save(path)
        text = path.read_text()
        if content == "TRUNCATE":
            path.write_text(text[: len(text) // 2])
        else:
            data = json.loads(text)
            data.pop("trajectory")
            path.write_text(json.dumps(data))
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ResultFileError) as exc:
        uavcvx.Solution.load(path)
    assert needle in str(exc.value)
    _one_line_exit_2(["check", str(path)], tmp_path, needle)


def test_catalogue_size():
    assert len(SCENARIO_CASES) + len(TOML_CASES) + len(OPTION_CASES) + len(RESULT_CASES) + 1 >= 20


@pytest.mark.parametrize("text,needle", [
    ("[clarabel]\ntol_gap_abz = 1e-7\n", "unknown setting 'tol_gap_abz'"),
    ("[clarabel]\nmax_iter = 'many'\n", "max_iter must be a int"),
    ("[clarabel]\nmax_iter = 1.5\n", "max_iter must be a int"),
    ("[osqp]\npolishing = 1\n", "polishing must be a bool"),
    ("[ipopt_full]\nmax_iters = 10\n", "unknown setting 'max_iters'"),
    ("[ipopt_full]\nmax_iter = 1.5\n", "max_iter must be a int"),
    ("[gurobi]\nthreads = 2\n", "unknown solver profile [gurobi]"),
    ("[clarabel\n", "cannot be read"),
])
def test_bad_profiles_file_refused(tmp_path, monkeypatch, text, needle):
    """A typo in the solver profiles is an OptionsError naming it, not a fault on every call."""
    from uavcvx import profiles

    path = tmp_path / "profiles.toml"
    path.write_text(text)
    monkeypatch.setenv("UAVCVX_PROFILES", str(path))
    monkeypatch.setattr(profiles, "_cache", None)
    with pytest.raises(uavcvx.OptionsError) as exc:
        uavcvx.solve(small(), "sca", init="circle", max_iter=1)
    assert needle in str(exc.value) and str(path) in str(exc.value)
    monkeypatch.setattr(profiles, "_cache", None)
    out = subprocess.run([sys.executable, "-m", "uavcvx", "solve", "--max-iter", "1"], capture_output=True,
                         text=True, env={**os.environ, "UAVCVX_PROFILES": str(path)}, timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr


@pytest.mark.parametrize("block", ["trajectory", "power"])
@pytest.mark.parametrize("model", ["direct", "cvxpy"])
def test_bad_per_call_solver_options_refused(block, model):
    sc = small(n_users=3, n_uavs=2, period=6.0)
    q = uavcvx.initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    cls = uavcvx.SCATrajectoryBlock if block == "trajectory" else uavcvx.SCAPowerBlock
    radius = 50.0 if block == "trajectory" else 0.3
    with pytest.raises(uavcvx.OptionsError, match="unknown setting 'max_iters'"):
        cls(sc, "min", model=model).solve(q, p, a, radius, options={"max_iters": 5})
    with pytest.raises(uavcvx.OptionsError, match="tol_feas must be a float"):
        cls(sc, "min", model=model).solve(q, p, a, radius, options={"tol_feas": "tight"})


def test_a_scenario_too_large_for_memory_is_refused_with_its_size():
    """Two million slots: the solve refuses before building anything (no process abort)."""
    from uavcvx.errors import OptionsError

    sc = uavcvx.Scenario.random(3, 3, 1_000_000.0, rng=1)
    assert sc.n_slots == 2_000_000
    with pytest.raises(OptionsError, match=r"too large.*N = 2000000.*GB"):
        uavcvx.solve(sc)
    with pytest.raises(OptionsError, match="too large"):
        uavcvx.solve(sc, "nonconvex")


def test_memory_limit_option():
    from uavcvx.errors import OptionsError
    from uavcvx.sizing import estimate_memory

    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=1)
    need = estimate_memory(sc, "sca") / 1e9
    with pytest.raises(OptionsError, match="memory_limit=0.1 GB"):
        uavcvx.solve(sc, max_iter=1, memory_limit=0.1)
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=1, memory_limit=2 * need)
    assert uavcvx.check(sc, sol).ok
    # the NLP needs more per link than sca, and grows with M
    big = uavcvx.Scenario.random(4, 3, 10.0, side=800.0, rng=1)
    assert estimate_memory(big, "nonconvex") > estimate_memory(big, "sca")
    for bad in (0, -1.0, "4", True):
        with pytest.raises(OptionsError, match="memory_limit"):
            uavcvx.solve(sc, max_iter=1, memory_limit=bad)
