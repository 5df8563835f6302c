"""3-D flight (a variable altitude) and the probabilistic line-of-sight channels."""
import json
import subprocess
import sys

import numpy as np
import pytest

import uavcvx
from uavcvx.blocks.trajectory import trajectory_lower_bound
from uavcvx.channel import with_altitude
from uavcvx.channels import (CHANNELS, ELEVATION_FLOOR, NLP_ELEVATION_FLOOR, SMOOTH_MIN_SLOPE, FreeSpace,
                             get_channel)
from uavcvx.derivatives import Internal, RateModel, blocks_to_sparse_q

ENVIRONMENTS = ("suburban", "urban", "dense-urban", "high-rise")


# ---------------------------------------------------------------------- channels
@pytest.mark.parametrize("name", ENVIRONMENTS)
def test_los_channel_derivatives_against_finite_differences(name):
    ch = get_channel(name, beta0=1e-6)
    rng = np.random.default_rng(1)
    for h, u in zip(rng.uniform(30.0, 600.0, 5), rng.uniform(0.0, 9e5, 5)):
        d = ch.derivatives(h, u)
        assert d.g == pytest.approx(ch.gain(h, u), rel=1e-14)
        eh, eu = 1e-3 * h, max(1e-4 * u, 1e-2)
        num = lambda f, a, b, e: (f(*a) - f(*b)) / (2 * e)  # noqa: E731
        part = lambda attr: (lambda hh, uu: getattr(ch.derivatives(hh, uu), attr))  # noqa: E731
        assert d.g_h == pytest.approx(num(ch.gain, (h + eh, u), (h - eh, u), eh), rel=1e-5)
        assert d.g_u == pytest.approx(num(ch.gain, (h, u + eu), (h, u - eu), eu), rel=1e-5)
        assert d.g_hh == pytest.approx(num(part("g_h"), (h + eh, u), (h - eh, u), eh), rel=1e-4, abs=1e-30)
        assert d.g_uu == pytest.approx(num(part("g_u"), (h, u + eu), (h, u - eu), eu), rel=1e-4, abs=1e-30)
        assert d.g_hu == pytest.approx(num(part("g_u"), (h + eh, u), (h - eh, u), eh), rel=1e-4, abs=1e-30)
        assert d.g_hu == pytest.approx(num(part("g_h"), (h, u + eu), (h, u - eu), eu), rel=1e-4, abs=1e-30)


@pytest.mark.parametrize("name,rtol", [("suburban", 1e-6), ("urban", 1e-5), ("dense-urban", 1e-4),
                                       ("high-rise", 4e-3)])
def test_los_gain_matches_the_published_model(name, rtol):
    """g = beta0/d^2 [P 10^(-eta_LoS/10) + (1 - P) 10^(-eta_NLoS/10)], P = 1/(1 + a exp(-b(theta - a)));
    the elevation floor changes it by no more than the documented amounts (h >= 20 m)."""
    ch = get_channel(name, beta0=1e-6)
    h = np.linspace(20.0, 1000.0, 50)[:, None]
    r = np.r_[0.0, np.geomspace(1e-3, 3000.0, 80)][None, :]
    theta = np.degrees(np.arctan2(h, r))
    p = 1.0 / (1.0 + ch.a * np.exp(-ch.b * (theta - ch.a)))
    want = 1e-6 / (h**2 + r**2) * (p * 10 ** (-ch.eta_los_db / 10) + (1 - p) * 10 ** (-ch.eta_nlos_db / 10))
    np.testing.assert_allclose(ch.gain(h, r**2), want, rtol=rtol)
    far = r >= 100.0  # away from the user the floor is invisible
    np.testing.assert_allclose(ch.gain(h, r**2)[:, far[0]], want[:, far[0]], rtol=2e-6)
    assert ELEVATION_FLOOR == 0.1


@pytest.mark.parametrize("name", ENVIRONMENTS)
def test_only_a_sharp_peak_above_the_user_is_smoothed(name):
    ch = get_channel(name, beta0=1e-6)
    eps = 1e-4  # the slope by finite differences in theta, away from the floor (h >> r)
    p = lambda theta: 1.0 / (1.0 + ch.a * np.exp(-ch.b * (theta - ch.a)))  # noqa: E731
    assert ch.peak_slope() == pytest.approx((p(90.0 + eps) - p(90.0 - eps)) / (2 * eps), rel=1e-6, abs=1e-14)
    assert (ch.smoothed() is not ch) == (name == "high-rise")
    other_floor = get_channel(name, beta0=1e-6, elevation_floor=0.2)
    assert (other_floor.smoothed().elevation_floor == 0.2) == (name != "high-rise")
    custom = get_channel("probabilistic-los", a=ch.a, b=ch.b, eta_los_db=1.0, eta_nlos_db=20.0, beta0=1e-6)
    assert (custom.smoothed() is not custom) == (ch.peak_slope() >= SMOOTH_MIN_SLOPE)


def test_smoothed_channel_is_the_same_environment_on_the_nlp_floor():
    ch = get_channel("high-rise", beta0=1e-6)
    sm = ch.smoothed()
    assert sm.elevation_floor == NLP_ELEVATION_FLOOR > ch.elevation_floor == ELEVATION_FLOOR
    assert (sm.a, sm.b, sm.eta_los_db, sm.eta_nlos_db, sm.beta0) == (ch.a, ch.b, ch.eta_los_db, ch.eta_nlos_db, ch.beta0)
    assert sm != ch and sm.smoothed() is sm
    assert "elevation_floor" not in ch.to_dict() and sm.to_dict()["elevation_floor"] == NLP_ELEVATION_FLOOR
    params = sm.to_dict()
    assert get_channel(params.pop("name"), **params) == sm
    h = np.linspace(20.0, 1000.0, 40)[:, None]
    r = np.r_[0.0, np.geomspace(1e-2, 3000.0, 60)][None, :]
    g, gs = ch.gain(h, r**2), sm.gain(h, r**2)
    assert np.all(gs <= g * (1 + 1e-12))  # a wider floor only lowers the elevation
    far = r[0] >= 100.0
    np.testing.assert_allclose(gs[:, far], g[:, far], rtol=1e-4)
    free = FreeSpace(1e-6)
    assert free.smoothed() is free


def test_smoothed_channel_derivatives_near_the_user_against_finite_differences():
    """Within a few metres of the user, where the wider floor shapes the gain."""
    ch = get_channel("high-rise", beta0=1e-6).smoothed()
    for h in (40.0, 120.0):
        for u in (0.0, 0.3, 2.0, 9.0):
            d = ch.derivatives(h, u)
            eu, eh = 1e-4, 1e-4 * h
            uu = u + 2 * eu  # one-sided room at u = 0 (u is a squared distance)
            d1 = ch.derivatives(h, uu)
            assert d1.g_u == pytest.approx((ch.gain(h, uu + eu) - ch.gain(h, uu - eu)) / (2 * eu), rel=1e-5)
            assert d1.g_uu == pytest.approx((ch.derivatives(h, uu + eu).g_u - ch.derivatives(h, uu - eu).g_u)
                                            / (2 * eu), rel=1e-4)
            assert d.g_h == pytest.approx((ch.gain(h + eh, u) - ch.gain(h - eh, u)) / (2 * eh), rel=1e-5)
            assert d.g_hu == pytest.approx((ch.derivatives(h + eh, u).g_u - ch.derivatives(h - eh, u).g_u)
                                           / (2 * eh), rel=1e-4)


def test_nonconvex_blocks_build_on_the_smoothed_gain_and_report_the_scenario_own():
    from uavcvx.blocks.nonconvex import NonconvexFullBlock, NonconvexTrajectoryBlock

    sc = uavcvx.Scenario.random(4, 2, 8.0, side=400.0, rng=2, channel="high-rise")
    blk = NonconvexTrajectoryBlock(sc, "min")
    assert blk.scenario is sc and blk.nlp_scenario.channel == sc.channel.smoothed()
    assert blk.nlp_scenario.replace(channel=sc.channel) == sc  # nothing else differs
    free = uavcvx.Scenario.random(4, 2, 8.0, side=400.0, rng=2)
    assert NonconvexFullBlock(free, "min").nlp_scenario is free
    q = uavcvx.initial_trajectory(sc, "kmeans")
    p = np.full((2, sc.n_slots), sc.p_max)
    a = uavcvx.optimize_schedule(sc, q, p, "min")[0]
    value, res = blk.solve(q, p, a, radius=50.0)
    assert res.found and uavcvx.check(sc, trajectory=value, power=p, schedule=a).ok
    own = sc.objective("min").value(uavcvx.user_rates(sc, value, p, a))
    smooth = sc.objective("min").value(uavcvx.user_rates(blk.nlp_scenario, value, p, a))
    assert res.objective == pytest.approx(own, rel=1e-12)
    assert smooth < own  # the two gains differ at the returned point, and the scenario's is reported
    start_own = sc.objective("min").value(uavcvx.user_rates(sc, q, p, a))
    start_smooth = sc.objective("min").value(uavcvx.user_rates(blk.nlp_scenario, q, p, a))
    assert res.extras["model_gap"] == pytest.approx(abs(start_own - start_smooth) + abs(own - smooth), rel=1e-9)
    assert NonconvexTrajectoryBlock(free, "min").model_gap(q, p, a, value, p, a) == 0.0


def test_nonconvex_on_a_smoothed_gain_stops_at_its_models_resolution():
    """An optimal step of the smoothed NLP that lowers the exact objective by less than the
    block's model gap is the smoothing's resolution: the block has converged, and no other NLP
    solver is tried (before, each such step went on to trust-constr, for nothing)."""
    from uavcvx.bcd import STALL

    sc = uavcvx.Scenario.random(4, 2, 8.0, side=300.0, rng=1, channel="high-rise")
    sol = uavcvx.solve(sc, "nonconvex", "min")
    assert uavcvx.check(sc, sol).ok
    bcd = [h for h in sol.history if h["phase"] == "bcd"]
    objs = [h["objective"] for h in bcd]
    assert all(b >= a - 1e-12 for a, b in zip(objs, objs[1:]))
    within_gap = 0
    for before, h in zip(objs, bcd[1:]):
        for kind in ("trajectory", "power"):
            attempts = (h["blocks"].get(kind) or {}).get("attempts", [])
            assert all(a["backend"] == "ipopt" for a in attempts)
            for a in attempts:
                if a.get("rejected") == "no gain (block converged)":
                    assert len(attempts) == 1 and a["status"] == "optimal"
                    assert before - a["objective"] <= a["extras"]["model_gap"] + STALL * before
                    within_gap += before - a["objective"] > 2 * STALL * before
    assert within_gap >= 1  # the gap, not solver noise, decided at least once
    assert sol.options["nlp_channel"] == sc.channel.smoothed().to_dict()
    assert "nlp_channel" not in uavcvx.solve(sc, "sca", "min", init="kmeans", max_iter=2).options


@pytest.mark.parametrize("name", ["free-space", "urban", "high-rise"])
def test_rate_derivatives_in_x_y_h_against_finite_differences(name):
    sc = uavcvx.Scenario.random(3, 2, 4.0, side=800.0, rng=3, altitude=(60.0, 400.0), channel=name)
    iu = Internal.of(sc)
    rng = np.random.default_rng(1)
    x0 = iu.q_in(with_altitude(sc, uavcvx.initial_trajectory(sc, "circle"), rng.uniform(80, 300, (2, sc.n_slots))))
    p = rng.uniform(0.3, 1.0, (2, sc.n_slots))
    a = rng.uniform(0.0, 0.5, (2, 3, sc.n_slots))
    w = rng.uniform(0.5, 1.5, 3)
    grad = lambda z: np.einsum("k,kmnd->mnd", w, RateModel(iu, z.reshape(x0.shape), p, a).grad_q()).ravel()  # noqa: E731
    val = lambda z: w @ RateModel(iu, z.reshape(x0.shape), p, a).user_rates()  # noqa: E731
    z0, e = x0.ravel(), 1e-6
    eye = np.eye(len(z0))
    fd_g = np.array([(val(z0 + e * eye[i]) - val(z0 - e * eye[i])) / (2 * e) for i in range(len(z0))])
    fd_h = np.array([(grad(z0 + e * eye[i]) - grad(z0 - e * eye[i])) / (2 * e) for i in range(len(z0))])
    g = grad(z0)
    hess = blocks_to_sparse_q(RateModel(iu, x0, p, a).hess_q_blocks(w)).toarray()
    assert np.max(np.abs(g - fd_g)) <= 1e-6 * np.max(np.abs(g))
    assert np.max(np.abs(hess - fd_h)) <= 1e-6 * np.max(np.abs(hess))


# ---------------------------------------------------------------------- input
@pytest.mark.parametrize("field,kw", [
    ("altitude", {"altitude": (300.0, 60.0)}),
    ("altitude", {"altitude": (100.0, 100.0)}),
    ("altitude", {"altitude": (0.0, 60.0)}),
    ("altitude", {"altitude": (-5.0, 60.0)}),
    ("altitude", {"altitude": (60.0, 100.0, 200.0)}),
    ("v_climb", {"v_climb": 0.0}),
    ("v_climb", {"v_climb": -1.0}),
    ("channel", {"channel": "rural"}),
    ("channel a", {"channel": {"name": "probabilistic-los", "a": float("nan"), "b": 0.2,
                                "eta_los_db": 1.0, "eta_nlos_db": 20.0}}),
    ("channel eta_nlos_db", {"channel": {"name": "urban", "eta_nlos_db": float("inf")}}),
    ("channel", {"channel": {"name": "urban", "colour": 3}}),
    ("channel elevation_floor", {"channel": {"name": "urban", "elevation_floor": 0.0}}),
    ("channel elevation_floor", {"channel": {"name": "high-rise", "elevation_floor": -1.0}}),
])
def test_bad_altitude_and_channel_input(field, kw):
    with pytest.raises(uavcvx.ScenarioError, match=field):
        uavcvx.Scenario([[0.0, 0.0], [100.0, 0.0]], 1, 10.0, **kw)


def test_bad_altitude_in_the_cli_gives_one_line_and_exit_2(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('n_uavs = 1\nperiod = 10.0\naltitude = [300, 60]\nusers = [[0.0, 0.0]]\n')
    out = subprocess.run([sys.executable, "-m", "uavcvx", "solve", str(path)], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "altitude" in out.stderr


def test_toml_round_trip_and_channel_table(tmp_path):
    sc = uavcvx.Scenario.random(3, 2, 10.0, rng=1, altitude=(60.0, 300.0), v_climb=4.0, channel="urban")
    sc.to_toml(tmp_path / "s.toml")
    back = uavcvx.Scenario.from_toml(tmp_path / "s.toml")
    assert back == sc and back.variable_altitude and back.v_climb == 4.0 and back.channel.name == "urban"
    (tmp_path / "t.toml").write_text(
        'n_uavs = 1\nperiod = 10.0\naltitude = [60, 300]\nusers = [[0.0, 0.0]]\n'
        '[channel]\nname = "probabilistic-los"\na = 9.61\nb = 0.16\neta_los_db = 1.0\neta_nlos_db = 20.0\n')
    t = uavcvx.Scenario.from_toml(tmp_path / "t.toml")
    assert t.channel.gain(200.0, 9e4) == pytest.approx(get_channel("urban", beta0=1e-6).gain(200.0, 9e4))
    assert set(ENVIRONMENTS) <= set(CHANNELS)
    floored = uavcvx.Scenario.random(3, 2, 10.0, rng=1, channel={"name": "high-rise", "elevation_floor": 0.5})
    floored.to_toml(tmp_path / "f.toml")
    again = uavcvx.Scenario.from_toml(tmp_path / "f.toml")
    assert again == floored and again.channel.elevation_floor == 0.5 and again != floored.replace(channel="high-rise")


# ---------------------------------------------------------------------- check and results
def test_check_verifies_altitude_climb_periodicity_and_3d_separation():
    sc = uavcvx.Scenario([[0.0, 0.0], [400.0, 0.0]], 2, 10.0, altitude=(60.0, 300.0), d_min=100.0)
    n = sc.n_slots
    q = np.zeros((2, n, 3))
    q[1, :, 0] = 400.0
    q[..., 2] = 100.0
    p = np.full((2, n), sc.p_max)
    a = np.zeros((2, 2, n))
    assert uavcvx.check(sc, trajectory=q, power=p, schedule=a).ok
    bad = q.copy()
    bad[0, 3:5, 2] = 50.0  # below h_min, and a climb of 50 m in a slot
    rep = uavcvx.check(sc, trajectory=bad, power=p, schedule=a)
    assert not rep.ok and rep.altitude == pytest.approx(10.0) and rep.climb == pytest.approx(50.0 - sc.max_climb)
    bad = q.copy()
    bad[0, 0, 2] = 101.0
    rep = uavcvx.check(sc, trajectory=bad, power=p, schedule=a)
    assert not rep.ok and rep.periodicity == pytest.approx(1.0)
    # 70 m apart horizontally but 80 m apart in height: 106 m in 3-D, separated
    sep = q.copy()
    sep[1, :, 0] = 70.0
    sep[1, :, 2] = 180.0
    assert uavcvx.check(sc, trajectory=sep, power=p, schedule=a).ok
    sep[1, :, 2] = 150.0  # 86 m in 3-D
    rep = uavcvx.check(sc, trajectory=sep, power=p, schedule=a)
    assert not rep.ok and rep.collision == pytest.approx(100.0 - np.hypot(70.0, 50.0))
    assert not uavcvx.check(sc, trajectory=q[..., :2], power=p, schedule=a).shapes_ok


def test_solution_altitude_save_load_and_old_files(tmp_path):
    sc = uavcvx.Scenario.random(3, 2, 8.0, side=800.0, rng=2, altitude=(60.0, 300.0), channel="suburban")
    sol = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=2)
    assert sol.altitude.shape == (2, sc.n_slots) and uavcvx.check(sc, sol).ok
    sol.save(tmp_path / "r.json")
    back = uavcvx.Solution.load(tmp_path / "r.json")
    np.testing.assert_array_equal(back.altitude, sol.altitude)
    assert uavcvx.check(sc, back).ok
    # a fixed-altitude result written before altitudes were stored still loads (constant H)
    fixed = uavcvx.Scenario.random(3, 1, 8.0, side=800.0, rng=2)
    old = uavcvx.solve(fixed, "circular", "min")
    data = old.to_dict()
    del data["altitude"]
    (tmp_path / "old.json").write_text(json.dumps(data))
    loaded = uavcvx.Solution.load(tmp_path / "old.json")
    assert np.all(loaded.altitude == 100.0) and uavcvx.check(fixed, loaded).ok


# ---------------------------------------------------------------------- SCA in (q, h)
def test_free_space_bound_in_q_and_h_is_tight_and_below():
    sc = uavcvx.Scenario.random(4, 2, 10.0, rng=3, altitude=(50.0, 500.0))
    rng = np.random.default_rng(0)
    q = with_altitude(sc, uavcvx.initial_trajectory(sc, "circle"), rng.uniform(80, 200, (2, sc.n_slots)))
    q[:, -1] = q[:, 0]
    p = np.full((2, sc.n_slots), sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    np.testing.assert_allclose(trajectory_lower_bound(sc, q, q, p, a), uavcvx.user_rates(sc, q, p, a), rtol=1e-12)
    for _ in range(5):
        q2 = q + rng.normal(0.0, 40.0, q.shape)
        assert np.all(trajectory_lower_bound(sc, q2, q, p, a) <= uavcvx.user_rates(sc, q2, p, a) + 1e-12)
    steps = []
    for model in ("direct", "cvxpy"):
        q3, res = uavcvx.SCATrajectoryBlock(sc, "min", model=model).solve(q, p, a, 100.0)
        assert res.found and uavcvx.check(sc, trajectory=q3, power=p, schedule=a).ok
        assert uavcvx.objective_value("min", uavcvx.user_rates(sc, q3, p, a)) >= res.objective - 1e-9
        steps.append((q3, res.objective))
    assert steps[0][1] == pytest.approx(steps[1][1], rel=1e-5)
    assert np.max(np.abs(steps[0][0] - steps[1][0])) < 0.5  # metres


@pytest.mark.parametrize("method", ["sca", "nonconvex"])
def test_one_uav_in_free_space_flies_at_h_min(method):
    sc = uavcvx.Scenario.random(3, 1, 12.0, side=600.0, rng=4, altitude=(60.0, 400.0))
    start = with_altitude(sc, uavcvx.initial_trajectory(sc, "circle"), 180.0)
    sol = uavcvx.solve(sc, method, "min", init=start, max_iter=30)
    assert uavcvx.check(sc, sol).ok
    assert np.max(sol.altitude) <= 60.0 + 0.05


def _ring_hover(name, r, method):
    """One UAV above the centre of eight users on a ring of radius r. A very low speed (0.1 m/s)
    keeps it within centimetres of the centre, every user at distance r; a high climb limit
    leaves each slot's altitude free. Every link's rate is then increasing in g(h, r^2), so the
    optimal altitude is the argmax of the gain over h."""
    ang = 2 * np.pi * np.arange(8) / 8
    users = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1)
    sc = uavcvx.Scenario(users, 1, 4.0, altitude=(50.0, 700.0), v_max=0.1, v_climb=100.0, channel=name)
    start = np.zeros((1, sc.n_slots, 3))
    start[..., 2] = 50.0
    sol = uavcvx.solve(sc, method, "min", init=start, max_iter=60, tol=1e-10)
    assert uavcvx.check(sc, sol).ok
    return sol


@pytest.mark.parametrize("name", ENVIRONMENTS)
@pytest.mark.parametrize("method", ["nonconvex", "hybrid"])
def test_hover_altitude_equals_the_1d_grid_optimum(name, method):
    r = 300.0
    sol = _ring_hover(name, r, method)
    assert np.max(np.hypot(*sol.trajectory[0].T)) <= 0.5  # still at the centre
    h = np.arange(50.0, 700.0, 0.01)  # the grid, independent of the solvers
    best = h[np.argmax(get_channel(name, beta0=1e-6).gain(h, r**2))]
    assert np.max(np.abs(sol.altitude - best)) <= 1.0, (best, sol.altitude)


@pytest.mark.parametrize("channel", ["free-space", "urban", "high-rise"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_variable_altitude_sca_monotone_and_feasible(channel, m):
    sc = uavcvx.Scenario.random(4, m, 8.0, side=900.0, rng=10 + m, altitude=(50.0, 400.0), channel=channel)
    sol = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=4)
    assert uavcvx.check(sc, sol).ok
    objs = [rec.objective for rec in sol.records]
    assert all(b >= a - 1e-12 for a, b in zip(objs, objs[1:]))
    assert sol.objective >= objs[0]


def test_figure_has_the_altitude_profile_beside_the_map(tmp_path):
    from uavcvx.plotting import plot_altitude, plot_trajectories

    sc = uavcvx.Scenario.random(3, 2, 8.0, side=800.0, rng=2, altitude=(60.0, 300.0), channel="urban")
    sol = uavcvx.solve(sc, "sca", "min", init="circle", max_iter=2)
    fig = plot_trajectories(sol)
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "altitude [m]"
    assert len(fig.axes[1].lines) == sc.n_uavs + 2  # one per UAV and the two limits
    fig.savefig(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 5000
    assert len(plot_altitude(sol).axes) == 1
    fixed = uavcvx.solve(sc.replace(altitude=100.0), "circular", "min")
    assert len(plot_trajectories(fixed).axes) == 1
