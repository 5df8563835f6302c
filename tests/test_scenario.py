import math

import numpy as np
import pytest

import uavcvx
from uavcvx import Scenario, ScenarioError

USERS = [[0.0, 0.0], [500.0, 0.0]]


@pytest.mark.parametrize("field,value", [
    ("users", [[0.0, np.nan]]), ("users", [[0.0, np.inf]]), ("users", np.zeros((3, 3))),
    ("users", np.zeros((0, 2))), ("users", "abc"), ("n_uavs", 0), ("n_uavs", 1.5),
    ("n_uavs", True), ("period", 0.0), ("period", -5.0), ("period", math.inf),
    ("n_slots", 2), ("altitude", 0.0), ("altitude", -100.0), ("v_max", 0.0), ("v_max", -1.0),
    ("d_min", -1.0), ("p_max", 0.0), ("p_max", -0.1), ("noise_dbm", math.nan),
    ("beta0_db", math.inf), ("d_min", 1e9),
])
def test_bad_fields_raise_named_error(field, value):
    kw = dict(users=USERS, n_uavs=2, period=10.0)
    kw[field] = value
    with pytest.raises(ScenarioError) as exc:
        Scenario(**kw)
    assert field in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_defaults_and_derived():
    sc = Scenario(USERS, 1, 30.0)
    assert sc.n_slots == 60
    assert sc.slot_length == pytest.approx(0.5)
    assert sc.max_step == pytest.approx(25.0)
    assert sc.noise == pytest.approx(1e-14)
    assert sc.beta0 == pytest.approx(1e-6)
    # README, Model: log2(1 + P beta0 / (H^2 sigma^2)) = log2(1 + 1e3)
    assert sc.hover_rate == pytest.approx(np.log2(1001.0))
    six = Scenario(np.zeros((6, 2)) + np.arange(6)[:, None], 1, 30.0)
    assert six.upper_bound == pytest.approx(1.6612, abs=1e-4)


def test_toml_round_trip(tmp_path):
    sc = Scenario.random(5, 2, 20.0, rng=3, d_min=50.0, altitude=120.0)
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    back = Scenario.from_toml(path)
    assert back == sc
    np.testing.assert_array_equal(back.users, sc.users)


@pytest.mark.parametrize("text,needle", [
    ("n_uavs = 2\nperiod = 10.0\n", "users"),
    ("users = [[0, 0]]\nn_uavs = 2\nperiod = 10.0\ncolour = 1\n", "colour"),
    ("users = [[0, 0]\n", "TOML"),
    ("users = [[0, 0]]\nn_uavs = 'two'\nperiod = 10.0\n", "n_uavs"),
])
def test_bad_toml(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_toml(path)
    assert needle in str(exc.value)


def test_missing_toml(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        Scenario.from_toml(tmp_path / "nope.toml")


def test_random_is_seeded():
    a = Scenario.random(6, 3, 90.0, rng=1)
    b = Scenario.random(6, 3, 90.0, rng=np.random.default_rng(1))
    assert a == b
    assert uavcvx.default_scenario() == uavcvx.default_scenario()
