import numpy as np
import pytest

import uavcvx
from uavcvx import channel
from uavcvx.blocks import power_lower_bound, trajectory_lower_bound
from uavcvx.init import initial_trajectory

from .conftest import small


def _monotone(history, rel=1e-9):
    obj = [r["objective"] for r in history]
    return all(b >= a - rel * abs(a) for a, b in zip(obj, obj[1:]))


@pytest.mark.parametrize("backend", ["clarabel", "osqp"])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_sca_monotone_and_feasible(backend, objective, m):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, "sca", objective, backend=backend, max_iter=6)
    assert _monotone(sol.history)
    assert sol.objective >= sol.initial_objective
    assert uavcvx.check(sc, sol).ok
    assert sol.objective == pytest.approx(sol.history[-1]["objective"])
    assert np.min(sol.user_rates) <= sc.upper_bound + 1e-9


@pytest.mark.parametrize("m", [1, 2, 3])
def test_trajectory_bound_tight_and_below(m, rng):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=3, d_min=0.0)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = rng.uniform(0.0, sc.p_max, (m, sc.n_slots))
    p[0, :3] = 0.0  # silent UAV slots must be harmless
    a = rng.uniform(0, 1, (m, 4, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(a)
    true = channel.user_rates(sc, q, p, a)
    np.testing.assert_allclose(trajectory_lower_bound(sc, q, q, p, a), true, rtol=1e-8, atol=1e-10)
    for _ in range(20):
        q2 = q + rng.normal(scale=150.0, size=q.shape)
        lb = trajectory_lower_bound(sc, q2, q, p, a)
        assert np.all(lb <= channel.user_rates(sc, q2, p, a) + 1e-10)


@pytest.mark.parametrize("m", [2, 3])
def test_power_bound_tight_and_below(m, rng):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=4)
    q = initial_trajectory(sc, "circle")
    p = rng.uniform(0.0, sc.p_max, (m, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(rng.uniform(0, 1, (m, 4, sc.n_slots)))
    np.testing.assert_allclose(power_lower_bound(sc, q, p, p, a), channel.user_rates(sc, q, p, a),
                               rtol=1e-8, atol=1e-10)
    for _ in range(20):
        p2 = rng.uniform(0.0, sc.p_max, p.shape)
        assert np.all(power_lower_bound(sc, q, p2, p, a) <= channel.user_rates(sc, q, p2, a) + 1e-10)


def test_cvxpy_model_value_matches_numpy_bound():
    """The solver's optimum of the lower bound equals the NumPy bound at the returned point."""
    sc = small(n_users=3, n_uavs=2, period=8.0, seed=5)
    q = initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    for parametrize in (False, True):
        blk = uavcvx.SCATrajectoryBlock(sc, "min", parametrize=parametrize)
        q2, res = blk.solve(q, p, a, 100.0)
        assert res.found
        assert blk._problem.value == pytest.approx(res.objective, rel=1e-5)
        assert res.objective >= channel.objective_value("min", channel.user_rates(sc, q, p, a)) - 1e-7
        assert channel.objective_value("min", channel.user_rates(sc, q2, p, a)) >= res.objective - 1e-7


def test_parametrised_model_reused_and_equal_to_rebuilt():
    """The DPP model is built once; later calls only assign parameters and give the rebuilt step."""
    sc = small(n_users=3, n_uavs=2, period=8.0, seed=5)
    q = initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    p[1, ::3] = 0.0  # a silent UAV in some slots
    dpp = uavcvx.SCATrajectoryBlock(sc, "min", parametrize=True)
    const = uavcvx.SCATrajectoryBlock(sc, "min")
    problem = None
    for call in range(3):
        a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
        qd, rd = dpp.solve(q, p, a, 60.0)
        qc, rc = const.solve(q, p, a, 60.0)
        assert rd.found and rc.found
        assert rd.extras["first_call"] == (call == 0)
        if problem is None:
            problem = dpp._problem
        assert dpp._problem is problem
        assert rd.objective == pytest.approx(rc.objective, rel=1e-5)
        assert uavcvx.check(sc, trajectory=qd, power=p, schedule=a).ok
        q = qc


@pytest.mark.parametrize("model", ["dpp", "direct"])
@pytest.mark.parametrize("objective", ["min", "pf"])
def test_solve_with_other_trajectory_models_matches_default(model, objective):
    """trajectory_model="dpp" (built once) and "direct" follow the default's iterates.

    To 1e-3: max-min optimisers are not unique, so the paths drift apart at the solvers'
    tolerance (measured up to 1.2e-4 here)."""
    sc = small(n_users=3, n_uavs=2, period=8.0, seed=5)
    ref = uavcvx.solve(sc, "sca", objective, max_iter=6)
    sol = uavcvx.solve(sc, "sca", objective, max_iter=6, trajectory_model=model)
    assert sol.options["trajectory_model"] == model and ref.options["trajectory_model"] == "rebuild"
    assert uavcvx.check(sc, sol).ok and _monotone(sol.history)
    att = [a for r in sol.history[1:] for a in r["blocks"]["trajectory"]["attempts"] if a["backend"] == "clarabel"]
    assert len(att) >= 6
    if model == "dpp":
        assert all(a["extras"]["parametrized"] for a in att)
        assert [a["extras"]["first_call"] for a in att] == [True] + [False] * (len(att) - 1)
    else:
        assert all(a["extras"].get("direct") for a in att)
    assert len(sol.history) == len(ref.history)
    for a, b in zip(sol.history, ref.history):
        assert a["objective"] == pytest.approx(b["objective"], rel=1e-3)


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_direct_program_equals_cvxpy_model(m, objective):
    """The directly assembled Clarabel program has the CVXPY model's optimum."""
    sc = small(n_users=5, n_uavs=m, period=15.0, seed=3)
    q = initial_trajectory(sc, "circle")
    p = np.full((m, sc.n_slots), sc.p_max)
    if m > 1:
        p[1, ::4] = 0.0  # a silent UAV in some slots
    a, _ = uavcvx.optimize_schedule(sc, q, p, objective)
    q1, r1 = uavcvx.SCATrajectoryBlock(sc, objective).solve(q, p, a, 80.0)
    q2, r2 = uavcvx.SCATrajectoryBlock(sc, objective, direct=True).solve(q, p, a, 80.0)
    assert r1.found and r2.found and r2.extras["direct"]
    assert r2.objective == pytest.approx(r1.objective, rel=1e-6)
    assert r2.objective >= channel.objective_value(objective, channel.user_rates(sc, q, p, a)) - 1e-7
    assert uavcvx.check(sc, trajectory=q2, power=p, schedule=a).ok
    assert np.all(np.linalg.norm(q2 - q, axis=-1) <= 80.0 * (1 + 1e-6))


def test_dpp_refused_when_too_large():
    """A parametrised model estimated above the memory limit is refused before it is built."""
    from uavcvx.blocks.trajectory import DPP_MEMORY_LIMIT_GB, dpp_memory_estimate_gb

    sc = uavcvx.Scenario.random(6, 3, 90.0, rng=0)
    assert dpp_memory_estimate_gb(sc) > DPP_MEMORY_LIMIT_GB
    with pytest.raises(uavcvx.OptionsError, match="dpp"):
        uavcvx.solve(sc, "sca", max_iter=1, trajectory_model="dpp")
    blk = uavcvx.SCATrajectoryBlock(sc, "min", parametrize=True, memory_limit_gb=None)
    assert blk._problem is None  # allowed when asked for, and nothing built yet
    assert dpp_memory_estimate_gb(small(n_users=3, n_uavs=2, period=8.0)) < 0.1


def test_one_user_hovers_above_it():
    sc = uavcvx.Scenario([[200.0, -100.0]], 1, 10.0)
    ang = 2 * np.pi * np.arange(sc.n_slots) / (sc.n_slots - 1)
    q0 = np.array([[200.0, -100.0]]) + 30.0 * np.stack([np.cos(ang), np.sin(ang)], -1)[None]
    sol = uavcvx.solve(sc, "sca", "min", init=q0, max_iter=60, tol=1e-10)
    assert sol.objective == pytest.approx(sc.hover_rate, rel=1e-4)
    assert np.max(np.linalg.norm(sol.trajectory[0] - sc.users[0], axis=1)) < 2.0


@pytest.mark.parametrize("seed", [0, 1])
def test_mean_single_uav_reaches_analytic_optimum(seed):
    sc = uavcvx.Scenario.random(6, 1, 15.0, rng=seed)
    sol = uavcvx.solve(sc, "sca", "mean", init="best", max_iter=5)
    assert sol.objective == pytest.approx(1.6612, abs=1e-4)
    assert sol.objective == pytest.approx(sc.upper_bound, rel=1e-9)


def test_far_apart_groups_decouple():
    rng = np.random.default_rng(2)
    ga = rng.uniform(0, 600, (3, 2))
    gb = rng.uniform(0, 600, (3, 2)) + [50_000.0, 0.0]
    opts = dict(init="kmeans", max_iter=25)
    both = uavcvx.solve(uavcvx.Scenario(np.vstack([ga, gb]), 2, 20.0), "sca", "min", **opts)
    alone = [uavcvx.solve(uavcvx.Scenario(g, 1, 20.0), "sca", "min", **opts).objective for g in (ga, gb)]
    # interference across 50 km costs ~0.6% of rate; the joint min matches the weaker group
    assert both.objective == pytest.approx(min(alone), rel=0.02)


def test_converges_within_max_iter():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=9)
    sol = uavcvx.solve(sc, "sca", "min", max_iter=80, tol=1e-4)
    assert sol.iterations < 80
    assert sol.history[-1].get("stopped") == "converged"
    last = [r["objective"] for r in sol.history[-2:]]
    assert (last[1] - last[0]) / abs(last[0]) < 1e-4


def test_full_power_scheme_keeps_p_max():
    sc = small(n_users=4, n_uavs=2, period=10.0)
    sol = uavcvx.solve(sc, "sca", "min", power_control=False, max_iter=4)
    np.testing.assert_array_equal(sol.power, sc.p_max)


@pytest.mark.parametrize("method", ["static", "circular"])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
def test_baselines_all_objectives(method, objective, m):
    sc = small(n_users=6, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, method, objective, max_iter=4)
    assert uavcvx.check(sc, sol).ok
    assert _monotone(sol.history)
    if method == "static":
        assert np.allclose(sol.trajectory, sol.trajectory[:, :1])


@pytest.mark.parametrize("backend", ["clarabel", "osqp"])
def test_backend_steps_come_from_that_backend(backend):
    """The fallback must not hide a broken backend: most accepted steps are the backend's own."""
    sc = uavcvx.Scenario.random(6, 2, 30.0, rng=5)
    sol = uavcvx.solve(sc, "sca", backend=backend, max_iter=10)
    for block in ("trajectory", "power"):
        recs = [h["blocks"][block] for h in sol.history[1:] if h["blocks"][block].get("accepted")]
        own = [r for r in recs if r["accepted_backend"] == backend]
        assert recs and len(own) >= 0.8 * len(recs), (block, [r["accepted_backend"] for r in recs])
    errors = [f for f in sol.faults() if f["status"] == "error"]
    assert not errors, errors


@pytest.mark.slow
@pytest.mark.parametrize("m", [4, 5])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("method,backend", [("sca", "clarabel"), ("sca", "osqp"), ("nonconvex", "clarabel"),
                                            ("hybrid", "clarabel")])
def test_four_and_five_uavs(m, objective, method, backend):
    sc = uavcvx.Scenario.random(7, m, 8.0, side=2000.0, rng=m)
    sol = uavcvx.solve(sc, method, objective, backend=backend, max_iter=2, polish_rounds=1)
    assert uavcvx.check(sc, sol).ok
    assert _monotone(sol.history)
    assert sol.objective >= sol.initial_objective
