"""Small scenarios and a seeded generator shared by the tests."""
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
