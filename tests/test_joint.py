"""The joint trajectory-power SCA step (uavcvx.blocks.joint): its bound, its program, the BCD with it."""
import dataclasses

import numpy as np
import pytest

import uavcvx
from uavcvx import channel
from uavcvx.blocks import trajectory_lower_bound
from uavcvx.blocks.cone import solve_clarabel
from uavcvx.blocks.joint import SCAJointBlock, joint_power_data
from uavcvx.blocks.trajectory_direct import build
from uavcvx.blocks.trajectory_model import Layout, model_data
from uavcvx.derivatives import Internal
from uavcvx.init import initial_trajectory
from uavcvx.status import Status
from uavcvx.units import LENGTH_SCALE

from .conftest import silent_uav_point, small


def _monotone(history, rel=1e-9):
    obj = [r["objective"] for r in history]
    return all(b >= a - rel * abs(a) for a, b in zip(obj, obj[1:]))


def _point(m, rng, seed=3, alt=None):
    kw = {} if alt is None else {"altitude": alt}
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=seed, d_min=0.0, **kw)
    q = initial_trajectory(sc, "kmeans", rng=1)
    if alt is not None:
        q = np.concatenate([q, np.full(q.shape[:2] + (1,), 120.0)], axis=-1)
    p = rng.uniform(0.05 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(rng.uniform(0, 1, (m, 4, sc.n_slots)))
    return sc, q, p, a


@pytest.mark.parametrize("alt", [None, (60.0, 300.0)])
@pytest.mark.parametrize("m", [2, 3])
def test_joint_bound_tight_at_the_point_and_below_elsewhere(m, alt, rng):
    sc, q, p, a = _point(m, rng, alt=alt)
    true = channel.user_rates(sc, q, p, a)
    np.testing.assert_allclose(trajectory_lower_bound(sc, q, q, p, a, ref_power=p), true, rtol=1e-8, atol=1e-10)
    gaps = []
    for _ in range(30):
        q2 = q + rng.normal(scale=120.0, size=q.shape)
        if alt is not None:
            q2[..., 2] = np.clip(q2[..., 2], *alt)
        p2 = np.clip(p * np.exp(rng.normal(scale=1.0, size=p.shape)), 1e-9, sc.p_max)
        lb = trajectory_lower_bound(sc, q2, q, p2, a, ref_power=p)
        exact = channel.user_rates(sc, q2, p2, a)
        assert np.all(lb <= exact + 1e-10)
        fin = np.isfinite(lb)
        gaps.append(np.max(exact[fin] - lb[fin]) if fin.any() else 0.0)
    assert max(gaps) > 1e-4  # a bound, not the rates themselves


@pytest.mark.parametrize("m", [2, 3])
def test_joint_bound_has_the_rates_gradient_in_log_power_and_position(m, rng):
    """Central differences along random directions of (q, log p) at the expansion point."""
    sc, q, p, a = _point(m, rng, seed=2)
    for _ in range(5):
        dq = rng.normal(size=q.shape)
        dr = rng.normal(size=p.shape)
        h = 1e-4

        def both(t):
            q2, p2 = q + t * 200.0 * dq, p * np.exp(t * dr)
            return channel.user_rates(sc, q2, p2, a), trajectory_lower_bound(sc, q2, q, p2, a, ref_power=p)

        (tp, lp), (tm, lm) = both(h), both(-h)
        np.testing.assert_allclose((lp - lm) / (2 * h), (tp - tm) / (2 * h), rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_joint_program_optimum_equals_the_numpy_bound_at_its_point(m, objective, rng):
    """The cone program's optimum is the objective of the NumPy bound at the returned point
    (two formulations of the same bound; for "min" the program's own value is the epigraph
    variable, the others' costs leave out the bound's constants; max-min optimisers need not be
    unique, so the points are not compared)."""
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=4)  # with the collision constraint
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = rng.uniform(0.05 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a, _ = uavcvx.optimize_schedule(sc, q, p, objective)
    obj = sc.objective(objective)
    iu = Internal.of(sc)
    blk = SCAJointBlock(sc, objective)
    radius = 200.0
    qr = iu.q_in(q)
    data = model_data(iu, Layout(m, 4, sc.n_slots), obj, qr, p / sc.p_max, a, radius / LENGTH_SCALE)
    data = dataclasses.replace(data, joint=joint_power_data(iu, qr, p / sc.p_max, a, blk.rho_radius(radius)))
    prog = build(data)
    xs, status, _, _ = solve_clarabel(prog)
    assert xs is not None
    (q2, p2), res = blk.solve(q, p, a, radius)
    assert res.found and res.extras["joint"] is True
    if objective == "min":
        assert -float(prog.c @ xs) == pytest.approx(res.objective, rel=1e-5, abs=1e-7)
    lb = trajectory_lower_bound(sc, q2, q, p2, a, ref_power=p)
    assert obj.value(lb) == pytest.approx(res.objective, rel=1e-12)
    start = obj.value(channel.user_rates(sc, q, p, a))
    assert res.objective >= start - 1e-7  # the expansion point is feasible for the program
    assert obj.value(channel.user_rates(sc, q2, p2, a)) >= res.objective - 1e-7  # a lower bound
    assert np.all(p2 >= 0) and np.all(p2 <= sc.p_max)
    assert uavcvx.check(sc, trajectory=q2, power=p2, schedule=a).ok


def test_joint_step_log_power_trust_region():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=4)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = np.full((2, sc.n_slots), 0.5 * sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    blk = SCAJointBlock(sc)
    for radius in (blk.radius0, blk.radius0 / 16):
        (q2, p2), res = blk.solve(q, p, a, radius)
        step = np.abs(np.log(p2 / p))
        assert res.found and np.max(step) <= blk.rho_radius(radius) + 1e-6
    assert blk.rho_radius(blk.radius0 / 16) == pytest.approx(blk.rho_radius(blk.radius0) / 16)
    assert blk.rho_radius(4 * blk.radius0) == blk.rho_radius(blk.radius0)


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_sca_with_the_joint_step_monotone_and_feasible(objective, m):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, "sca", objective, init="kmeans", max_iter=6)
    assert sol.options["joint_step"] is True
    assert _monotone(sol.history) and uavcvx.check(sc, sol).ok
    steps = [r["blocks"]["trajectory"] for r in sol.history[1:]]
    assert any(s.get("accepted") and s["attempts"][-1]["extras"].get("joint") for s in steps)
    assert sol.objective >= sol.initial_objective


def test_joint_step_with_a_silent_uav():
    """A UAV at zero power is expanded at the power floor; the run stays feasible and monotone."""
    sc, q, p, a, before = silent_uav_point(max_iter=4)
    (q2, p2), res = SCAJointBlock(sc).solve(q, p, a, 100.0)
    assert res.found and uavcvx.check(sc, trajectory=q2, power=p2, schedule=a).ok
    assert channel.objective_value("min", channel.user_rates(sc, q2, p2, a)) >= res.objective - 1e-7 >= before - 1e-6


def test_joint_step_option_where_it_applies_and_not():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=2)
    off = uavcvx.solve(sc, "sca", init="kmeans", max_iter=3, joint_step=False)
    assert off.options["joint_step"] is False
    assert all(not r["blocks"]["trajectory"]["attempts"][-1]["extras"].get("joint") for r in off.history[1:])
    for kw in ({"backend": "osqp"}, {"power_control": False}, {"trajectory_bound": "soc"},
               {"trajectory_model": "cvxpy"}):
        with pytest.raises(uavcvx.OptionsError, match="joint_step"):
            uavcvx.solve(sc, "sca", init="kmeans", max_iter=1, joint_step=True, **kw)
        assert uavcvx.solve(sc, "sca", init="kmeans", max_iter=1, **kw).options["joint_step"] is False
    one = small(n_users=4, n_uavs=1, period=10.0, seed=2)
    assert uavcvx.solve(one, "sca", init="kmeans", max_iter=1).options["joint_step"] is False
    with pytest.raises(uavcvx.OptionsError, match="joint_step"):
        uavcvx.solve(sc, "sca", max_iter=1, joint_step="yes")


def test_a_failed_joint_step_falls_back_to_the_trajectory_step(monkeypatch):
    """The joint step's alternative, for its failures, is [23]'s trajectory step on SCS."""
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=2)
    calls = []

    def broken(self, *args, **kwargs):
        calls.append(1)
        return None, uavcvx.blocks.BlockResult("trajectory", "clarabel", Status.ERROR, False)

    monkeypatch.setattr(SCAJointBlock, "solve", broken)
    sol = uavcvx.solve(sc, "sca", init="kmeans", max_iter=2)
    assert calls and uavcvx.check(sc, sol).ok and _monotone(sol.history)
    for r in sol.history[1:]:  # three joint attempts (the retry ladder), then [23]'s step on SCS
        att = r["blocks"]["trajectory"]["attempts"]
        assert [a["backend"] for a in att] == ["clarabel"] * 3 + ["scs"] and att[-1]["status"] != "error"
        assert r["blocks"]["trajectory"].get("accepted") is not True or r["blocks"]["trajectory"]["fallback_used"]
