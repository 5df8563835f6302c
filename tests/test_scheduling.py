import itertools

import numpy as np
import pytest

import uavcvx
from uavcvx import channel
from uavcvx.blocks import (ScheduleBlock, binary_schedule, integer_schedule, optimize_schedule,
                           subslot_timetable)
from uavcvx.init import initial_trajectory

from .conftest import small


def _enumerate_binary(r, objective):
    """Best 0/1 schedule by brute force over per-slot matchings (tiny cases only)."""
    m, k, n = r.shape
    per_slot = []
    for t in range(n):
        options = []
        for assign in itertools.product(range(-1, k), repeat=m):  # user of each UAV or none
            used = [u for u in assign if u >= 0]
            if len(used) != len(set(used)):
                continue
            a = np.zeros((m, k))
            for i, u in enumerate(assign):
                if u >= 0:
                    a[i, u] = 1.0
            options.append(a)
        per_slot.append(options)
    best = -np.inf
    for combo in itertools.product(*per_slot):
        a = np.stack(combo, axis=-1)
        best = max(best, channel.objective_value(objective, np.einsum("mkn,mkn->k", a, r) / n))
    return best


@pytest.mark.parametrize("objective", ["min", "mean"])
def test_lp_against_enumeration_and_milp(objective, rng):
    sc = uavcvx.Scenario(rng.uniform(0, 800, (3, 2)), 2, 1.5, n_slots=3, d_min=0.0)
    q = rng.uniform(0, 800, (2, 3, 2))
    q[:, -1] = q[:, 0]
    p = np.full((2, 3), sc.p_max)
    r = channel.rates(sc, q, p)
    enum = _enumerate_binary(r, objective)
    _, milp = integer_schedule(sc, q, p, objective)
    assert milp.objective == pytest.approx(enum, rel=1e-7)
    a, lp = optimize_schedule(sc, q, p, objective, solver="clarabel")
    assert lp.found
    assert lp.objective >= enum - 1e-7  # the relaxation is at least the binary optimum
    if objective == "mean":
        assert lp.objective == pytest.approx(enum, rel=1e-6)


def test_mean_lp_is_integral_and_equals_assignment(rng):
    sc = small(n_users=5, n_uavs=3, period=10.0, d_min=0.0)
    q = rng.uniform(0, 1000, (3, sc.n_slots, 2))
    p = np.full((3, sc.n_slots), sc.p_max)
    a_lp, r_lp = optimize_schedule(sc, q, p, "mean", solver="clarabel")
    a_as, r_as = optimize_schedule(sc, q, p, "mean", solver="assignment")
    np.testing.assert_allclose(r_lp.objective, r_as.objective, rtol=1e-6)
    # random rates: the LP optimum is unique and integral
    assert np.max(np.minimum(a_lp, 1 - a_lp)) < 1e-5
    np.testing.assert_allclose(a_lp, a_as, atol=1e-5)


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
def test_schedule_feasible_and_block_reusable(objective):
    sc = small(n_users=4, n_uavs=2, period=10.0)
    blk = ScheduleBlock(sc, objective)
    for seed in (1, 2):
        q = initial_trajectory(sc, "kmeans", rng=seed)
        p = np.full((2, sc.n_slots), sc.p_max)
        a, res = blk.solve(q, p)
        assert res.found, res
        rep = uavcvx.check(sc, trajectory=q, power=p, schedule=a)
        assert rep.ok, rep.message
        assert res.objective == pytest.approx(
            channel.objective_value(objective, channel.user_rates(sc, q, p, a)))


def test_a_cvxpy_schedule_that_cannot_finish_in_its_time_is_not_started():
    """The pf schedule (CVXPY and Clarabel): a solve whose predecessor took longer than the time
    left is not started, one with time to spare solves as before, with the same optimum."""
    sc = small(n_users=4, n_uavs=2, period=10.0)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = np.full((2, sc.n_slots), sc.p_max)
    blk = ScheduleBlock(sc, "pf")
    a0, res0 = blk.solve(q, p)
    assert res0.found and blk.last_cvxpy_seconds > 0
    a, res = blk.solve(q, p, time_limit=0.5 * blk.last_cvxpy_seconds)
    assert a is None and not res.found
    assert res.status == "time_limit" and res.extras["raw_status"] == "NotStarted"
    a1, res1 = blk.solve(q, p, time_limit=100.0)
    assert res1.found
    assert res1.objective == pytest.approx(res0.objective, rel=1e-6)


def test_min_lp_beats_round_robin():
    sc = small(n_users=4, n_uavs=1, period=10.0)
    q = initial_trajectory(sc, "circle")
    p = np.full((1, sc.n_slots), sc.p_max)
    a, res = optimize_schedule(sc, q, p, "min")
    rr = np.zeros((1, 4, sc.n_slots))
    rr[0, np.arange(sc.n_slots) % 4, np.arange(sc.n_slots)] = 1.0
    assert res.objective >= channel.objective_value("min", channel.user_rates(sc, q, p, rr)) - 1e-9


def test_binary_reconstruction_close_to_relaxed():
    sc = small(n_users=5, n_uavs=2, period=10.0)
    q = initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    a, res = optimize_schedule(sc, q, p, "min")
    counts = binary_schedule(a, tau=100)
    assert counts.sum(axis=1).max() <= 100 and counts.sum(axis=0).max() <= 100
    rec = channel.objective_value("min", channel.user_rates(sc, q, p, counts / 100))
    assert rec == pytest.approx(res.objective, rel=2e-2)
    for t in range(sc.n_slots):
        table = subslot_timetable(counts[:, :, t], 100)
        for i in range(2):
            for k in range(5):
                assert np.sum(table[:, i] == k) == counts[i, k, t]
        for row in table:
            used = row[row >= 0]
            assert len(used) == len(set(used.tolist()))


@pytest.mark.parametrize("objective", ["min", "pf"])
def test_large_instance_path_same_lp(objective, monkeypatch):
    """Above DPP_MAX_LINKS the LP is rebuilt with constant rates: same optimum, every call."""
    from uavcvx.blocks import scheduling

    sc = small(n_users=4, n_uavs=2, period=10.0, seed=3)
    q = initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    q2 = q.copy()
    q2[:, :, 0] += 30.0
    ref = ScheduleBlock(sc, objective)
    assert ref.parametrized
    monkeypatch.setattr(scheduling, "DPP_MAX_LINKS", 0)
    blk = ScheduleBlock(sc, objective)
    assert not blk.parametrized
    for traj in (q, q2):  # the second call must use the new rates, not the first call's
        a_ref, r_ref = ref.solve(traj, p)
        a, r = blk.solve(traj, p)
        assert r.found and r.objective == pytest.approx(r_ref.objective, rel=1e-6)
        assert uavcvx.check(sc, trajectory=traj, power=p, schedule=a).ok


@pytest.mark.parametrize("objective", ["min", "weighted-min"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_direct_highs_lp_equals_the_cvxpy_lp(objective, m):
    """The directly posed HiGHS LP and the CVXPY one have the same optimum (two formulations of
    one program), also with many zero-rate links left out of the direct one."""
    from uavcvx.blocks.scheduling import ScheduleBlock

    rng = np.random.default_rng(m)
    sc = uavcvx.Scenario.random(5, m, 10.0, side=800.0, rng=m, weights=[1.0, 2.0, 1.0, 3.0, 1.5])
    r = rng.uniform(0.0, 3.0, (m, 5, sc.n_slots))
    r[rng.uniform(size=r.shape) < 0.4] = 0.0
    a1, res1 = ScheduleBlock(sc, objective, "highs").solve_rates(r)
    a2, res2 = ScheduleBlock(sc, objective, "highs-cvxpy").solve_rates(r)
    assert res1.backend == "highs" and res1.extras["links"] == int(np.sum(r > 0))
    assert res1.objective == pytest.approx(res2.objective, rel=1e-7)
    assert np.all(a1[r <= 0] == 0)
    assert np.all(a1.sum(axis=1) <= 1 + 1e-9) and np.all(a1.sum(axis=0) <= 1 + 1e-9)


@pytest.mark.parametrize("objective", ["min", "weighted-min", "pf", "mean"])
def test_greedy_schedule_is_feasible_and_near_the_lp(objective):
    """The LP-free stand-in schedule: feasible; for max-min within 15 % of the exact LP on
    random layouts; for a linear objective equal to the exact per-slot assignment."""
    from uavcvx.blocks.scheduling import greedy_schedule, optimize_schedule
    from uavcvx.init import initial_trajectory

    for seed in (1, 2, 3):
        sc = uavcvx.Scenario.random(6, 2, 40.0, rng=seed, weights=[1, 2, 1, 1, 2, 1])
        q = initial_trajectory(sc, "kmeans", np.random.default_rng(0))
        p = np.full((2, sc.n_slots), sc.p_max)
        obj = sc.objective(objective)
        a = greedy_schedule(uavcvx.channel.rates(sc, q, p), obj)
        assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
        exact, _ = optimize_schedule(sc, q, p, objective)
        got = obj.value(uavcvx.channel.user_rates(sc, q, p, a))
        best = obj.value(uavcvx.channel.user_rates(sc, q, p, exact))
        assert got <= best + 1e-9
        if objective in ("min", "weighted-min"):
            assert got >= 0.85 * best
        if objective == "mean":
            assert got == pytest.approx(best, rel=1e-9)


def test_greedy_schedule_past_its_deadline_is_one_feasible_round():
    """A passed deadline leaves the greedy schedule one round: a feasible 0/1 assignment."""
    from uavcvx.blocks.scheduling import greedy_schedule
    from uavcvx.init import initial_trajectory

    sc = uavcvx.Scenario.random(6, 2, 40.0, rng=1)
    q = initial_trajectory(sc, "kmeans", np.random.default_rng(0))
    p = np.full((2, sc.n_slots), sc.p_max)
    r = uavcvx.channel.rates(sc, q, p)
    a = greedy_schedule(r, sc.objective("min"), deadline=0.0)
    assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
    assert set(np.unique(a)) <= {0.0, 1.0} and a.sum() > 0
    full = greedy_schedule(r, sc.objective("min"))
    assert not np.array_equal(full, a)  # the full run averages its 60 rounds


@pytest.mark.parametrize("objective", ["min", "weighted-min"])
@pytest.mark.parametrize("m,k", [(1, 5), (2, 5), (3, 8), (6, 4)])
def test_column_generation_equals_the_lp(objective, m, k):
    """The schedule LP by column generation over per-slot matchings and as one LP (HiGHS):
    the same optimum (two formulations of one program), also with zero-rate links and more
    UAVs than users; the schedule is feasible and the gap to the Lagrangian bound closed.
    Warm-started from the first solve's matchings on new rates, it is again the LP's optimum."""
    from uavcvx.blocks.scheduling import maxmin_colgen

    rng = np.random.default_rng(10 * m + k)
    w = rng.uniform(0.5, 3.0, k).tolist()
    sc = uavcvx.Scenario.random(k, m, 10.0, side=800.0, rng=m, weights=w)
    obj = sc.objective(objective)
    for trial in range(3):
        r = rng.uniform(0.0, 3.0, (m, k, sc.n_slots))
        r[rng.uniform(size=r.shape) < 0.3] = 0.0
        lp = ScheduleBlock(sc, objective, "highs")
        cg = ScheduleBlock(sc, objective, "colgen")
        a1, res1 = lp.solve_rates(r)
        a2, res2 = cg.solve_rates(r)
        assert res2.backend == "colgen" and res2.status == "optimal" and res2.extras["gap"] <= 1e-7
        assert res2.objective == pytest.approx(res1.objective, rel=1e-7)
        assert np.all(a2[r <= 0] == 0) and np.all(a2 >= 0)
        assert np.all(a2.sum(axis=1) <= 1 + 1e-9) and np.all(a2.sum(axis=0) <= 1 + 1e-9)
        r2 = r * rng.uniform(0.8, 1.2, r.shape)
        before = obj.value(np.einsum("mkn,mkn->k", a2, r2) / sc.n_slots)
        a3, res3 = cg.solve_rates(r2)  # warm: the first solve's matchings start the master
        assert res3.extras["warm_start"]
        _, ref = lp.solve_rates(r2)
        assert res3.objective == pytest.approx(ref.objective, rel=1e-7) and res3.objective >= before - 1e-12
        direct, info = maxmin_colgen(r2, obj.scales(k), max_rounds=1)
        assert info["iterations"] == 1 and info["status"] in ("optimal", "iteration_limit")
        assert np.all(direct.sum(axis=1) <= 1 + 1e-9) and np.all(direct.sum(axis=0) <= 1 + 1e-9)


def test_column_generation_on_identical_slots_equals_the_lp():
    """Hovering UAVs give every slot the same rates: column generation treats them as one
    class (one matching search, capacity N) and still reaches the LP's optimum, with a
    schedule feasible in every slot; a partly hovering start splits into fewer classes."""
    from uavcvx.blocks.scheduling import maxmin_colgen, maxmin_lp

    sc = uavcvx.Scenario.random(9, 3, 20.0, side=1500.0, rng=2)
    p = np.full((3, sc.n_slots), sc.p_max)
    for init, classes in (("static", 1), ("hover_tour", None)):
        q = initial_trajectory(sc, init, np.random.default_rng(0))
        r = channel.rates(sc, q, p)
        a, info = maxmin_colgen(r, np.ones(9))
        a_lp, _ = maxmin_lp(r, np.ones(9))
        assert info["status"] == "optimal"
        if classes is not None:
            assert info["classes"] == classes
        else:
            assert 1 < info["classes"] < sc.n_slots
        value = np.einsum("mkn,mkn->k", a, r).min()
        assert value == pytest.approx(np.einsum("mkn,mkn->k", a_lp, r).min(), rel=1e-7)
        assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
        # a class's matchings are laid end to end over its slots: only slots at the seams
        # mix two matchings, the others take one whole (as a vertex would)
        fractional = np.any((a > 1e-9) & (a < 1 - 1e-9), axis=(0, 1))
        assert fractional.sum() <= len(info["pool"])


def test_auto_schedule_solver_takes_column_generation_above_its_size(monkeypatch):
    """``solver="auto"``: column generation for the epigraph kinds above COLGEN_MIN_LINKS
    links, the LP below; never for the other kinds. A BCD run with it is monotone and feasible
    and ends where the LP-scheduled run ends (same program, to solver tolerance)."""
    from uavcvx.blocks import scheduling

    sc = uavcvx.Scenario.random(5, 2, 12.0, side=1000.0, rng=6)
    assert ScheduleBlock(sc, "min").solver == "highs"
    ref = uavcvx.solve(sc, "sca", init="kmeans", max_iter=4)
    monkeypatch.setattr(scheduling, "COLGEN_MIN_LINKS", 0)
    assert ScheduleBlock(sc, "min").solver == "colgen" and ScheduleBlock(sc, "weighted-min").solver == "colgen"
    assert ScheduleBlock(sc, "mean").solver == "assignment" and ScheduleBlock(sc, "pf").solver == "clarabel"
    sol = uavcvx.solve(sc, "sca", init="kmeans", max_iter=4)
    objs = [h["objective"] for h in sol.history]
    assert all(b >= a - 1e-9 for a, b in zip(objs, objs[1:]))
    assert {h["blocks"]["schedule"]["backend"] for h in sol.history[1:]} == {"colgen"}
    assert uavcvx.check(sc, sol).ok
    assert sol.history[0]["objective"] == pytest.approx(ref.history[0]["objective"], rel=1e-6)
    assert sol.objective == pytest.approx(ref.objective, rel=2e-2)
    with pytest.raises(uavcvx.OptionsError, match="colgen"):
        ScheduleBlock(sc, "pf", "colgen")


def test_column_generation_tail_falls_back_to_the_one_lp(monkeypatch):
    """A block whose column generation reaches its round limit solves the one LP instead: the
    LP's optimum, with the cut-short column generation recorded."""
    from uavcvx.blocks import scheduling

    sc = uavcvx.Scenario.random(8, 3, 20.0, side=1500.0, rng=5)
    q = initial_trajectory(sc, "kmeans", np.random.default_rng(0))
    p = np.full((3, sc.n_slots), sc.p_max)
    _, ref = ScheduleBlock(sc, "min", "highs").solve(q, p)
    monkeypatch.setattr(scheduling, "COLGEN_MAX_ROUNDS", 1)
    a, res = ScheduleBlock(sc, "min", "colgen").solve(q, p)
    assert res.backend == "highs" and res.extras["colgen"]["raw_status"] == "round limit"
    assert res.objective == pytest.approx(ref.objective, rel=1e-9)
    assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok


def test_a_warm_start_past_its_iteration_limit_is_abandoned_for_the_cold_optimum(monkeypatch):
    """The direct LP's warm start runs at most WARM_ITERATION_SHARE of its basis's cold
    iterations; past that it is solved cold, to the cold solve's optimum, and says so. A warm
    start within the limit stays warm and keeps the cold count for the next one."""
    from uavcvx.blocks import scheduling
    from uavcvx.blocks.scheduling import maxmin_lp

    sc = uavcvx.Scenario.random(8, 3, 30.0, side=1500.0, rng=5)
    p = np.full((3, sc.n_slots), sc.p_max)
    r1 = channel.rates(sc, initial_trajectory(sc, "circle", np.random.default_rng(0)), p)
    r2 = channel.rates(sc, initial_trajectory(sc, "hover_tour", np.random.default_rng(0)), p)
    ones = np.ones(8)
    _, first = maxmin_lp(r1, ones)
    assert first["warm_start"] is False and first["basis"][2] == first["iterations"] > 0
    a_cold, cold = maxmin_lp(r2, ones)
    value = np.einsum("mkn,mkn->k", a_cold, r2).min()
    # within the limit: warm, the cold count carried on
    a_warm, warm = maxmin_lp(r2 * (1 + 1e-3), ones, basis=first["basis"])
    assert warm["warm_start"] is True and warm["basis"][2] == first["iterations"]
    # a limit of one iteration: abandoned, then the cold optimum
    monkeypatch.setattr(scheduling, "WARM_ITERATION_SHARE", 0.0)
    monkeypatch.setattr(scheduling, "WARM_MIN_ITERATIONS", 1)
    a, info = maxmin_lp(r2, ones, basis=first["basis"])
    assert info["warm_start"] == "abandoned" and info["status"] == "optimal"
    assert info["iterations"] == cold["iterations"] + 1
    assert np.einsum("mkn,mkn->k", a, r2).min() == pytest.approx(value, rel=1e-7)
    assert uavcvx.check(sc, trajectory=initial_trajectory(sc, "hover_tour", np.random.default_rng(0)),
                        power=p, schedule=a).ok
    assert info["basis"][2] == cold["iterations"]
    # an interior-point cold solve records no simplex count: its warm starts are not limited
    _, ipm = maxmin_lp(r1, ones, options={"solver": "ipm", "run_crossover": "on", "presolve": "off"})
    assert ipm["status"] == "optimal" and ipm["basis"][2] is None
    _, free = maxmin_lp(r2, ones, basis=ipm["basis"])
    assert free["warm_start"] is True and free["status"] == "optimal"
    # nor is one under the caller's own iteration limit: that limit stands
    _, own = maxmin_lp(r2, ones, basis=first["basis"], options={"simplex_iteration_limit": 1})
    assert own["warm_start"] is True and own["status"] == "iteration_limit"
