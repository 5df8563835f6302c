import json

import numpy as np
import pytest

import uavcvx
from uavcvx import ResultFileError, Solution
from uavcvx.init import initial_trajectory

from .conftest import small


def _feasible(sc):
    q = initial_trajectory(sc, "circle")
    p = np.full((sc.n_uavs, sc.n_slots), sc.p_max)
    a = np.zeros((sc.n_uavs, sc.n_users, sc.n_slots))
    a[0, 0] = 1.0
    return q, p, a


@pytest.mark.parametrize("field", ["periodicity", "speed", "collision", "power_min", "power_max",
                                   "schedule_min", "schedule_max", "uav_sum", "user_sum"])
def test_check_catches_each_violation(field):
    sc = small(n_users=3, n_uavs=2, period=10.0, d_min=100.0)
    q, p, a = _feasible(sc)
    assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
    if field == "periodicity":
        q[0, -1] += 1.0
    elif field == "speed":
        q[0, 3] += 3 * sc.max_step
    elif field == "collision":
        q[1] = q[0] + [50.0, 0.0]
    elif field == "power_min":
        p[0, 2] = -1e-3
    elif field == "power_max":
        p[1, 2] = sc.p_max * 1.01
    elif field == "schedule_min":
        a[1, 1, 1] = -0.01
    elif field == "schedule_max":
        a[1, 1, 1] = 1.01
    elif field == "uav_sum":
        a[1, :, 4] = 0.6
    elif field == "user_sum":
        a[:, 2, 5] = 0.6
    rep = uavcvx.check(sc, trajectory=q, power=p, schedule=a)
    assert not rep.ok
    assert getattr(rep, field) > 0
    assert field in rep.message


def test_check_shapes_and_nan():
    sc = small()
    q, p, a = _feasible(sc)
    assert not uavcvx.check(sc, trajectory=q[:, :-1], power=p, schedule=a).ok
    q[0, 0, 0] = np.nan
    assert not uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok


def test_save_load_round_trip_exact(tmp_path):
    sc = small(n_users=3, n_uavs=2, period=8.0)
    sol = uavcvx.solve(sc, "circular", "min")
    path = tmp_path / "r.json"
    sol.save(path)
    back = Solution.load(path)
    assert back.scenario == sc
    for name in ("trajectory", "power", "schedule", "user_rates"):
        np.testing.assert_array_equal(getattr(back, name), getattr(sol, name))
    assert back.objective == sol.objective
    assert back.options == json.loads(json.dumps(sol.options))
    assert len(back.history) == len(sol.history)
    assert uavcvx.check(back.scenario, back).ok


@pytest.mark.parametrize("damage", ["truncate", "garbage", "wrongshape", "missing", "notjson"])
def test_load_damaged_files(tmp_path, damage):
    sc = small(n_users=3, n_uavs=2, period=8.0)
    path = tmp_path / "r.json"
    uavcvx.solve(sc, "circular", "min").save(path)
    text = path.read_text()
    if damage == "truncate":
        path.write_text(text[: len(text) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\xff\xfe\x00garbage")
    elif damage == "wrongshape":
        d = json.loads(text)
        d["power"] = d["power"][:1]
        path.write_text(json.dumps(d))
    elif damage == "missing":
        d = json.loads(text)
        del d["trajectory"]
        path.write_text(json.dumps(d))
    else:
        path.write_text("[1, 2, 3]")
    with pytest.raises(ResultFileError):
        Solution.load(path)


def test_load_missing_file(tmp_path):
    with pytest.raises(ResultFileError, match="does not exist"):
        Solution.load(tmp_path / "none.json")


def test_atomic_save_leaves_old_file_on_failure(tmp_path, monkeypatch):
    sc = small(n_users=3, n_uavs=2, period=8.0)
    sol = uavcvx.solve(sc, "circular", "min")
    path = tmp_path / "r.json"
    sol.save(path)
    before = path.read_text()
    import os

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        sol.save(path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
