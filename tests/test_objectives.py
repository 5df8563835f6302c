"""Objectives as objects: the registry, the weighted objectives' known answers, derivatives,
and a new objective added as one class plus its registration."""
import numpy as np
import pytest

import uavcvx
from uavcvx import objectives
from uavcvx.objectives import LinearObjective, get_objective, register


def _hover_scenario(weights=None):
    # one UAV, three users: the static (hover) start keeps the UAV at one point
    users = [[0.0, 0.0], [300.0, 0.0], [0.0, 500.0]]
    return uavcvx.Scenario(users=users, n_uavs=1, period=10.0, weights=weights)


def test_registry_names_and_unknown_name():
    assert set(uavcvx.OBJECTIVES) >= {"min", "mean", "pf", "weighted-min", "weighted-sum"}
    with pytest.raises(uavcvx.OptionsError, match="objective"):
        get_objective("max-mean")
    with pytest.raises(uavcvx.OptionsError, match="objective"):
        uavcvx.solve(_hover_scenario(), "static", "sum-rate")


def test_values_from_rates():
    r = np.array([1.0, 2.0, 4.0])
    w = np.array([2.0, 1.0, 4.0])
    assert get_objective("min", w).value(r) == 1.0  # weights ignored
    assert get_objective("weighted-min", w).value(r) == pytest.approx(0.5)
    assert get_objective("weighted-sum", w).value(r) == pytest.approx(2 + 2 + 16)
    assert get_objective("mean").value(r) == pytest.approx(7 / 3)
    assert get_objective("pf").value(r) == pytest.approx(np.log(8.0))
    assert get_objective("pf").value([1.0, 0.0]) == -np.inf


@pytest.mark.parametrize("name", ["mean", "pf", "weighted-sum"])
def test_gradient_and_curvature_against_finite_differences(name):
    rng = np.random.default_rng(3)
    w = rng.uniform(0.5, 2.0, 4)
    obj = get_objective(name, w)
    r = rng.uniform(0.5, 3.0, 4)
    h = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (obj.value(r + e) - obj.value(r - e)) / (2 * h)
        assert obj.gradient(r)[k] == pytest.approx(fd, rel=1e-6)
        fd2 = (obj.value(r + e) - 2 * obj.value(r) + obj.value(r - e)) / h**2
        assert obj.curvature(r)[k] == pytest.approx(fd2, rel=1e-3, abs=1e-3)


@pytest.mark.parametrize("bad", [[1.0, 0.0, 1.0], [1.0, -2.0, 1.0], [1.0, np.nan, 1.0],
                                 [1.0, np.inf, 1.0], [1.0, 1.0]])
def test_bad_weights_raise_scenario_error(bad):
    with pytest.raises(uavcvx.ScenarioError, match="weights"):
        _hover_scenario(bad)


def test_weights_round_trip_through_toml(tmp_path):
    sc = _hover_scenario([2.0, 1.0, 0.5])
    sc.to_toml(tmp_path / "s.toml")
    back = uavcvx.Scenario.from_toml(tmp_path / "s.toml")
    assert np.array_equal(back.weights, sc.weights) and back == sc
    assert "weights" not in _hover_scenario().to_dict()  # default: the file stays as before


def test_weighted_min_with_equal_weights_is_max_min():
    sc = uavcvx.Scenario.random(4, 2, 8.0, side=800.0, rng=5)
    a = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=4)
    b = uavcvx.solve(sc, "sca", "weighted-min", init="circle", max_iter=4)
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    # equal weights 3: the same design, every value divided by 3 (up to solver tolerance)
    c = uavcvx.solve(sc.replace(weights=[3.0] * 4), "sca", "weighted-min", init="circle", max_iter=4)
    assert 3 * c.objective == pytest.approx(a.objective, rel=1e-3)
    assert uavcvx.check(sc, c).ok


def test_weighted_min_schedule_follows_the_weights_exactly():
    """One hovering UAV: R_k = r_k t_k with sum t_k <= 1, so the weighted max-min schedule gives
    R_k = w_k eta with eta = 1 / sum_k (w_k / r_k) (every user binding)."""
    w = np.array([2.0, 1.0, 1.0])
    sc = _hover_scenario(w)
    sol = uavcvx.solve(sc, "static", "weighted-min")
    link = uavcvx.rates(sc, sol.trajectory, sol.power)[0, :, 0]  # r_k, the same in every slot
    eta = 1.0 / np.sum(w / link)
    assert sol.user_rates == pytest.approx(w * eta, rel=1e-6)
    assert sol.objective == pytest.approx(eta, rel=1e-6)
    assert uavcvx.check(sc, sol).ok


def test_weighted_min_sca_serves_rates_in_the_weights_ratio():
    w = np.array([2.0, 1.0, 1.0, 1.0])
    sc = uavcvx.Scenario.random(4, 1, 12.0, side=800.0, rng=7, weights=w)
    sol = uavcvx.solve(sc, "sca", "weighted-min", init="circle", max_iter=8)
    assert uavcvx.check(sc, sol).ok
    ratio = sol.user_rates / w
    assert ratio == pytest.approx(np.full(4, ratio.min()), rel=1e-4)
    plain = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=8)
    assert sol.user_rates[0] > plain.user_rates[0]  # the priority user gets more


def test_weighted_sum_with_unit_weights_is_k_times_mean():
    sc = uavcvx.Scenario.random(4, 2, 8.0, side=800.0, rng=6)
    q = uavcvx.initial_trajectory(sc, "circle")
    a_mean, r_mean = uavcvx.optimize_schedule(sc, q, objective="mean")
    a_sum, r_sum = uavcvx.optimize_schedule(sc, q, objective="weighted-sum")
    assert np.array_equal(a_mean, a_sum) and r_sum.objective == pytest.approx(4 * r_mean.objective, rel=1e-12)
    mean = uavcvx.solve(sc, "sca", "mean", init="circle", max_iter=4)
    wsum = uavcvx.solve(sc, "sca", "weighted-sum", init="circle", max_iter=4)
    assert wsum.objective == pytest.approx(4 * mean.objective, rel=1e-4)
    assert uavcvx.check(sc, wsum).ok
    # both on the direct cone programs (a weighted sum's cost vector once failed to assemble,
    # so every call went on to the CVXPY model)
    for sol in (mean, wsum):
        att = [a for r in sol.history[1:] for b in ("trajectory", "power") for a in r["blocks"][b]["attempts"]]
        assert att and all(a["extras"]["direct"] and "direct_status" not in a["extras"] for a in att)


def test_weighted_sum_assignment_uses_the_weights():
    """Schedule by weighted assignment: equals the MILP optimum of the weighted sum."""
    sc = uavcvx.Scenario.random(4, 2, 5.0, side=800.0, rng=9, weights=[5.0, 1.0, 1.0, 0.2])
    q = uavcvx.initial_trajectory(sc, "circle")
    a, res = uavcvx.optimize_schedule(sc, q, objective="weighted-sum")
    _, exact = uavcvx.integer_schedule(sc, q, objective="weighted-sum")
    assert res.objective == pytest.approx(exact.objective, rel=1e-7)


@pytest.mark.parametrize("method,backend", [("sca", "osqp"), ("nonconvex", "clarabel")])
@pytest.mark.parametrize("objective", ["weighted-min", "weighted-sum"])
def test_weighted_objectives_monotone_and_feasible(method, backend, objective):
    sc = uavcvx.Scenario.random(3, 2, 5.0, side=800.0, rng=4, weights=[1.5, 1.0, 0.5])
    sol = uavcvx.solve(sc, method, objective, init="circle", backend=backend, max_iter=2)
    assert uavcvx.check(sc, sol).ok
    objs = [h["objective"] for h in sol.history]
    assert all(b >= a - 1e-12 for a, b in zip(objs, objs[1:]))
    assert sol.objective == pytest.approx(sc.objective(objective).value(sol.user_rates))


@pytest.fixture
def doubled_sum():
    """A new objective: one class and its registration (removed again after the test)."""

    @register
    class DoubledSum(LinearObjective):
        name, label = "test-doubled-sum", "doubled sum"

        def scales(self, k):
            return np.full(k, 2.0)

    yield DoubledSum
    del objectives.OBJECTIVES["test-doubled-sum"]


def test_a_new_objective_is_one_class_and_its_registration(doubled_sum):
    sc = uavcvx.Scenario.random(4, 2, 6.0, side=800.0, rng=8)
    new = uavcvx.solve(sc, "sca", "test-doubled-sum", init="circle", max_iter=3)
    ref = uavcvx.solve(sc, "sca", "weighted-sum", init="circle", max_iter=3)
    assert new.objective == pytest.approx(2 * ref.objective, rel=1e-4)
    assert uavcvx.check(sc, new).ok
