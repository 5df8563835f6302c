"""Coarse to fine (``solve(coarsen=f)``, :mod:`uavcvx.multilevel`)."""
import math

import numpy as np
import pytest

import uavcvx
from uavcvx.errors import OptionsError
from uavcvx.init import INITS, initial_trajectory
from uavcvx.multilevel import MIN_COARSE_SLOTS, coarse_scenario, coarse_slots, refine

from .conftest import small


def test_refine_interpolates_linearly_in_time_and_keeps_the_ends():
    q = np.array([[[0.0, 0.0], [10.0, 20.0], [0.0, 0.0]]])  # (1, 3, 2): out and back
    p = np.array([[0.1, 0.0, 0.1]])
    qf, pf = refine(q, p, 5)
    assert qf.shape == (1, 5, 2) and pf.shape == (1, 5)
    np.testing.assert_allclose(qf[0], [[0, 0], [5, 10], [10, 20], [5, 10], [0, 0]])
    np.testing.assert_allclose(pf[0], [0.1, 0.05, 0.0, 0.05, 0.1])
    with pytest.raises(ValueError):
        refine(q, p, 2)


def test_coarse_scenario_raises_the_separation_by_one_coarse_step():
    sc = small(n_users=5, n_uavs=3, period=30.0)
    cs = coarse_scenario(sc, 3)
    assert cs.n_slots == coarse_slots(sc, 3) == 20
    step = sc.v_max * sc.period / cs.n_slots
    assert cs.d_min == pytest.approx(math.hypot(sc.d_min, step), rel=2e-3)
    assert cs.d_min > math.hypot(sc.d_min, step)
    assert (cs.v_max, cs.period, cs.p_max) == (sc.v_max, sc.period, sc.p_max)
    np.testing.assert_array_equal(cs.users, sc.users)


def _spin(sc_coarse, radius):
    """Two UAVs antipodal on a circle of ``radius`` about the origin, turning together at the
    coarse scenario's top speed out and back: their distance is ``2 radius`` at every coarse
    slot, and the worst case for the separation between slots."""
    nc = sc_coarse.n_slots
    chord = sc_coarse.max_step * (1 - 1e-6)
    dtheta = 2 * math.asin(chord / (2 * radius))
    half = (nc - 1) // 2
    k = np.concatenate([np.arange(half + 1), np.arange(nc - half - 2, -1, -1)])
    theta = dtheta * k
    a = radius * np.stack([np.cos(theta), np.sin(theta)], -1)
    return np.stack([a, -a]) + 500.0


@pytest.mark.parametrize("factor", [2, 3])
def test_the_refined_worst_case_keeps_d_min_and_the_unraised_one_does_not(factor):
    sc = small(n_users=4, n_uavs=2, period=40.0)
    cs = coarse_scenario(sc, factor)
    p = np.full((2, cs.n_slots), sc.p_max)
    zero_c = np.zeros((2, sc.n_users, cs.n_slots))
    zero = np.zeros((2, sc.n_users, sc.n_slots))
    q_c = _spin(cs, cs.d_min / 2)
    assert uavcvx.check(cs, trajectory=q_c, power=p, schedule=zero_c).ok
    qf, pf = refine(q_c, p, sc.n_slots)
    assert uavcvx.check(sc, trajectory=qf, power=pf, schedule=zero).ok
    # the same path at the fine scenario's own d_min between coarse slots comes too close
    naive = sc.replace(n_slots=cs.n_slots)
    q_n = _spin(naive, sc.d_min / 2 * (1 + 1e-3))
    assert uavcvx.check(naive, trajectory=q_n, power=p, schedule=zero_c).ok
    qf, pf = refine(q_n, p, sc.n_slots)
    assert not uavcvx.check(sc, trajectory=qf, power=pf, schedule=zero).ok


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_named_start_of_the_coarse_scenario_refines_to_a_feasible_point(seed):
    sc = uavcvx.Scenario.random(6, 3, 45.0, side=1500.0, rng=seed)
    cs = coarse_scenario(sc, 2)
    zero = np.zeros((3, sc.n_users, sc.n_slots))
    for name in INITS:
        q = initial_trajectory(cs, name, np.random.default_rng(seed))
        p = np.random.default_rng(seed).uniform(0, sc.p_max, (3, cs.n_slots))
        p[:, -1] = p[:, 0]
        qf, pf = refine(q, p, sc.n_slots)
        assert uavcvx.check(sc, trajectory=qf, power=pf, schedule=zero).ok, name


def test_solve_coarse_to_fine_is_feasible_monotone_and_recorded():
    sc = small(n_users=5, n_uavs=2, period=20.0, seed=4)
    sol = uavcvx.solve(sc, coarsen=2, max_iter=8)
    rec = sol.options["coarse"]
    assert rec["applied"] and rec["factor"] == 2 and rec["n_slots"] == 20
    assert rec["d_min"] > sc.d_min and rec["iterations"] >= 1 and rec["time"] > 0
    assert rec["portfolio"]["winner"] in {m["name"] for m in rec["portfolio"]["members"]}
    assert sol.race is rec["portfolio"]
    assert sol.options["init"] == "portfolio" and sol.options["coarsen"] == 2
    assert sol.trajectory.shape == (2, sc.n_slots, 2)
    assert uavcvx.check(sc, sol).ok
    obj = [h["objective"] for h in sol.history]
    assert all(b >= a - 1e-12 for a, b in zip(obj, obj[1:]))
    assert sol.objective >= obj[0] - 1e-12


def test_the_fine_run_starts_at_the_refined_coarse_design():
    sc = small(n_users=4, n_uavs=2, period=20.0, seed=3)
    # max_iter bounds each of the two runs: here the coarse run is its start alone
    sol = uavcvx.solve(sc, init="circle", coarsen=2, max_iter=0)
    coarse = uavcvx.solve(coarse_scenario(sc, 2), init="circle", max_iter=0)
    q, p = refine(coarse.trajectory, coarse.power, sc.n_slots)
    np.testing.assert_allclose(sol.trajectory, q)
    np.testing.assert_allclose(sol.power, p)
    assert sol.options["coarse"]["objective"] == pytest.approx(coarse.objective, rel=1e-12)


def test_too_few_coarse_slots_leave_the_solve_as_it_was():
    sc = small(n_users=4, n_uavs=2, period=12.0)  # 24 slots: 12 coarse ones
    assert coarse_slots(sc, 2) < MIN_COARSE_SLOTS
    sol = uavcvx.solve(sc, init="kmeans", coarsen=2, max_iter=5)
    plain = uavcvx.solve(sc, init="kmeans", max_iter=5)
    assert not sol.options["coarse"]["applied"] and "coarse slots" in sol.options["coarse"]["why"]
    assert sol.objective == plain.objective


def test_a_callback_stop_in_the_coarse_run_stops_the_solve_with_a_feasible_point():
    sc = small(n_users=4, n_uavs=2, period=20.0)
    calls = []

    def stop(record):
        calls.append(record)
        return False

    sol = uavcvx.solve(sc, init="kmeans", coarsen=2, callback=stop)
    assert len(calls) == 1 and sol.status == "callback" and sol.iterations == 0
    assert sol.options["coarse"]["status"] == "callback"
    assert uavcvx.check(sc, sol).ok


@pytest.mark.parametrize("bad", [0, -2, 2.5, "2", True])
def test_coarsen_must_be_a_positive_integer(bad):
    with pytest.raises(OptionsError, match="coarsen"):
        uavcvx.solve(small(), coarsen=bad)


def test_coarse_to_fine_in_3d_carries_the_altitude():
    sc = uavcvx.Scenario.random(4, 2, 20.0, side=1000.0, rng=2, altitude=(80.0, 200.0))
    sol = uavcvx.solve(sc, coarsen=2, max_iter=3)
    assert sol.options["coarse"]["applied"]
    assert sol.altitude.shape == (2, sc.n_slots) and uavcvx.check(sc, sol).ok
    # the separation of the coarse scenario counts the climb of one coarse slot too
    cs = coarse_scenario(sc, 2)
    step = math.hypot(sc.v_max, sc.v_climb) * sc.period / cs.n_slots
    assert cs.d_min == pytest.approx(math.hypot(sc.d_min, step), rel=2e-3)


# --- the large-network defaults (uavcvx.bcd.scale_defaults) ---------------------------------

def _with_links(links):
    """A scenario of exactly ``links`` links M K N (M = 2, K = 4, N = links / 8)."""
    return uavcvx.Scenario(users=[[0, 0], [400, 0], [0, 400], [400, 400]], n_uavs=2, period=links / 16.0,
                           n_slots=links // 8)


def test_scale_defaults_switch_at_their_thresholds_for_sca_and_hybrid_only():
    from uavcvx.bcd import COARSEN_MIN_LINKS, SCALE_BOUND, SCALE_COARSEN, SOC_MIN_LINKS, scale_defaults

    assert COARSEN_MIN_LINKS < SOC_MIN_LINKS
    coarse, below = _with_links(COARSEN_MIN_LINKS), _with_links(COARSEN_MIN_LINKS - 8)
    soc, below_soc = _with_links(SOC_MIN_LINKS), _with_links(SOC_MIN_LINKS - 8)
    by_size = ["coarsen", "handovers"]
    for method in ("sca", "hybrid"):
        assert scale_defaults(below, method) == ("exp", 1, False, [])
        assert scale_defaults(coarse, method) == ("exp", SCALE_COARSEN, "coarse", by_size)
        assert scale_defaults(below_soc, method) == ("exp", SCALE_COARSEN, "coarse", by_size)
        # with the soc bound by size as well
        assert scale_defaults(soc, method) == (SCALE_BOUND, SCALE_COARSEN, "coarse", ["trajectory_bound", *by_size])
    for method in ("static", "circular", "nonconvex"):
        assert scale_defaults(soc, method) == ("exp", 1, False, [])
    # what is given is kept, and only the rest is set by size
    assert scale_defaults(soc, "sca", trajectory_bound="exp") == ("exp", SCALE_COARSEN, "coarse", by_size)
    assert scale_defaults(soc, "sca", coarsen=1) == (SCALE_BOUND, 1, False, ["trajectory_bound"])
    assert scale_defaults(soc, "sca", handovers=False) == (SCALE_BOUND, SCALE_COARSEN, False,
                                                           ["trajectory_bound", "coarsen"])
    assert scale_defaults(coarse, "sca", handovers=False) == ("exp", SCALE_COARSEN, False, ["coarsen"])
    assert scale_defaults(coarse, "sca", handovers=True) == ("exp", SCALE_COARSEN, True, ["coarsen"])
    # a given coarsening brings the coarse run's trials (with either bound), but not as a
    # large-network default
    assert scale_defaults(below, "sca", coarsen=2) == ("exp", 2, "coarse", [])
    assert scale_defaults(below, "sca", trajectory_bound="soc", coarsen=2) == ("soc", 2, "coarse", [])
    # the soc bound only where the sca block is Clarabel's [23] cone program; coarsening from named starts
    assert scale_defaults(soc, "sca", "osqp") == ("exp", SCALE_COARSEN, "coarse", by_size)
    assert scale_defaults(soc.replace(channel="urban"), "sca")[:3] == ("exp", SCALE_COARSEN, "coarse")
    assert scale_defaults(soc, "sca", init=np.zeros((2, soc.n_slots, 2))) == (SCALE_BOUND, 1, False,
                                                                              ["trajectory_bound"])


def test_a_large_network_default_solve_is_the_solve_with_those_options_named(monkeypatch):
    import uavcvx.bcd as bcd

    sc = small(n_users=4, n_uavs=2, period=40.0, seed=5)  # N = 80: 20 coarse slots at factor 4
    links = sc.n_uavs * sc.n_users * sc.n_slots
    monkeypatch.setattr(bcd, "COARSEN_MIN_LINKS", links)
    monkeypatch.setattr(bcd, "SOC_MIN_LINKS", links)
    auto = uavcvx.solve(sc, max_iter=4)
    named = uavcvx.solve(sc, max_iter=4, trajectory_bound=bcd.SCALE_BOUND, coarsen=bcd.SCALE_COARSEN)
    assert auto.options["scale_defaults"] == ["trajectory_bound", "coarsen", "handovers"]
    assert named.options["scale_defaults"] == []
    assert auto.options["trajectory_bound"] == "soc" and auto.options["coarsen"] == 4
    assert auto.options["handovers"] == named.options["handovers"] == "coarse"
    assert auto.options["coarse"]["handovers"] is True
    assert auto.options["coarse"]["applied"] and auto.options["coarse"]["n_slots"] == 20
    assert uavcvx.check(sc, auto).ok
    assert auto.objective == pytest.approx(named.objective, rel=1e-9)
    np.testing.assert_allclose(auto.trajectory, named.trajectory, atol=1e-6)
    assert "by size    trajectory_bound soc, coarsen 4, handovers coarse" in auto.summary()
    assert "by size" not in named.summary()
    # one link fewer than the thresholds: the small-network defaults, recorded as not set by size
    monkeypatch.setattr(bcd, "COARSEN_MIN_LINKS", links + 1)
    monkeypatch.setattr(bcd, "SOC_MIN_LINKS", links + 1)
    small_sol = uavcvx.solve(sc, max_iter=1)
    assert small_sol.options["scale_defaults"] == [] and small_sol.options["trajectory_bound"] == "exp"
    assert small_sol.options["coarsen"] == 1 and "coarse" not in small_sol.options
    assert small_sol.options["handovers"] is False


def test_the_replayed_stopping_rule_ends_where_a_run_with_that_tol_ends():
    # solvers/bench_fine_tol replays the rule on one recorded history for several tolerances:
    # a run with a looser tol is a prefix of the tighter run, cut where the replay says
    from solvers.bench_fine_tol import replay_stop

    sc = small(n_users=4, n_uavs=2, period=20.0, seed=3)
    tight = uavcvx.solve(sc, init="kmeans", tol=1e-5, max_iter=40)
    loose = uavcvx.solve(sc, init="kmeans", tol=2e-3, max_iter=40)
    assert loose.history[-1]["stopped"] == "converged"
    assert not any(h.get("trust_region_reset") for h in tight.history)
    obj_t = [h["objective"] for h in tight.history]
    obj_l = [h["objective"] for h in loose.history]
    stop = replay_stop(obj_t, 2e-3)
    assert stop == len(obj_l) - 1 < len(obj_t) - 1
    np.testing.assert_allclose(obj_l, obj_t[:stop + 1], rtol=1e-9)
    assert replay_stop(obj_l, 2e-3) == len(obj_l) - 1
