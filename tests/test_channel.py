import numpy as np
import pytest

from uavcvx import Scenario, channel


def test_rates_by_hand():
    sc = Scenario([[0.0, 0.0], [300.0, 400.0]], 2, 2.0, n_slots=4, d_min=0.0)
    q = np.zeros((2, 4, 2))
    q[1] = [300.0, 400.0]
    p = np.full((2, 4), 0.1)
    snr = lambda d2: 0.1 * 1e-6 / (100.0**2 + d2) / 1e-14  # noqa: E731
    # user 0 from UAV 0 (above it), interfered by UAV 1 at 500 m
    want = np.log2(1 + snr(0.0) / (1 + snr(500.0**2)))
    r = channel.rates(sc, q, p)
    assert r.shape == (2, 2, 4)
    np.testing.assert_allclose(r[0, 0], want, rtol=1e-12)
    np.testing.assert_allclose(channel.sinr(sc, q, p)[0, 0], snr(0.0) / (1 + snr(500.0**2)), rtol=1e-12)
    # no interference when the other UAV is silent
    p2 = p.copy()
    p2[1] = 0.0
    np.testing.assert_allclose(channel.rates(sc, q, p2)[0, 0], np.log2(1 + snr(0.0)), rtol=1e-12)
    a = np.zeros((2, 2, 4))
    a[0, 0, :2] = 1.0
    a[1, 1, 2:] = 0.5
    ur = channel.user_rates(sc, q, p, a)
    np.testing.assert_allclose(ur[0], 0.5 * want, rtol=1e-12)
    np.testing.assert_allclose(ur[1], 0.25 * r[1, 1, 0], rtol=1e-12)


def test_objectives():
    r = np.array([1.0, 2.0, 4.0])
    assert channel.objective_value("min", r) == 1.0
    assert channel.objective_value("mean", r) == pytest.approx(7 / 3)
    assert channel.objective_value("pf", r) == pytest.approx(np.log(8.0))
    assert channel.objective_value("pf", np.array([0.0, 1.0])) == -np.inf


# ---------------------------------------------------------------------- Channel objects
from uavcvx.channels import CHANNELS, FreeSpace  # noqa: E402
from uavcvx.derivatives import Internal, RateModel  # noqa: E402
import uavcvx  # noqa: E402


class _FreeSpaceByFormula(FreeSpace):
    """Free space that does not declare its inverse-square form: the blocks must take every
    gain and derivative from the channel's own methods (the path new channels use)."""

    name = "test-free-space-by-formula"

    @property
    def inverse_square(self):
        return None

    def derivatives_u(self, h, u):
        d = self.derivatives(h, u)
        return d.g, d.g_u, d.g_uu


def test_free_space_derivatives_against_finite_differences():
    ch = FreeSpace(1e-6)
    h, u = 120.0, 3.0e4
    d = ch.derivatives(h, u)
    e_u, e_h = 1.0, 1e-3
    fd = lambda f, a, b: (f(*a) - f(*b))  # noqa: E731
    assert d.g == pytest.approx(1e-6 / (h**2 + u), rel=1e-14)
    assert d.g_u == pytest.approx(fd(ch.gain, (h, u + e_u), (h, u - e_u)) / (2 * e_u), rel=1e-7)
    assert d.g_h == pytest.approx(fd(ch.gain, (h + e_h, u), (h - e_h, u)) / (2 * e_h), rel=1e-7)
    der = lambda name: (lambda hh, uu: getattr(ch.derivatives(hh, uu), name))  # noqa: E731
    assert d.g_uu == pytest.approx(fd(der("g_u"), (h, u + e_u), (h, u - e_u)) / (2 * e_u), rel=1e-6)
    assert d.g_hh == pytest.approx(fd(der("g_h"), (h + e_h, u), (h - e_h, u)) / (2 * e_h), rel=1e-6)
    assert d.g_hu == pytest.approx(fd(der("g_h"), (h, u + e_u), (h, u - e_u)) / (2 * e_u), rel=1e-6)
    assert d.g_hu == pytest.approx(fd(der("g_u"), (h + e_h, u), (h - e_h, u)) / (2 * e_h), rel=1e-6)


def test_gains_come_from_the_scenario_channel():
    sc = Scenario.random(3, 2, 5.0, side=800.0, rng=2)
    q = uavcvx.initial_trajectory(sc, "circle")
    d2 = channel.sq_distances(sc.users, q)
    np.testing.assert_allclose(channel.gains(sc, q), sc.beta0 / (sc.altitude**2 + d2), rtol=1e-14)
    doubled = sc.replace(channel=FreeSpace(2 * sc.beta0))
    np.testing.assert_allclose(channel.gains(doubled, q), 2 * channel.gains(sc, q), rtol=1e-14)
    assert doubled.hover_rate > sc.hover_rate


def test_rate_model_through_the_channel_methods_equals_the_closed_form():
    sc = Scenario.random(3, 2, 5.0, side=800.0, rng=3)
    other = sc.replace(channel=_FreeSpaceByFormula(sc.beta0))
    rng = np.random.default_rng(0)
    q = uavcvx.initial_trajectory(sc, "circle")
    p = rng.uniform(0.2, 1.0, (2, sc.n_slots))
    a = rng.uniform(0.0, 0.5, (2, 3, sc.n_slots))
    ms = [RateModel(Internal.of(s), Internal.of(s).q_in(q), p, a) for s in (sc, other)]
    assert not np.isfinite(Internal.of(other).gain)
    np.testing.assert_allclose(ms[1].user_rates(), ms[0].user_rates(), rtol=1e-12)
    np.testing.assert_allclose(ms[1].grad_q(), ms[0].grad_q(), rtol=1e-9, atol=1e-12)
    w = rng.uniform(0.5, 1.5, 3)
    np.testing.assert_allclose(ms[1].hess_q_blocks(w), ms[0].hess_q_blocks(w), rtol=1e-8, atol=1e-10)


def test_blocks_use_the_channel_and_sca_bound_needs_inverse_square():
    sc = Scenario.random(3, 2, 5.0, side=800.0, rng=4)
    other = sc.replace(channel=_FreeSpaceByFormula(sc.beta0))
    with pytest.raises(uavcvx.OptionsError, match="free-space"):
        uavcvx.SCATrajectoryBlock(other, "min")
    # sca then takes the linearised trust-region block for the trajectory: its QP on Clarabel,
    # or on OSQP with backend="osqp"
    for backend, qp_solver in (("clarabel", "clarabel"), ("osqp", "osqp")):
        sol = uavcvx.solve(other, "sca", "min", init="circle", max_iter=2, backend=backend)
        steps = [r.blocks["trajectory"] for r in sol.records[1:]]
        assert all(att["backend"] == qp_solver for st in steps for att in st["attempts"])
        assert uavcvx.check(other, sol).ok
    # the linearised (OSQP) and non-convex blocks take any channel: same answers as free space
    for method, backend in (("sca", "osqp"), ("nonconvex", "clarabel")):
        a = uavcvx.solve(sc, method, "min", init="circle", backend=backend, max_iter=2)
        b = uavcvx.solve(other, method, "min", init="circle", backend=backend, max_iter=2)
        assert b.objective == pytest.approx(a.objective, rel=1e-5)
        assert uavcvx.check(other, b).ok


@pytest.mark.parametrize("objective", ["min", "pf", "mean"])
@pytest.mark.parametrize("altitude", [None, (30.0, 300.0)])
def test_the_los_trajectory_qp_has_one_optimum_under_either_solver(objective, altitude):
    """The linearised trajectory QP of a LoS channel, solved by Clarabel and by OSQP from the
    same point: the same optimal value (the QP's steps may differ where it is flat), and both
    steps feasible."""
    kw = {} if altitude is None else {"altitude": altitude}
    sc = Scenario.random(4, 2, 12.0, side=1500.0, rng=3, channel="urban", **kw)
    sol = uavcvx.solve(sc, "sca", objective, init="kmeans", max_iter=2)
    values = []
    for qp_solver in ("clarabel", "osqp"):
        blk = uavcvx.QPTrajectoryBlock(sc, objective, qp_solver=qp_solver)
        q, res = blk.solve(sol.positions, sol.power, sol.schedule, radius=200.0)
        assert res.found and res.backend == qp_solver
        assert uavcvx.check(sc, trajectory=q, power=sol.power, schedule=sol.schedule).ok
        values.append(res.objective)
    assert values[0] == pytest.approx(values[1], rel=1e-4, abs=1e-6)
    with pytest.raises(uavcvx.OptionsError, match="qp_solver"):
        uavcvx.QPTrajectoryBlock(sc, objective, qp_solver="scs")


def test_channel_input_errors():
    users = [[0.0, 0.0]]
    with pytest.raises(uavcvx.ScenarioError, match="channel"):
        Scenario(users, 1, 5.0, channel="no-such-channel")
    with pytest.raises(uavcvx.ScenarioError, match="channel"):
        Scenario(users, 1, 5.0, channel=3.0)
    with pytest.raises(uavcvx.ScenarioError, match="beta0"):
        Scenario(users, 1, 5.0, channel={"name": "free-space", "beta0": float("nan")})
    assert "free-space" in CHANNELS
    assert Scenario(users, 1, 5.0, channel="free-space") == Scenario(users, 1, 5.0)
