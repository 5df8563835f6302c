"""Hand-over extrapolation (uavcvx.handovers, BCDDriver.handover_step, solve(handovers=...))."""
import dataclasses

import numpy as np
import pytest

import uavcvx
from uavcvx.handovers import extend_handovers, served_users


def _schedule(served, n_users):
    """A binary schedule (M, K, N) from the served users (M, N), -1 silent."""
    served = np.asarray(served)
    a = np.zeros((served.shape[0], n_users, served.shape[1]))
    m, n = np.nonzero(served >= 0)
    a[m, served[m, n], n] = 1.0
    return a


def _sums_hold(a):
    return a.sum(axis=1).max() <= 1 + 1e-12 and a.sum(axis=0).max() <= 1 + 1e-12


def test_served_users_marks_silent_and_time_shared_slots():
    a = np.zeros((1, 3, 4))
    a[0, 2, 0] = 1.0
    a[0, 1, 1] = 0.7
    a[0, 0, 2], a[0, 1, 2] = 0.5, 0.5  # time-shared: no user above one half
    np.testing.assert_array_equal(served_users(a), [[2, 1, -1, -1]])


@pytest.mark.parametrize("d", [1, -1])
def test_a_drifting_hand_over_moves_on_the_way_it_moved(d):
    # user 0 on slots 0-4, user 1 on 5-9; the hand-over then moved one slot (right for d = +1:
    # user 0 took slot 5; left for d = -1: user 1 took slot 4)
    before = np.array([[0] * 5 + [1] * 5])
    now = before.copy()
    now[0, 5 if d == 1 else 4] = 0 if d == 1 else 1
    a = _schedule(now, 2)
    moved_a, moved = extend_handovers(a, before, now, span=2)
    expect = now.copy()
    if d == 1:
        expect[0, 6:8] = 0
    else:
        expect[0, 2:4] = 1
    assert moved == 2
    np.testing.assert_array_equal(served_users(moved_a), expect)
    assert _sums_hold(moved_a)
    np.testing.assert_array_equal(a, _schedule(now, 2))  # the input is not changed
    # no move, no drift: nothing to extend
    assert extend_handovers(a, now, now, span=3)[1] == 0
    assert extend_handovers(a, before, now, span=0)[1] == 0


def test_a_hand_over_stops_where_the_user_is_served_by_another_uav_or_the_old_user_ends():
    before = np.array([[0] * 4 + [1] * 6, [2] * 10])
    now = before.copy()
    now[0, 4] = 0  # UAV 0's hand-over from user 0 to 1 moved right
    now[1, 6] = 0  # UAV 1 serves user 0 in slot 6: UAV 0 cannot take it
    a = _schedule(now, 3)
    out, moved = extend_handovers(a, before, now, span=5)
    assert moved == 1 and served_users(out)[0, 5] == 0 and served_users(out)[0, 6] == 1
    assert _sums_hold(out)
    # slots of a third user end the move too
    before2 = np.array([[0] * 4 + [1] * 2 + [2] * 4])
    now2 = before2.copy()
    now2[0, 4] = 0
    out2, moved2 = extend_handovers(_schedule(now2, 3), before2, now2, span=5)
    assert moved2 == 1
    np.testing.assert_array_equal(served_users(out2), [[0] * 6 + [2] * 4])


def test_the_slots_are_taken_cyclically():
    before = np.array([[1] * 8 + [0] * 2])  # user 0 on slots 8, 9
    now = before.copy()
    now[0, 7] = 0  # the hand-over from 1 to 0 moved left, so the one from 0 to 1 at slot 9 / 0 ...
    now[0, 0] = 0  # ... and the other one moved right across the period's end
    out, moved = extend_handovers(_schedule(now, 2), before, now, span=2)
    assert moved == 4
    np.testing.assert_array_equal(served_users(out), [[0, 0, 0, 1, 1, 0, 0, 0, 0, 0]])


def test_a_solve_with_hand_over_steps_is_monotone_feasible_and_records_them():
    sc = uavcvx.Scenario.random(6, 2, 60.0, rng=3)
    sol = uavcvx.solve(sc, init="kmeans", handovers=True)
    assert uavcvx.check(sc, sol).ok
    obj = [h["objective"] for h in sol.history]
    assert all(b >= a for a, b in zip(obj, obj[1:]))
    steps = [(i, h["blocks"]["trajectory"]["handover"]) for i, h in enumerate(sol.history)
             if "handover" in h.get("blocks", {}).get("trajectory", {})]
    kept = [(i, s) for i, s in steps if s["accepted"]]
    assert steps and kept  # tried, and kept at least once on this layout
    for i, s in kept:  # a kept step rose above the iteration before, and is the iteration's trajectory step
        assert s["objective"] > obj[i - 1] and s["moved"] > 0 and 1 <= s["span"] <= 4
        assert sol.history[i]["blocks"]["trajectory"]["accepted"]
    assert sol.options["handovers"] is True and "handovers" not in sol.options["scale_defaults"]
    off = uavcvx.solve(sc, init="kmeans", handovers=False, max_iter=3)
    assert not any("handover" in h.get("blocks", {}).get("trajectory", {}) for h in off.history)


@pytest.mark.parametrize("init", ["kmeans", "portfolio"])
def test_the_own_step_beside_the_trial_changes_nothing_but_the_time(init):
    # with a free worker (threads=2) each hand-over trial has the iteration's own trajectory step
    # running beside it; the run must be the one the steps make one after the other (threads=1)
    sc = uavcvx.Scenario.random(6, 2, 60.0, rng=3)
    one = uavcvx.solve(sc, init=init, handovers=True, threads=1)
    two = uavcvx.solve(sc, init=init, handovers=True, threads=2)
    assert len(one.history) == len(two.history)
    for a, b in zip(one.history, two.history):
        assert (a["objective"], a["radius_q"], a["radius_p"], a["accepted"]) == \
            (b["objective"], b["radius_q"], b["radius_p"], b["accepted"])
    np.testing.assert_array_equal(one.trajectory, two.trajectory)
    np.testing.assert_array_equal(one.schedule, two.schedule)
    assert uavcvx.check(sc, two).ok

    def beside(sol):
        return [h["blocks"]["trajectory"]["handover"].get("beside") for h in sol.history
                if "handover" in h.get("blocks", {}).get("trajectory", {})]
    assert set(beside(one)) == {None}  # one thread: the steps one after the other
    # both ends of a trial beside the own step happened: kept (the own step undone) and not;
    # a single start always has the free worker, racing members (several at once) do not
    assert {"own step used", "own step not used"} <= set(beside(two))
    assert set(beside(two)) == {"own step used", "own step not used"} or init == "portfolio"


def test_sigint_during_trials_beside_the_own_step_gives_status_interrupted():
    # Ctrl-C while a hand-over trial and the own step run at once: both stop, the run ends
    # "interrupted" at a feasible point (in a subprocess, so that a hang fails this test only)
    import signal
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import uavcvx
        sc = uavcvx.Scenario.random(8, 3, 90.0, rng=3)
        def tick(rec):
            print("tick", flush=True)
        sol = uavcvx.solve(sc, init="kmeans", handovers=True, threads=2, callback=tick)
        beside = [h["blocks"]["trajectory"]["handover"].get("beside") for h in sol.history
                  if "handover" in h.get("blocks", {}).get("trajectory", {})]
        print(sol.status, uavcvx.check(sc, sol).ok, "own step used" in beside, flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(6):  # trials start at the third iteration
            assert proc.stdout.readline().strip() == "tick"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert out.strip().splitlines()[-1] == "interrupted True True"


@pytest.mark.parametrize("handovers, in_coarse", [(None, True), ("coarse", True), (False, False), (True, True)])
def test_the_coarse_run_tries_hand_overs_by_default_and_the_fine_run_only_when_asked(handovers, in_coarse):
    from uavcvx.multilevel import coarse_scenario

    sc = uavcvx.Scenario.random(6, 2, 60.0, rng=3)
    seen = []
    sol = uavcvx.solve(sc, init="kmeans", coarsen=2, handovers=handovers, max_iter=12, callback=seen.append)

    def trials(records):
        return sum("handover" in r["blocks"].get("trajectory", {}) for r in records)

    coarse_records = [dataclasses.asdict(r) for r in seen if r.phase == "coarse"]
    assert coarse_records and sol.options["coarse"]["applied"]
    assert sol.options["coarse"]["handovers"] is in_coarse
    assert (trials(coarse_records) > 0) is in_coarse
    assert (trials(sol.history) > 0) is (handovers is True)
    assert sol.options["handovers"] == ("coarse" if handovers is None else handovers)
    assert "handovers" not in sol.options["scale_defaults"]  # a given coarsen is not a size default
    # the coarse run is the coarse scenario's own solve with (or without) the trials
    alone = uavcvx.solve(coarse_scenario(sc, 2), init="kmeans", handovers=in_coarse, max_iter=12)
    assert sol.options["coarse"]["objective"] == pytest.approx(alone.objective, rel=1e-9)
    assert uavcvx.check(sc, sol).ok


def test_handovers_takes_only_a_bool_coarse_or_none():
    sc = uavcvx.Scenario.random(4, 2, 20.0, rng=1)
    for bad in ("fine", 1, np.array([True])):
        with pytest.raises(uavcvx.OptionsError, match="handovers"):
            uavcvx.solve(sc, handovers=bad, max_iter=1)
    with pytest.raises(uavcvx.OptionsError, match="not of nonconvex"):
        uavcvx.solve(sc, "nonconvex", handovers="coarse", max_iter=1)
