"""The raced start portfolio (the default start of sca and hybrid) and the stopping rule."""
import numpy as np
import pytest

import uavcvx
from uavcvx import bcd
from uavcvx.portfolio import PORTFOLIO, portfolio_members

from .conftest import small


@pytest.mark.parametrize("objective", ["min", "pf"])
def test_portfolio_result_never_below_any_member_and_recorded(objective):
    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    sol = uavcvx.solve(sc, "sca", objective, max_iter=20)
    assert sol.options["init"] == "portfolio"
    race = sol.options["portfolio"]
    assert [m["name"] for m in race["members"]] == list(PORTFOLIO)
    seen = [v for m in race["members"] for v in [m["start"], *m["rungs"]]]
    assert sol.objective >= max(seen) - 1e-12
    # every member's start is what that start gives on its own, schedule optimised
    for m in race["members"]:
        alone = uavcvx.solve(sc, "sca", objective, init=m["name"], max_iter=0)
        assert m["start"] == pytest.approx(alone.objective, rel=1e-9)
    # one winner, who survived every rung; the others left at a rung and ran no further, or
    # were finalists (pruned behind the leader, or run to their end and beaten)
    from uavcvx.portfolio import FINALISTS

    assert race["winner"] in race["rungs"][-1]["survivors"]
    assert len(race["rungs"][-1]["survivors"]) == FINALISTS
    for m in race["members"]:
        if m["name"] == race["winner"]:
            assert m["left_at"] is None and m["final"] == pytest.approx(sol.objective, rel=1e-12)
        elif m["name"] in race["rungs"][-1]["survivors"]:
            assert m["left_at"] in (None, "pruned") and m["final"] <= sol.objective + 1e-12
        else:
            assert m["left_at"] == len(m["rungs"])
    assert uavcvx.check(sc, sol).ok
    # with one power-step setting throughout (by default the race takes 1 and the survivor 6
    # after it), the winner's run is the one it makes alone: racing does not perturb it
    live = uavcvx.solve(sc, "sca", objective, max_iter=20, power_steps=1)
    alone = uavcvx.solve(sc, "sca", objective, init=live.options["portfolio"]["winner"], max_iter=20,
                         power_steps=1)
    assert len(alone.history) == len(live.history)
    for a, b in zip(alone.history, live.history):
        assert a["objective"] == pytest.approx(b["objective"], rel=1e-9)
    assert "won by " + race["winner"] in sol.summary()


def test_a_member_whose_start_another_member_has_is_run_once():
    """With three users under three UAVs in a 50 m square the K-means members' starts coincide
    (each UAV parked above its own user's cluster): each start is run once, the others are
    named as its duplicates, and the answer is still never below any start."""
    sc = uavcvx.Scenario.random(3, 3, 12.0, side=50.0, rng=1)
    starts = dict(portfolio_members(sc, "min"))
    sol = uavcvx.solve(sc, "sca", max_iter=4)
    race = sol.options["portfolio"]
    raced = [m["name"] for m in race["members"]]
    assert raced == ["circle", "kmeans"] and race["duplicates"] == {"kmeans_circles": "kmeans",
                                                                     "hover_tour": "kmeans"}
    for name, same in race["duplicates"].items():
        assert np.array_equal(starts[name], starts[same])
    for a in raced:  # the raced starts differ from each other
        assert all(a == b or not np.array_equal(starts[a], starts[b]) for b in raced)
    assert sol.objective >= max(m["start"] for m in race["members"]) - 1e-12
    assert "kmeans_circles = kmeans, hover_tour = kmeans: each start run once" in sol.summary() and uavcvx.check(sc, sol).ok
    # distinct starts: nothing is left out (the default scenario races all four)
    assert uavcvx.solve(small(n_users=5, n_uavs=2, period=12.0, seed=4), "sca", max_iter=1
                        ).options["portfolio"]["duplicates"] == {}


def test_portfolio_members_feasible_and_mean_hovers():
    sc = uavcvx.Scenario.random(6, 1, 20.0, rng=3)
    names = [n for n, _ in portfolio_members(sc, "mean")]
    assert names == list(PORTFOLIO) + [f"hover_user_{k}" for k in range(6)]
    assert [n for n, _ in portfolio_members(sc, "min")] == list(PORTFOLIO)
    for m in (1, 2, 3, 5):
        sc = uavcvx.Scenario.random(7, m, 30.0, rng=m)
        zero = np.zeros((m, 7, sc.n_slots))
        for name, q in portfolio_members(sc, "mean"):
            rep = uavcvx.check(sc, trajectory=q, power=np.full((m, sc.n_slots), sc.p_max), schedule=zero)
            assert rep.ok, (m, name, rep.message)


def test_hover_tour_hovers_above_users():
    """One UAV, a short tour: it flies the legs at full speed and hovers above every user."""
    users = np.array([[0.0, 0.0], [400.0, 0.0], [400.0, 300.0]])
    sc = uavcvx.Scenario(users, 1, 60.0)
    q = uavcvx.initial_trajectory(sc, "hover_tour", rng=0)[0]
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert np.all(steps <= sc.max_step * (1 + 1e-9))
    moving = int(np.sum(steps > 1e-9))
    # legs of 400, 300 and 500 m at (just under) 25 m a step: 16 + 12 + 20, plus one each at most
    assert 48 <= moving <= 51
    spare = sc.n_slots - 1 - moving
    for w in users:  # the spare slots shared out as hovers above the three users
        assert np.sum(np.linalg.norm(q - w, axis=1) < 1e-9) >= spare // 3


def test_window_rule_goes_on_where_one_small_gain_stopped_the_run():
    """window=1 (stop at the first iteration of small gain, the old rule) against the default
    window of 5, from the same start with one power step per iteration ([23]'s BCD, the default
    from a single start, where the slow power gains that stopped the old rule early are). On
    each case: the same path up to the early stop, then more iterations and an answer at least
    as high, feasible. On at least one of the two the window ends more than 1 % higher: seed 12
    on one machine (19 against 35 iterations, +2.1 %), seed 5 on another (22 against 44, +1.5 %;
    same code; presumably the processors' floating point differs, and these long BCD paths pass
    it on)."""
    gains = []
    for seed in (5, 12):
        sc = small(n_users=4, n_uavs=2, period=12.0, seed=seed)
        early = uavcvx.solve(sc, "sca", "min", init="circle", window=1, max_iter=60, power_steps=1, joint_step=False)
        full = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=60, power_steps=1, joint_step=False)
        assert early.history[-1]["stopped"] == "converged" and early.iterations < 40
        assert full.iterations > early.iterations
        for a, b in zip(early.history[:-1], full.history):  # the same path up to the early stop
            assert a["objective"] == pytest.approx(b["objective"], rel=1e-9)
        assert full.objective >= early.objective
        last = [r["objective"] for r in full.history]
        if full.history[-1]["stopped"] == "converged":
            assert (last[-1] - last[-6]) / last[-6] < 5 * 1e-4
        assert uavcvx.check(sc, full).ok
        gains.append(full.objective / early.objective - 1)
    assert max(gains) > 0.01, gains


def test_window_rule_averages_the_gain_over_the_window():
    """The rule itself, on a prepared history: one iteration of small gain after large ones
    stops a window of 1 but not one of 5; five of small gain stop both."""
    sc = small(n_users=3, n_uavs=1, period=4.0, seed=0)

    def driver(window, objectives):
        d = bcd.BCDDriver(sc, "min", None, None, "clarabel", tol=1e-4, window=window)
        d.history = [{"objective": v} for v in objectives]
        d._since_reset = len(objectives)
        return d

    climb = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
    assert driver(1, climb)._window_gain_small(1.5 * (1 + 1e-5))
    assert not driver(5, climb)._window_gain_small(1.5 * (1 + 1e-5))
    flat = [1.0 * (1 + 1e-5) ** i for i in range(6)]
    assert driver(1, flat)._window_gain_small(flat[-1] * (1 + 1e-5))
    assert driver(5, flat)._window_gain_small(flat[-1] * (1 + 1e-5))
    assert not driver(5, flat[:3])._window_gain_small(flat[2] * (1 + 1e-5))  # fewer than a window


def test_bad_window_refused():
    sc = small()
    for bad in (0, -1, 2.5, True):
        with pytest.raises(uavcvx.OptionsError, match="window"):
            uavcvx.solve(sc, "sca", window=bad)


def test_callback_sees_every_iteration_and_can_stop():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=3)
    seen = []
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=8, callback=seen.append)
    assert all(isinstance(r, uavcvx.IterationRecord) for r in seen)
    assert [r.iteration for r in seen] == list(range(1, sol.iterations + 1))
    assert [r.objective for r in seen] == [h["objective"] for h in sol.history[1:]]
    assert seen[-1].stopped == sol.status and sol.status in ("converged", "max_iter")
    again = uavcvx.IterationRecord.from_dict(seen[-1].to_dict())
    assert again == seen[-1]
    # a race: records name their start; returning False stops the whole solve at once
    calls = []

    def stop_at_five(rec):
        calls.append(rec)
        return len(calls) < 5

    sol = uavcvx.solve(sc, "sca", max_iter=30, callback=stop_at_five)
    assert len(calls) == 5 and all(r.start in PORTFOLIO for r in calls)
    assert sol.status == "callback" and uavcvx.check(sc, sol).ok
    assert sol.objective >= max(m["start"] for m in sol.options["portfolio"]["members"]) - 1e-12
    with pytest.raises(uavcvx.OptionsError, match="callback"):
        uavcvx.solve(sc, "sca", callback=3)


def test_cli_verbose_prints_each_iteration(tmp_path):
    import subprocess
    import sys

    toml = tmp_path / "s.toml"
    small(n_users=3, n_uavs=2, period=6.0).to_toml(toml)
    out = subprocess.run([sys.executable, "-m", "uavcvx", "solve", str(toml), "-v", "--max-iter", "4",
                          "--init", "circle"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("iter ")]
    assert [int(ln.split()[1]) for ln in lines] == list(range(1, len(lines) + 1)) and len(lines) >= 1
    assert "objective" in lines[0] and "bound" in lines[0]
    quiet = subprocess.run([sys.executable, "-m", "uavcvx", "solve", str(toml), "--max-iter", "2",
                            "--init", "circle"], capture_output=True, text=True, timeout=300)
    assert quiet.returncode == 0 and "iter " not in quiet.stderr  # not a terminal: nothing extra


def test_spent_time_limit_starts_no_further_member():
    """With the time limit spent after the first member's start, no other member is built or
    started and no iteration begins; the first is returned, feasible, with the others listed
    as not started."""
    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    sol = uavcvx.solve(sc, "sca", time_limit=1e-6, max_iter=20)
    race = sol.options["portfolio"]
    assert [m["name"] for m in race["members"]] == [PORTFOLIO[0]]
    assert race["not_started"] == list(PORTFOLIO[1:])
    assert sol.status == "time_limit" and sol.iterations == 0
    assert uavcvx.check(sc, sol).ok


class _Fake:
    """A driver stand-in with a fixed objective path (the attributes race() uses)."""

    def __init__(self, path, max_iter=60):
        from solvers.bench_portfolio import Replayed

        self.r = Replayed(path, list(range(len(path))), max_iter)

    def __getattr__(self, name):
        return getattr(self.r, name)


def test_race_pruning_drops_a_stalled_finalist_and_keeps_a_climbing_one():
    from uavcvx.portfolio import race

    flat = [1.0, 1.5, 1.6] + [1.6] * 57             # ahead early, then stalls
    climb = [1.0, 1.2, 1.3] + [1.3 + 0.02 * i for i in range(1, 58)]  # behind, climbing steadily
    slow = [0.5, 0.6, 0.7] + [0.7 + 1e-4 * i for i in range(1, 58)]   # behind, barely moving
    low = [0.1] * 60
    drivers = [_Fake(p) for p in (flat, climb, slow, low)]
    winner, rec = race(drivers, ["flat", "climb", "slow", "low"], rung=2, finalists=2, prune=True)
    assert rec["winner"] == "climb" and drivers[1].iteration == len(climb) - 1
    by = {m["name"]: m for m in rec["members"]}
    assert by["low"]["left_at"] == 1 and by["slow"]["left_at"] == 1   # halved away at the first rung
    assert by["flat"]["left_at"] == "pruned" and drivers[0].iteration < len(flat) - 1
    # without pruning the stalled finalist runs to its end as well
    drivers = [_Fake(p) for p in (flat, climb, slow, low)]
    winner2, _ = race(drivers, ["flat", "climb", "slow", "low"], rung=2, finalists=2, prune=False)
    assert winner2 == 1 and drivers[0].iteration == len(flat) - 1
    # a trailing finalist whose projection stays above the leader is never pruned
    drivers = [_Fake(p) for p in (climb, flat, slow, low)]
    _, rec = race(drivers, ["climb", "flat", "slow", "low"], rung=2, finalists=2, prune=True)
    assert rec["winner"] == "climb"
    # the horizon: a finalist 0.3 behind gaining 0.01 per iteration is kept while its
    # projection counts every iteration left (57 x 0.01 > 0.3), pruned when it counts 20
    lead = [1.0, 1.5, 1.6] + [1.6] * 57
    creep = [1.0, 1.2, 1.3] + [1.3 + 0.01 * i for i in range(1, 58)]
    for horizon, kept in ((None, True), (20, False)):
        drivers = [_Fake(p) for p in (lead, creep, slow, low)]
        _, rec = race(drivers, ["lead", "creep", "slow", "low"], rung=2, finalists=2, horizon=horizon)
        by = {m["name"]: m for m in rec["members"]}
        assert (by["creep"]["left_at"] is None) is kept and rec["policy"]["horizon"] == horizon


@pytest.mark.parametrize("threads", [1, 2])
def test_a_driver_standing_for_copies_decides_the_race_as_the_copies_would(threads):
    """race(copies=): one driver for members with the very same run gives the race in which each
    copy ran on its own: the same members halved away at each rung, the same finalists, winner
    and answer, and the copies' iterations are not run."""
    from uavcvx.portfolio import race

    twin = [1.0, 1.3, 1.4] + [1.4 + 0.001 * i for i in range(1, 58)]
    paths = {"a": [1.0, 1.5, 1.6] + [1.6 + 0.002 * i for i in range(1, 58)], "b": twin,
             "c": [0.5, 0.6, 0.7] + [0.7 + 1e-4 * i for i in range(1, 58)], "b2": twin,
             "d": [0.2, 0.9, 1.35] + [1.35 + 0.003 * i for i in range(1, 58)]}
    every = ["a", "b", "c", "b2", "d"]
    drivers = [_Fake(paths[n]) for n in every]
    w_all, rec_all = race(drivers, every, threads=threads)
    ran_all = sum(d.iteration for d in drivers)
    distinct = ["a", "b", "c", "d"]
    drivers = [_Fake(paths[n]) for n in distinct]
    w, rec = race(drivers, distinct, threads=threads, copies=[1, 2, 1, 1])
    assert rec["winner"] == rec_all["winner"] == "a"
    assert _score_of(rec, "a") == _score_of(rec_all, "a")
    left = lambda r: {m["name"]: m["left_at"] for m in r["members"]}  # noqa: E731
    assert left(rec) == {n: v for n, v in left(rec_all).items() if n != "b2"}
    assert [[n for n in r["survivors"] if n != "b2"] for r in rec_all["rungs"]] == [r["survivors"] for r in rec["rungs"]]
    assert sum(d.iteration for d in drivers) < ran_all
    # without copies the same four members halve differently (one seat fewer): the counts matter
    drivers = [_Fake(paths[n]) for n in distinct]
    _, rec1 = race(drivers, distinct, threads=threads)
    assert left(rec1) != left(rec)


def _score_of(record, name):
    return next(m.get("final") for m in record["members"] if m["name"] == name)


class _Slow(_Fake):
    """A fake driver whose iterations take a random few milliseconds (so that racing threads
    interleave differently from run to run)."""

    def __init__(self, path, max_iter, seed):
        super().__init__(path, max_iter)
        self.rng = np.random.default_rng(seed)

    def advance(self, n=None):
        import time as _time

        _time.sleep(float(self.rng.uniform(0.0, 0.003)))
        self.r.advance(n)


def _rounds_one_after_another(paths, names, rung, finalists, horizon, max_iter):
    """The race's rule run plainly, one round after another (the halving, then the finalists'
    pruning rounds): the oracle for the race's interleaved pruning."""
    from uavcvx.portfolio import _projection, _score

    ds = [_Fake(p, max_iter) for p in paths]
    alive, budget, left = list(range(len(ds))), rung, {}
    while len(alive) > finalists:
        for i in alive:
            ds[i].advance(max(budget - ds[i].iteration, 0))
        order = sorted(alive, key=lambda i: (-_score(ds[i]), i))
        alive, budget = order[: max(1, finalists, len(order) // 2)], budget * 2
    while len(alive) > 1:
        for i in alive:
            ds[i].advance(rung)
        lead = max(alive, key=lambda i: (_score(ds[i]), -i))
        keep = [i for i in alive if i == lead or (ds[i].stopped is None and _projection(
            ds[i], rung, horizon) >= _score(ds[lead]))]
        left.update({names[i]: _score(ds[i]) for i in alive if i not in keep})
        alive = keep
        if all(ds[i].stopped is not None for i in keep):
            break
    for i in alive:
        ds[i].advance(None)
    winner = max(alive, key=lambda i: (_score(ds[i]), -i))
    return names[winner], _score(ds[winner]), left


def test_race_pruning_in_threads_decides_as_rounds_one_after_another():
    """Finalists sharing fewer threads than there are of them advance out of step (a leader
    ahead, a finalist pruned before its round ends); every decision still equals the one of
    rounds run one after another: the same pruned finalists, their records, the winner."""
    from uavcvx.portfolio import race

    rng = np.random.default_rng(7)
    names = ["a", "b", "c", "d", "e"]
    for case in range(40):
        max_iter = 40
        paths = []
        for _ in names:  # non-decreasing objectives, each stopping at its own iteration
            n = int(rng.integers(3, max_iter + 1))
            gains = rng.exponential(1.0, n) * rng.uniform(0.001, 0.05) * (rng.random(n) < 0.8)
            paths.append(list(rng.uniform(0.5, 1.5) + np.concatenate([[0.0], np.cumsum(gains[1:])])))
        horizon = [None, 20][case % 2]
        want = _rounds_one_after_another(paths, names, 2, 3, horizon, max_iter)
        for threads in (1, 2, 3):
            ds = [_Slow(p, max_iter, seed=100 * case + k) for k, p in enumerate(paths)]
            w, rec = race(ds, names, rung=2, finalists=3, threads=threads, horizon=horizon)
            pruned = {m["name"]: m["final"] for m in rec["members"] if m["left_at"] == "pruned"}
            assert (rec["winner"], float(ds[w].state["objective"]), pruned) == want, (case, threads)
            assert ds[w].stopped is not None


class _StopsAt(_Fake):
    """A fake driver that, from iteration ``at`` on, either records a user stop ("callback")
    or, with ``record=False``, no longer moves and records nothing (a driver asked to stop
    between two iterations). ``flag`` (a threading.Event) is set once it has got there."""

    def __init__(self, path, at, record, flag):
        super().__init__(path)
        self.at, self.record, self.flag = at, record, flag

    @property
    def stopped(self):
        if self.r.iteration >= self.at and self.record:
            return "callback"
        return self.r.stopped

    def advance(self, n=None):
        if self.r.iteration < self.at:
            self.r.advance(1 if n is None else min(int(n), self.at - self.r.iteration))
        if self.r.iteration >= self.at:
            self.flag.set()


class _Counted(_Fake):
    """A fake driver counting the advances it starts once ``flag`` is set."""

    def __init__(self, path, flag):
        super().__init__(path)
        self.flag, self.after = flag, 0

    def advance(self, n=None):
        self.after += self.flag.is_set()
        self.r.advance(n)


def test_race_pruning_ends_on_a_stop_in_any_thread_count():
    """A user stop of one finalist mid-pruning ends the race: no other finalist starts an
    iteration once the stop is seen (in threads, one already handed to a worker may start just
    after it is recorded); a finalist that stops moving without a stop reason
    (asked to stop between iterations) ends the pruning too, never a loop."""
    import threading

    from uavcvx.portfolio import race

    for record in (True, False):
        for threads in (1, 2):
            flag = threading.Event()
            ds = [_Counted([1.0 + 0.01 * i for i in range(60)], flag),
                  _StopsAt([0.9 + 0.01 * i for i in range(60)], 7, record, flag),
                  _Counted([0.8 + 0.01 * i for i in range(60)], flag), _Counted([0.1] * 60, flag)]
            out = {}
            t = threading.Thread(target=lambda: out.update(r=race(ds, list("abcd"), rung=2, finalists=3,
                                                                  threads=threads, horizon=None)))
            t.start()
            t.join(timeout=20)
            assert not t.is_alive() and "r" in out, (record, threads)
            assert flag.is_set() and ds[1].iteration == 7
            if record:  # (one submitted while the stop was being recorded may start after it)
                assert max(ds[0].after, ds[2].after) <= (0 if threads == 1 else 1), (threads, ds[0].after)
                assert ds[0].iteration < 30
            else:  # the pruning ends; the others run to their ends
                assert ds[0].stopped is not None and ds[2].stopped is not None


def test_race_sets_the_final_power_steps_on_the_finalists_only():
    """``final_power_steps`` reaches the finalists (pruned or not) once the halving is over,
    and no member halved away before."""
    from uavcvx.portfolio import race

    flat = [1.0, 1.5, 1.6] + [1.6] * 57
    climb = [1.0, 1.2, 1.3] + [1.3 + 0.02 * i for i in range(1, 58)]
    drivers = [_Fake(p) for p in (flat, climb, [0.5] * 60, [0.1] * 60)]
    for d in drivers:
        d.power_steps = 1
    _, rec = race(drivers, ["flat", "climb", "slow", "low"], rung=2, finalists=2, final_power_steps=6)
    assert rec["winner"] == "climb"
    by = {m["name"]: m for m in rec["members"]}
    assert by["flat"]["left_at"] == "pruned"
    assert [d.power_steps for d in drivers] == [6, 6, 1, 1]
    # deferred: the finalists keep their own steps and take the final ones once converged
    drivers = [_Fake(p) for p in (flat, climb, [0.5] * 60, [0.1] * 60)]
    for d in drivers:
        d.power_steps, d.later_power_steps = 1, None
    race(drivers, ["flat", "climb", "slow", "low"], rung=2, finalists=2, final_power_steps=6,
         defer_power_steps=True)
    assert [d.power_steps for d in drivers] == [1, 1, 1, 1]
    assert [d.later_power_steps for d in drivers] == [6, 6, None, None]


def test_default_portfolio_halves_at_one_power_step_and_the_finalists_run_on_at_six():
    from uavcvx.bcd import POWER_STEPS, RACE_POWER_STEPS

    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    sol = uavcvx.solve(sc, "sca", max_iter=20)
    assert sol.options["power_steps"] == POWER_STEPS and sol.options["portfolio"]["race_power_steps"] == RACE_POWER_STEPS == 1
    rungs = sol.options["portfolio"]["rungs"]
    raced = sol.history[1:rungs[-1]["iterations"] + 1]  # the halving rungs: one power step each
    assert raced and all(not r["blocks"]["power"].get("repeats") for r in raced)
    # an explicit power_steps holds throughout
    six = uavcvx.solve(sc, "sca", max_iter=4, power_steps=6)
    assert six.options["portfolio"]["race_power_steps"] == 6


def test_replayed_race_equals_the_live_one():
    """The benchmark's replay of a race from single-start histories gives the live result."""
    from solvers.bench_portfolio import Replayed
    from uavcvx.portfolio import race

    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    live = uavcvx.solve(sc, "sca", max_iter=20, power_steps=1)  # one setting throughout
    members = []
    for name in PORTFOLIO:  # each member alone, with the portfolio's power steps
        alone = uavcvx.solve(sc, "sca", init=name, max_iter=20, power_steps=live.options["power_steps"])
        members.append(Replayed([r.objective for r in alone.records], [r.time for r in alone.records], 20))
    winner, _ = race(members, list(PORTFOLIO))
    assert PORTFOLIO[winner] == live.options["portfolio"]["winner"]
    assert members[winner].state["objective"] == pytest.approx(live.objective, rel=1e-9)


def test_race_in_threads_gives_the_serial_answer_and_serial_callbacks():
    """Members racing in two threads end exactly where the one-thread race ends; callback
    calls never overlap, and a False from it stops every member."""
    import threading
    import time as _time

    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    one = uavcvx.solve(sc, "sca", max_iter=20, threads=1)
    inside = threading.Lock()
    overlaps = []

    def slow(rec):
        if not inside.acquire(blocking=False):
            overlaps.append(rec.start)
            return True
        _time.sleep(0.01)
        inside.release()
        return True

    two = uavcvx.solve(sc, "sca", max_iter=20, threads=2, callback=slow)
    assert one.options["portfolio"]["threads"] == 1 and two.options["portfolio"]["threads"] == 2
    assert not overlaps
    assert two.options["portfolio"]["winner"] == one.options["portfolio"]["winner"]
    assert [m["rungs"] for m in two.options["portfolio"]["members"]] == \
        [m["rungs"] for m in one.options["portfolio"]["members"]]
    assert [h["objective"] for h in two.history] == [h["objective"] for h in one.history]
    assert np.array_equal(two.trajectory, one.trajectory) and two.objective == one.objective
    calls = []
    stopped = uavcvx.solve(sc, "sca", max_iter=20, threads=2,
                           callback=lambda rec: calls.append(rec) or len(calls) < 3)
    assert len(calls) == 3 and stopped.status == "callback" and uavcvx.check(sc, stopped).ok
    with pytest.raises(uavcvx.OptionsError, match="threads"):
        uavcvx.solve(sc, "sca", threads=0)


def test_power_steps_repeat_the_power_step_monotonically():
    """Further power steps: at most power_steps in all, each from the point the one before
    reached, never lowering the objective; none with power_steps=1 or for nonconvex."""
    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    one = uavcvx.solve(sc, "sca", init="kmeans", max_iter=4, power_steps=1)
    assert all("repeats" not in r["blocks"]["power"] for r in one.history[1:])
    six = uavcvx.solve(sc, "sca", init="kmeans", max_iter=4, power_steps=6)
    assert uavcvx.check(sc, six).ok
    objs = [r["objective"] for r in six.history]
    assert all(b >= a - 1e-12 for a, b in zip(objs, objs[1:]))
    took = 0
    for r in six.history[1:]:
        reps = r["blocks"]["power"].get("repeats", [])
        assert len(reps) <= 5
        took += sum(x["accepted"] for x in reps)
        vals = [x["objective"] for x in reps]
        assert all(b >= a - 1e-12 for a, b in zip(vals, vals[1:]))
        assert all(x["accepted"] for x in reps[:-1])  # it stops at the first rejected one
        if reps:
            assert r["objective"] >= vals[-1] - 1e-12
    assert took > 0
    nc = uavcvx.solve(sc, "nonconvex", max_iter=2, power_steps=6)
    assert all("repeats" not in r["blocks"].get("power", {}) for r in nc.history[1:])
    with pytest.raises(uavcvx.OptionsError, match="power_steps"):
        uavcvx.solve(sc, "sca", power_steps=0)


def test_power_steps_default_depends_on_the_start():
    """Six power steps by default with the portfolio, one ([23]'s BCD) from a single start."""
    from uavcvx.bcd import POWER_STEPS

    sc = small(n_users=4, n_uavs=2, period=10.0, seed=3)
    assert uavcvx.solve(sc, "sca", max_iter=1).options["power_steps"] == POWER_STEPS == 6
    assert uavcvx.solve(sc, "sca", init="circle", max_iter=1).options["power_steps"] == 1
    assert uavcvx.solve(sc, "circular", max_iter=1).options["power_steps"] == 1
    assert uavcvx.solve(sc, "sca", init="circle", max_iter=1, power_steps=3).options["power_steps"] == 3


def test_deferred_power_steps_start_where_the_one_step_run_stops():
    """A driver with ``later_power_steps`` runs exactly the one-step run until that run's
    stopping rule fires, then switches (recorded as ``power_steps_switch``), takes the further
    power steps and goes on for at least another window: its answer is never below the
    one-step answer, and it stays monotone and feasible."""
    from uavcvx.init import initial_trajectory

    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    q0 = initial_trajectory(sc, "kmeans")
    p0 = np.full((sc.n_uavs, sc.n_slots), sc.p_max)

    def driver():
        tb, pb = bcd._blocks(sc, "min", "sca", "clarabel", True)  # [23]'s steps: the power block takes the power steps
        return bcd.BCDDriver(sc, "min", tb, pb, "clarabel", max_iter=60, power_steps=1)

    one = driver().start(q0, p0)
    one.advance()
    assert one.stopped == "converged"
    later = driver()
    later.later_power_steps = 6
    later.start(q0, p0).advance()
    objs = [h["objective"] for h in later.history]
    n = one.iteration
    switch = [h["iteration"] for h in later.history if h.get("power_steps_switch")]
    assert switch == [n] and later.history[n]["power_steps_switch"] == 6 and later.history[n]["stopped"] is None
    assert objs[:n + 1] == [h["objective"] for h in one.history]  # the one-step run, exactly
    assert later.iteration >= n + bcd.STOP_WINDOW and later.power_steps == 6 and later.later_power_steps is None
    assert any(h["blocks"]["power"].get("repeats") for h in later.history[n + 1:])
    assert not any(h["blocks"]["power"].get("repeats") for h in later.history[1:n + 1])
    assert all(b >= a - 1e-12 for a, b in zip(objs, objs[1:]))
    assert later.state["objective"] >= one.state["objective"]
    s = later.state
    assert uavcvx.check(sc, trajectory=s["q"], power=s["p"], schedule=s["a"]).ok
    assert uavcvx.IterationRecord.from_dict(later.history[n]).power_steps_switch == 6


def test_bench_race_policy_hook_sets_and_restores_the_policy_solve_uses():
    """``solvers.bench_power_steps.race_policy`` makes ``solve``'s race use a named policy of
    RACE_POLICIES (recorded in the race record) and restores the default after."""
    from solvers.bench_power_steps import _setting, race_policy
    from uavcvx.portfolio import FINALISTS, PRUNE_HORIZON, RACE_POLICIES, RUNG_ITERATIONS

    sc = small(n_users=5, n_uavs=2, period=12.0, seed=4)
    before = RACE_POLICIES["default"]
    with race_policy("rung 3, 2 finalists, pruned"):
        three = uavcvx.solve(sc, "sca", max_iter=8)
    assert RACE_POLICIES["default"] is before
    default = uavcvx.solve(sc, "sca", max_iter=8)
    assert three.options["portfolio"]["rungs"][0]["iterations"] == 3
    assert three.options["portfolio"]["policy"]["rung"] == 3
    assert default.options["portfolio"]["policy"] == {"rung": RUNG_ITERATIONS, "finalists": FINALISTS, "growth": 2,
                                                      "prune": True, "defer_power_steps": False,
                                                      "horizon": PRUNE_HORIZON, **before}
    assert default.options["portfolio"]["rungs"][0]["iterations"] == default.options["portfolio"]["policy"]["rung"]
    assert _setting({"power_steps": "default", "policy": "x"}) == "default [x]"
    assert _setting({"power_steps": "default", "policy": ""}) == "default"


def test_bench_race_order_agrees_with_barrier_rounds_on_recorded_histories(capsys):
    """The benchmark's barrier-round pruning and the package's overlapping one pick the same
    winner with the same answer on the race grid's recorded member histories."""
    from solvers.bench_race_order import main

    assert main(["--cases", "6", "--scale", "0.002"]) == 0
    out = capsys.readouterr().out
    assert "winner and answer equal on 6 of 6 cases" in out and "DIFFERS" not in out
