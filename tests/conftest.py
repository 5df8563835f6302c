"""Small scenarios, a seeded generator and checks shared by the tests."""
import numpy as np
import pytest

import uavcvx


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def small(n_users=4, n_uavs=2, period=12.0, seed=7, **kw):
    """A small random scenario: users in a 1 km square, N = 2T slots."""
    return uavcvx.Scenario.random(n_users, n_uavs, period, side=1000.0, rng=seed, **kw)


@pytest.fixture
def tiny2():
    return small()


def assert_follows_then_switches(first, staged, stage):
    """A staged run (``staged``, a Solution) is the one-stage run ``first``'s path up to the
    iteration where ``first``'s stopping rule fired, its switch to ``stage`` is recorded there
    (``bound_switch``) and it runs on for at least two more iterations. Returns that iteration."""
    assert first.history[-1]["stopped"] == "converged"
    stop = first.iterations
    switches = [h["iteration"] for h in staged.history if h.get("bound_switch")]
    assert switches == [stop] and staged.history[stop]["bound_switch"] == stage
    assert staged.history[stop]["stopped"] is None and staged.iterations >= stop + 2
    np.testing.assert_allclose([h["objective"] for h in staged.history[:stop + 1]],
                               [h["objective"] for h in first.history], rtol=1e-9)
    return stop


def silent_uav_point(max_iter):
    """A point where UAV 1 of 3 is silent: an sca run's trajectory (``max_iter`` iterations
    from the kmeans start) with that UAV's power set to zero and the schedule re-optimised.
    Returns ``(scenario, trajectory, power, schedule, max-min objective there)``."""
    from uavcvx import channel
    from uavcvx.init import initial_trajectory

    sc = small(n_users=4, n_uavs=3, period=10.0, seed=5)
    q0 = initial_trajectory(sc, "kmeans", rng=1)
    sol = uavcvx.solve(sc, "sca", init=q0, max_iter=max_iter)
    p = sol.power.copy()
    p[1] = 0.0
    a, _ = uavcvx.optimize_schedule(sc, sol.trajectory, p, "min")
    before = channel.objective_value("min", channel.user_rates(sc, sol.trajectory, p, a))
    return sc, sol.trajectory, p, a, before
