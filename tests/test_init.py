import numpy as np
import pytest

import uavcvx
from uavcvx.init import PACKING_RADII, circle_packing, ga_tour, initial_trajectory, tour_length
from uavcvx.init.circle import _packing_radius

from .conftest import small


@pytest.mark.parametrize("m", range(1, 13))
def test_circle_packing_feasible_and_tabulated(m):
    c, r = circle_packing(m)
    assert c.shape == (m, 2)
    achieved = _packing_radius(c) if m > 1 else 1.0
    assert achieved >= r - 1e-9  # the circles fit and do not overlap
    if m in PACKING_RADII:
        assert r == pytest.approx(PACKING_RADII[m], rel=2e-3)


@pytest.mark.parametrize("init", uavcvx.INITS)
@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_every_initialisation_feasible(init, m):
    sc = small(n_users=6, n_uavs=m, period=20.0, d_min=100.0)
    q = initial_trajectory(sc, init, rng=1)
    p = np.full((m, sc.n_slots), sc.p_max)
    rep = uavcvx.check(sc, trajectory=q, power=p, schedule=np.zeros((m, 6, sc.n_slots)))
    assert rep.ok, rep.message


def test_ga_tour_is_shortest_on_small_sets(rng):
    pts = rng.uniform(0, 1000, size=(7, 2))
    order = ga_tour(pts, rng=1)
    import itertools

    best = min(tour_length(pts, (0,) + p) for p in itertools.permutations(range(1, 7)))
    assert tour_length(pts, order) == pytest.approx(best)
    assert sorted(order.tolist()) == list(range(7))


def test_a_remembered_tour_is_the_search_it_replaces():
    """A search run again from the same generator state returns the remembered tour and leaves
    the generator where a new search leaves it; a search cut short by its deadline is not
    remembered."""
    from uavcvx.init import kmeans_ga

    pts = np.random.default_rng(5).uniform(0, 1000, size=(9, 2))
    kmeans_ga._TOURS.clear()
    first, again = np.random.default_rng(11), np.random.default_rng(11)
    order = ga_tour(pts, first)
    assert len(kmeans_ga._TOURS) == 1
    np.testing.assert_array_equal(ga_tour(pts, again), order)
    assert first.bit_generator.state == again.bit_generator.state
    kmeans_ga._TOURS.clear()
    fresh = np.random.default_rng(11)
    np.testing.assert_array_equal(ga_tour(pts, fresh), order)
    assert fresh.bit_generator.state == first.bit_generator.state
    assert fresh.random() == first.random() == again.random()
    kmeans_ga._TOURS.clear()
    ga_tour(pts, np.random.default_rng(11), deadline=0.0)
    assert not kmeans_ga._TOURS
    other = ga_tour(pts[::-1].copy(), np.random.default_rng(11))  # other points: a search of their own
    assert len(kmeans_ga._TOURS) == 1 and sorted(other.tolist()) == list(range(9))


def test_a_passed_deadline_cuts_the_searches_short_and_keeps_the_starts_feasible():
    """With a deadline already passed (``time_limit``'s bound on the start's construction), the
    GA runs no generation and the numerical packing one restart: the GA's tour is still a
    permutation (on up to 8 points still the shortest, by the enumeration), the packing still
    fits and does not overlap, every named start is still feasible; a deadline far off changes
    nothing."""
    import itertools
    import time

    pts = np.random.default_rng(3).uniform(0, 1000, size=(12, 2))
    cut = ga_tour(pts, rng=1, deadline=time.perf_counter() - 1.0)
    assert sorted(cut.tolist()) == list(range(12))
    full = ga_tour(pts, rng=1)
    assert tour_length(pts, full) <= tour_length(pts, cut) + 1e-9
    np.testing.assert_array_equal(ga_tour(pts, rng=1, deadline=time.perf_counter() + 1e6), full)
    few = pts[:7]
    best = min(tour_length(few, (0,) + p) for p in itertools.permutations(range(1, 7)))
    assert tour_length(few, ga_tour(few, rng=1, deadline=0.0)) == pytest.approx(best)
    c, r = circle_packing(12, rng=0, deadline=0.0)
    assert c.shape == (12, 2) and r > 0 and _packing_radius(c) >= r - 1e-9
    c_full, r_full = circle_packing(12, rng=0)
    assert r <= r_full + 1e-12
    sc = small(n_users=12, n_uavs=10, period=20.0, d_min=50.0)
    p = np.full((10, sc.n_slots), sc.p_max)
    for init in ("circle", "kmeans", "hover_tour"):
        q = initial_trajectory(sc, init, rng=1, deadline=0.0)
        assert uavcvx.check(sc, trajectory=q, power=p, schedule=np.zeros((10, 12, sc.n_slots))).ok, init


def test_kmeans_tour_scaled_to_fit():
    # users far apart with a short period: the tour must shrink to V_max T
    sc = uavcvx.Scenario([[0, 0], [5000, 0], [5000, 5000], [0, 5000]], 1, 20.0)
    q = initial_trajectory(sc, "kmeans", rng=0)
    length = np.sum(np.linalg.norm(np.diff(q[0], axis=0), axis=1))
    assert length <= sc.max_step * (sc.n_slots - 1) + 1e-6
    np.testing.assert_allclose(q[0, 0], q[0, -1])


def test_init_array_validation():
    sc = small()
    with pytest.raises(uavcvx.OptionsError, match="shape"):
        initial_trajectory(sc, np.zeros((1, 2, 2)))
    with pytest.raises(uavcvx.OptionsError, match="init"):
        initial_trajectory(sc, "spiral")


def test_more_uavs_than_users_on_one_spot():
    """Found by the property tests: K = 1, M = 3 put all K-means centres on one point."""
    sc = uavcvx.Scenario(users=[[31.8, 13.5]], n_uavs=3, period=5.0, n_slots=10, altitude=10.0,
                         v_max=20.0, d_min=10.0, p_max=1e-9)
    for init in ("static", "kmeans", "kmeans_noga", "hover", "circle"):
        q = initial_trajectory(sc, init, rng=0)
        rep = uavcvx.check(sc, trajectory=q, power=np.full((3, 10), sc.p_max), schedule=np.zeros((3, 1, 10)))
        assert rep.ok, (init, rep.message)
    from uavcvx.init import separate
    pts = separate(np.zeros((6, 2)), 50.0, np.random.default_rng(0), max_rounds=1)
    d = [np.linalg.norm(pts[i] - pts[j]) for i in range(6) for j in range(i + 1, 6)]
    assert min(d) >= 50.0
