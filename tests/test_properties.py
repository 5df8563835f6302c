"""Property-based tests (hypothesis) on random small scenarios, across the parameters' valid
ranges including extremes (users up to 50 km apart, H = 10 m and 1000 m, tiny P_max): every
method returns a solution that passes check, a non-decreasing history, and an objective no
higher than the upper bound of the README's Model section."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import uavcvx
from uavcvx import ScenarioError


@st.composite
def scenarios(draw, max_uavs=3, max_slots=60):
    k = draw(st.integers(1, 8))
    m = draw(st.integers(1, max_uavs))
    n = draw(st.integers(10, max_slots))
    side = draw(st.sampled_from([50.0, 500.0, 2000.0, 50000.0]))
    layout = draw(st.sampled_from(["uniform", "two_groups", "stacked"]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
    if layout == "uniform":
        users = rng.uniform(0.0, side, (k, 2))
    elif layout == "two_groups":  # two clusters `side` apart (50 km at the extreme)
        users = rng.uniform(0.0, 100.0, (k, 2)) + np.where(np.arange(k)[:, None] % 2, [side, 0.0], [0.0, 0.0])
    else:  # several users at (almost) the same spot
        users = np.repeat(rng.uniform(0.0, side, (1, 2)), k, axis=0) + rng.uniform(0, 1e-3, (k, 2))
    fields = dict(
        period=draw(st.floats(5.0, 300.0)),
        n_slots=n,
        altitude=draw(st.sampled_from([10.0, 100.0, 1000.0])),
        v_max=draw(st.sampled_from([1.0, 20.0, 50.0, 150.0])),
        d_min=draw(st.sampled_from([0.0, 10.0, 100.0, 500.0])),
        p_max=draw(st.sampled_from([1e-9, 1e-4, 0.1, 10.0])),
        noise_dbm=draw(st.sampled_from([-130.0, -110.0, -80.0])),
        beta0_db=draw(st.sampled_from([-60.0, -30.0])),
    )
    try:
        return uavcvx.Scenario(users=users, n_uavs=m, **fields)
    except ScenarioError:
        assume(False)  # an invalid combination (e.g. d_min out of reach) is a bad-input case


def _bound(sc, objective):
    ub = sc.upper_bound
    if objective == "pf":
        return sc.n_users * math.log(ub) if ub > 0 else -math.inf
    return ub


def _check_properties(sc, sol, objective):
    rep = uavcvx.check(sc, sol)
    assert rep.ok, rep.message
    objs = [h["objective"] for h in sol.history]
    for a, b in zip(objs, objs[1:]):
        if np.isfinite(a):
            assert b >= a - 1e-9 * max(abs(a), 1e-300), objs
    assert sol.objective >= sol.initial_objective or not np.isfinite(sol.initial_objective)
    bound = _bound(sc, objective)
    assert sol.objective <= bound + 1e-9 * max(abs(bound), 1e-300), (sol.objective, bound)
    assert np.all(sol.user_rates >= 0)


COMMON = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@pytest.mark.slow
@pytest.mark.parametrize("method,backend", [("static", "clarabel"), ("circular", "clarabel"),
                                            ("sca", "clarabel"), ("sca", "osqp")])
@settings(max_examples=12, **COMMON)
@given(sc=scenarios())
def test_methods_min(method, backend, sc):
    sol = uavcvx.solve(sc, method, "min", backend=backend, max_iter=3)
    _check_properties(sc, sol, "min")


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["mean", "pf"])
@settings(max_examples=8, **COMMON)
@given(sc=scenarios(max_slots=40))
def test_sca_other_objectives(objective, sc):
    sol = uavcvx.solve(sc, "sca", objective, max_iter=2)
    _check_properties(sc, sol, objective)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["nonconvex", "hybrid"])
@settings(max_examples=5, **COMMON)
@given(sc=scenarios(max_uavs=2, max_slots=30))
def test_nonconvex_and_hybrid(method, sc):
    sol = uavcvx.solve(sc, method, "min", max_iter=2)
    _check_properties(sc, sol, "min")
