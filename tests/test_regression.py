"""Regression pin: the objective of fixed small cases, every method x objective x M = 1-3.

The values were produced by the package as of the commit that added this file (after the start
portfolio, the direct cone programs and the status table), twice, with identical results. The
planned redesign of objectives, channels and model data as objects must reproduce them to 1e-6
relative; a deliberate change of behaviour updates them and says so in its commit.
"""
import pytest

import uavcvx

PINNED = {
    ('static', 'min', 1): 1.6571451602656146,
    ('static', 'min', 2): 1.4692859040919253,
    ('static', 'min', 3): 2.121593816864182,
    ('static', 'mean', 1): 2.1720676149796265,
    ('static', 'mean', 2): 2.4937194159403946,
    ('static', 'mean', 3): 3.1663431172583536,
    ('static', 'pf', 1): 2.0772915383718855,
    ('static', 'pf', 2): 3.0466634083701907,
    ('static', 'pf', 3): 4.227113781073852,
    ('circular', 'min', 1): 1.7328738668681416,
    ('circular', 'min', 2): 0.8574688474954743,
    ('circular', 'min', 3): 0.9935155497862757,
    ('circular', 'mean', 1): 2.15073407540282,
    ('circular', 'mean', 2): 1.2648159221012851,
    ('circular', 'mean', 3): 1.351146719345733,
    ('circular', 'pf', 1): 2.2539824216033235,
    ('circular', 'pf', 2): -0.027026419168497184,
    ('circular', 'pf', 3): 0.8708580939601923,
    ('sca', 'min', 1): 1.7356457206618099,
    ('sca', 'min', 2): 1.7675397910979962,
    ('sca', 'min', 3): 2.4005731698680197,
    ('sca', 'mean', 1): 2.491806564708998,
    ('sca', 'mean', 2): 2.568378907776926,
    ('sca', 'mean', 3): 3.5938670090672376,
    ('sca', 'pf', 1): 2.3126139908557803,
    ('sca', 'pf', 2): 3.3017001183711687,
    ('sca', 'pf', 3): 4.471061213295553,
    ('nonconvex', 'min', 1): 1.7334858751034137,
    ('nonconvex', 'min', 2): 1.6033305655667043,
    ('nonconvex', 'min', 3): 2.297693091476769,
    ('nonconvex', 'mean', 1): 2.486067619784896,
    ('nonconvex', 'mean', 2): 2.5497331444784512,
    ('nonconvex', 'mean', 3): 3.59262495191547,
    ('nonconvex', 'pf', 1): 2.3136868290699413,
    ('nonconvex', 'pf', 2): 3.293377932164966,
    ('nonconvex', 'pf', 3): 4.499151633653291,
    ('hybrid', 'min', 1): 1.7356466199712761,
    ('hybrid', 'min', 2): 2.182666205295448,
    ('hybrid', 'min', 3): 2.516492764168467,
    ('hybrid', 'mean', 1): 2.491806564708998,
    ('hybrid', 'mean', 2): 2.568378907776926,
    ('hybrid', 'mean', 3): 3.5976273123890046,
    ('hybrid', 'pf', 1): 2.3135775790457864,
    ('hybrid', 'pf', 2): 3.408338149208075,
    ('hybrid', 'pf', 3): 4.526317140583295,
}


@pytest.mark.parametrize("method,objective,m", list(PINNED), ids=[f"{a}-{b}-M{c}" for a, b, c in PINNED])
def test_pinned_objective(method, objective, m):
    sc = uavcvx.Scenario.random(4, m, 6.0, side=800.0, rng=10 + m)
    kw = dict(max_iter=2)
    if method == "hybrid":
        kw["polish_rounds"] = 1
    sol = uavcvx.solve(sc, method, objective, **kw)
    assert sol.objective == pytest.approx(PINNED[(method, objective, m)], rel=1e-9)
    assert uavcvx.check(sc, sol).ok
