"""The full SCA step (uavcvx.blocks.joint_schedule): its bound, its program, the BCD with it."""
import cvxpy as cp
import numpy as np
import pytest

import uavcvx
from uavcvx import channel
from uavcvx.blocks.joint_schedule import (SCAFullBlock, SCAStagedBlock, full_lower_bound, near_links,
                                          product_bound, product_scale)
from uavcvx.blocks.trajectory_model import POWER_FLOOR
from uavcvx.derivatives import Internal, RateModel
from uavcvx.init import initial_trajectory
from uavcvx.units import LENGTH_SCALE, LOG2E

from .conftest import assert_follows_then_switches, silent_uav_point, small


def _monotone(history, rel=1e-9):
    obj = [r["objective"] for r in history]
    return all(b >= a - rel * abs(a) for a, b in zip(obj, obj[1:]))


def _point(m, rng, seed=3, alt=None, d_min=0.0):
    kw = {} if alt is None else {"altitude": alt}
    sc = small(n_users=4, n_uavs=m, period=8.0, seed=seed, d_min=d_min, **kw)
    q = initial_trajectory(sc, "kmeans", rng=1)
    if alt is not None:
        q = np.concatenate([q, np.full(q.shape[:2] + (1,), 120.0)], axis=-1)
    p = rng.uniform(0.05 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    return sc, q, p, a


def test_product_bound_tight_below_and_concave(rng):
    a_r, r_r = rng.uniform(0, 1, 50), rng.uniform(0, 6, 50)
    np.testing.assert_allclose(product_bound(a_r, r_r, a_r, r_r), a_r * r_r, rtol=1e-12)
    for scale in (1.0, 0.5, 3.0, product_scale(None, r_r)):
        a, r = rng.uniform(0, 1, 50), rng.uniform(-2, 8, 50)
        assert np.all(product_bound(a, r, a_r, r_r, scale) <= a * r + 1e-12)
    # concave along any line: the second difference is -(c da - dr / c)^2 / 2 <= 0
    da, dr = rng.normal(size=50), rng.normal(size=50)
    mid = product_bound(a_r, r_r, a_r, r_r)
    plus, minus = product_bound(a_r + da, r_r + dr, a_r, r_r), product_bound(a_r - da, r_r - dr, a_r, r_r)
    np.testing.assert_allclose(plus + minus - 2 * mid, -0.5 * (da - dr) ** 2, atol=1e-10)


def test_near_links_window_is_cyclic():
    a = np.zeros((2, 3, 10))
    a[0, 1, 0] = 1.0
    a[1, 2, 5] = 0.3
    mask = near_links(a, 2)
    assert set(np.flatnonzero(mask[0, 1])) == {8, 9, 0, 1, 2}
    assert set(np.flatnonzero(mask[1, 2])) == {3, 4, 5, 6, 7}
    assert mask.sum() == 10
    np.testing.assert_array_equal(near_links(a, 0), a > 0)
    assert near_links(a, None).all()


@pytest.mark.parametrize("alt", [None, (60.0, 300.0)])
@pytest.mark.parametrize("m", [2, 3])
def test_full_bound_tight_at_the_point_and_below_elsewhere(m, alt, rng):
    sc, q, p, a = _point(m, rng, alt=alt)
    true = channel.user_rates(sc, q, p, a)
    np.testing.assert_allclose(full_lower_bound(sc, q, p, a, q, p, a), true, rtol=1e-8, atol=1e-10)
    gaps = []
    for _ in range(8):
        q2 = q + rng.normal(scale=100.0, size=q.shape)
        if alt is not None:
            q2[..., 2] = np.clip(q2[..., 2], *alt)
        p2 = np.clip(p * np.exp(rng.normal(scale=0.7, size=p.shape)), 1e-9, sc.p_max)
        a2 = uavcvx.blocks.clean_schedule(a + rng.uniform(-0.5, 0.5, a.shape))
        lb = full_lower_bound(sc, q2, p2, a2, q, p, a)
        exact = channel.user_rates(sc, q2, p2, a2)
        assert np.all(lb <= exact + 1e-10)
        fin = np.isfinite(lb)
        gaps.append(np.max(exact[fin] - lb[fin]) if fin.any() else 0.0)
    assert max(gaps) > 1e-4  # a bound, not the rates themselves


@pytest.mark.parametrize("alt", [None, (60.0, 300.0)])
@pytest.mark.parametrize("window", [None, 1])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_full_program_optimum_equals_the_numpy_bound_at_its_point(m, objective, window, alt, rng):
    """The step's own value (its rate bounds at the optimum) is the NumPy bound's objective at the
    returned point, the expansion point is feasible for it, and the new point's exact objective
    is at least that value (at a fixed and at a variable altitude)."""
    kw = {} if alt is None else {"altitude": alt}
    sc = small(n_users=4, n_uavs=m, period=8.0, seed=4, **kw)  # with the collision constraint
    q = initial_trajectory(sc, "kmeans", rng=1)
    if alt is not None:
        q = np.concatenate([q, np.full(q.shape[:2] + (1,), 120.0)], axis=-1)
    p = rng.uniform(0.05 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a, _ = uavcvx.optimize_schedule(sc, q, p, objective)
    obj = sc.objective(objective)
    blk = SCAFullBlock(sc, objective, window=window)
    (q2, p2, a2), res = blk.solve(q, p, a, 100.0)
    assert res.found and res.extras["schedule"] is True
    mask = near_links(a, window)
    assert np.all(a2[~mask] == 0.0)
    lb = full_lower_bound(sc, q2, p2, a2, q, p, a, links=mask)
    assert obj.value(lb) == pytest.approx(res.objective, rel=1e-5, abs=1e-6)
    start = obj.value(channel.user_rates(sc, q, p, a))
    assert res.objective >= start - 1e-6  # the expansion point is feasible for the program
    assert obj.value(channel.user_rates(sc, q2, p2, a2)) >= res.objective - 1e-6  # a lower bound
    assert uavcvx.check(sc, trajectory=q2, power=p2, schedule=a2).ok


def _cvxpy_full_step(sc, q, p, a, radius):
    """The full step for the max-min objective, every link, written out in CVXPY from the model
    (an independent formulation): its optimal value."""
    m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
    iu = Internal.of(sc)
    qr = iu.q_in(q)
    pn = np.maximum(p / sc.p_max, POWER_FLOOR)
    ref = RateModel(iu, qr, pn, a)
    w = iu.users
    rho_r = np.log(pn)
    qx, qy, rho = cp.Variable((m, n)), cp.Variable((m, n)), cp.Variable((m, n))
    al, v, t = cp.Variable(m * k * n), cp.Variable(m * k * n), cp.Variable()
    cons = [al >= 0, al <= 1]
    A = cp.reshape(al, (m, k * n), order="C")
    cons += [sum(A[j, kk * n:(kk + 1) * n] for kk in range(k)) <= 1 for j in range(m)]
    cons += [sum(A[j, kk * n:(kk + 1) * n] for j in range(m)) <= 1 for kk in range(k)]
    big = ref.s.sum(axis=0)
    rates = []
    r_r = ref.link_rates()
    for kk in range(k):
        terms = []
        for nn in range(n):
            # log2(1 + sum_j exp(rho_j) g / (H^2 + d_j^2)): the tangent in (d_j^2, rho_j)
            d2 = [cp.square(qx[j, nn] - w[kk, 0]) + cp.square(qy[j, nn] - w[kk, 1]) for j in range(m)]
            tang = LOG2E * np.log1p(big[kk, nn])
            for j in range(m):
                s_j = ref.s[j, kk, nn]
                tang = tang - LOG2E * s_j / (iu.h2 + ref.u[j, kk, nn]) / (1 + big[kk, nn]) * (d2[j] - ref.u[j, kk, nn])
                tang = tang + LOG2E * s_j / (1 + big[kk, nn]) * (rho[j, nn] - rho_r[j, nn])
            for j in range(m):
                # minus log2(1 + interference at UAV j's link): each interferer's z, then a log-sum-exp
                zs = []
                for i in range(m):
                    if i == j:
                        continue
                    gi = qr[i, nn] - w[kk]
                    lin = float(gi @ gi) + 2 * gi[0] * (qx[i, nn] - qr[i, nn, 0]) + 2 * gi[1] * (qy[i, nn] - qr[i, nn, 1])
                    z = cp.Variable()
                    cons.append(cp.log(iu.h2 + lin) >= np.log(iu.gain) + rho[i, nn] - z)
                    zs.append(z)
                l = (j * k + kk) * n + nn
                cons.append(v[l] <= tang - LOG2E * cp.log_sum_exp(cp.hstack(zs + [0.0])))
                ab, ub = a[j, kk, nn], r_r[j, kk, nn]
                c = np.sqrt(max(ub, 0.1))  # each link's own scale, the block's default
                P = c * ab + ub / c
                terms.append(0.25 * (2 * P * (c * al[l] + v[l] / c) - P**2 - cp.square(c * al[l] - v[l] / c)))
        rates.append(sum(terms) / n)
    cons += [r >= t for r in rates]
    diff = np.eye(n)[1:] - np.eye(n)[:-1]
    for j in range(m):
        cons.append(cp.norm(cp.vstack([diff @ qx[j], diff @ qy[j]]), 2, axis=0) <= iu.max_step * (1 - 1e-6))
        cons += [qx[j, 0] == qx[j, -1], qy[j, 0] == qy[j, -1]]
        cons.append(cp.norm(cp.vstack([qx[j] - qr[j, :, 0], qy[j] - qr[j, :, 1]]), 2, axis=0) <= radius / LENGTH_SCALE)
    for i in range(m):  # collision, linearised: ||q_i - q_j||^2 >= its tangent >= d_min^2
        for j in range(i + 1, m):
            dd = qr[i] - qr[j]
            cons.append(2 * cp.multiply(dd[:, 0], qx[i] - qx[j]) + 2 * cp.multiply(dd[:, 1], qy[i] - qy[j])
                        - np.sum(dd**2, axis=1) >= (iu.d_min * (1 + 1e-6)) ** 2)
    hi = np.minimum(rho_r + 1.0, 0.0)
    cons += [rho <= hi, rho >= np.minimum(np.maximum(rho_r - 1.0, np.log(POWER_FLOOR)), hi)]
    prob = cp.Problem(cp.Maximize(t), cons)
    prob.solve(solver="CLARABEL")
    return prob.value


@pytest.mark.parametrize("m", [2, 3])
def test_full_program_optimum_equals_a_cvxpy_formulation(m, rng):
    """Every link in the program, max-min: the directly assembled program and the CVXPY model
    written from the equations reach the same optimum."""
    sc = small(n_users=3, n_uavs=m, period=5.0, seed=6)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = rng.uniform(0.2 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    blk = SCAFullBlock(sc, "min", window=None)
    radius = blk.radius0  # the log-power's trust radius is then RHO_RADIUS = 1
    _, res = blk.solve(q, p, a, radius)
    assert res.found
    assert res.objective == pytest.approx(_cvxpy_full_step(sc, q, p, a, radius), rel=1e-5)


@pytest.mark.parametrize("method, alt", [("sca", None), ("sca", (60.0, 300.0)), ("hybrid", None)])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_sca_with_the_full_step_monotone_and_feasible(objective, m, method, alt):
    kw = {} if alt is None else {"altitude": alt}
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m, **kw)
    sol = uavcvx.solve(sc, method, objective, init="kmeans", max_iter=5, joint_step="full")
    assert sol.options["joint_step"] == "full" and "full schedule-trajectory-power step" in sol.summary()
    assert _monotone(sol.history) and uavcvx.check(sc, sol).ok
    steps = [r["blocks"]["trajectory"] for r in sol.history[1:] if r["phase"] == "bcd"]  # not hybrid's polish
    assert steps and any(s.get("accepted") and s["attempts"][-1]["extras"].get("schedule") for s in steps)
    assert sol.objective >= sol.initial_objective


def test_full_step_with_a_silent_uav():
    sc, q, p, a, before = silent_uav_point(max_iter=3)
    (q2, p2, a2), res = SCAFullBlock(sc).solve(q, p, a, 100.0)
    assert res.found and uavcvx.check(sc, trajectory=q2, power=p2, schedule=a2).ok
    assert channel.objective_value("min", channel.user_rates(sc, q2, p2, a2)) >= res.objective - 1e-6 >= before - 1e-6


@pytest.mark.parametrize("step", ["full", "staged"])
def test_full_step_option_where_it_applies_and_not(step):
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=2)
    for kw in ({"backend": "osqp"}, {"power_control": False}, {"trajectory_bound": "soc"},
               {"trajectory_model": "cvxpy"}):
        with pytest.raises(uavcvx.OptionsError, match="joint_step"):
            uavcvx.solve(sc, "sca", init="kmeans", max_iter=1, joint_step=step, **kw)
    one = small(n_users=4, n_uavs=1, period=10.0, seed=2)
    with pytest.raises(uavcvx.OptionsError, match="joint_step"):
        uavcvx.solve(one, "sca", init="kmeans", max_iter=1, joint_step=step)
    with pytest.raises(uavcvx.OptionsError, match="joint_step"):
        uavcvx.solve(sc, "sca", max_iter=1, joint_step=step.capitalize())
    from uavcvx.cli import _parser

    args = _parser().parse_args(["solve", "--joint-step", step])
    assert args.joint_step == step


def test_staged_block_moves_from_the_joint_to_the_full_step():
    """SCAStagedBlock: the joint step's value (trajectory, power) first, equal to
    SCAJointBlock's; after tighten() the full step's (trajectory, power, schedule), equal to
    SCAFullBlock's; tighten() at the full stage returns None."""
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=4)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = np.full((2, sc.n_slots), 0.8 * sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    staged = SCAStagedBlock(sc)
    assert staged.step_stage == "joint" and not staged.moves_schedule
    (q1, p1), r1 = staged.solve(q, p, a, 100.0)
    (qj, pj), rj = uavcvx.blocks.SCAJointBlock(sc).solve(q, p, a, 100.0)
    np.testing.assert_allclose(q1, qj, atol=1e-9)
    np.testing.assert_allclose(p1, pj, atol=1e-12)
    assert r1.objective == pytest.approx(rj.objective, rel=1e-12)
    assert staged.tighten() == "full" and staged.moves_schedule and staged.tighten() is None
    (q2, p2, a2), r2 = staged.solve(q, p, a, 100.0)
    (qf, pf, af), rf = SCAFullBlock(sc).solve(q, p, a, 100.0)
    np.testing.assert_allclose(q2, qf, atol=1e-9)
    np.testing.assert_allclose(a2, af, atol=1e-12)
    assert r2.objective == pytest.approx(rf.objective, rel=1e-12)
    assert uavcvx.check(sc, trajectory=q2, power=p2, schedule=a2).ok


@pytest.mark.parametrize("objective", ["min", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_staged_step_follows_the_joint_run_then_takes_full_steps(objective, m):
    """joint_step="staged": the joint run's path up to the iteration where its stopping rule
    fires, the switch recorded there, full steps after it; monotone, feasible, never below the
    joint run's answer."""
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    kw = dict(init="kmeans", max_iter=40, tol=1e-3, window=2)
    joint = uavcvx.solve(sc, "sca", objective, joint_step=True, **kw)
    staged = uavcvx.solve(sc, "sca", objective, joint_step="staged", **kw)
    stop = assert_follows_then_switches(joint, staged, "full")
    steps = [h["blocks"]["trajectory"] for h in staged.history[1:]]
    moved = [bool(t["attempts"][-1]["extras"].get("schedule")) for t in steps]
    assert moved[:stop] == [False] * stop and any(moved[stop:])
    assert staged.options["joint_step"] == "staged" and "then the full one" in staged.summary()
    assert _monotone(staged.history) and uavcvx.check(sc, staged).ok
    assert staged.objective >= joint.objective * (1 - 1e-9)
