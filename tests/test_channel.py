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
