"""Regression pin: the objective of fixed small cases, every method x objective x M = 1-3.

The values were produced by the package as of the commit that added this file (after the start
portfolio, the direct cone programs and the status table), twice, with identical results. The
planned redesign of objectives, channels and model data as objects must reproduce them to 1e-6
relative; a deliberate change of behaviour updates them and says so in its commit.

The nonconvex and hybrid pins were updated when IPOPT became their default NLP solver and the
nonconvex fallback became NLP-only (8 of 9 nonconvex pins rose, by up to 26 %; the hybrid pins
rose or moved by under 1e-7 relative); each new value reproduced exactly on two runs.

The ten max-min pins of M = 2, 3 were updated again when the schedule LP came to be posed
directly for HiGHS (highspy) instead of through CVXPY: the LP and its optimum are the same, but
it is degenerate and HiGHS returns another optimal vertex, so the BCD path differs (moves from
-0.4 % to +5.7 %; over 20 random sca runs the final objectives tied within 0.1 % on 15, median
difference +0.002 %). They moved once more (by -1.3 % to +0.002 %) when that LP came to be
warm-started from the previous solve's basis.

Nine pins (sca and hybrid, whose default start is the portfolio, at M = 2, 3) moved when the
portfolio's default became six SCA power steps per BCD iteration (``power_steps``; one before,
and still one from a single start, so the static and circular pins are unchanged): these cases
run two iterations, and the power got much nearer its optimum within them (sca max-min +30 %
and +21 %; hybrid pf moved by under 1e-5 relative). Each new value reproduced exactly on two
runs.

The eighteen nonconvex and hybrid pins moved when both came to end with the full polish (one
IPOPT NLP over the schedule with the trajectory and the power, ``full_polish``, falling back to
the joint trajectory-power block when its step is rejected): none fell; the max-min pins rose by
0.5-16.3 %, the others by under 0.7 %. Each new value reproduced exactly on two runs.

One pin (nonconvex, pf, M = 1) moved by +1.9e-9 relative when the full polish's fallback came
to solve the same trajectory program on the full block's compiled model (the schedule held)
instead of a model of its own: the same program, so the same optimum to round-off. It
reproduced exactly on two runs.

Four pf pins (nonconvex and hybrid, M = 1, 2) moved by at most 5.3e-8 relative when IPOPT's
derivatives came to be built slot by slot (``ipopt_derivatives="ad"``,
:mod:`uavcvx.blocks.ipopt_derivatives`): the same derivatives to round-off (1e-15 relative), but
IPOPT's last iterations on the log objective differ by round-off. With
``ipopt_derivatives="ad-whole"`` (the whole-expression form, the previous default) all four old
values reproduce exactly; the new ones reproduced exactly on two runs.

Three pins (sca max-min and pf at M = 2, hybrid pf at M = 3) moved when the SCA trajectory
programs came to be solved first without Clarabel's iterative refinement (repeated with it
only if that ends neither "Solved" nor feasible to ``tol_feas``,
``uavcvx.blocks.trajectory_direct.QUICK_FIRST``): the optima differ by solver round-off (about
1e-6 relative), which these BCD paths carry on. They rose by 1.3e-5, 1.8e-5 and 7.9e-4
relative; a fourth (sca, max-min, M = 3) moved by 3.1e-6, within the tolerance, and is kept.
Each new value reproduced exactly on two runs.

Eight pins (sca and hybrid at M = 2, 3) moved when the SCA trajectory step came to move the
power as well by default (the joint trajectory-power step, ``joint_step``,
:mod:`uavcvx.blocks.joint`): sca max-min +25.1 % and +17.4 %, sca pf +3.2 % and +1.0 %, sca mean
(M = 3) +0.064 %, hybrid max-min +1.1 % and +1.6 %, hybrid pf (M = 3) -0.078 %; the other four
moved by under 1e-7 relative and are kept. With ``joint_step=False`` the earlier values are
[23]'s BCD's. Each new value reproduced exactly on two runs.

The pins are compared to 1e-5 relative, not 1e-9 as before. Made and checked on one machine,
they reproduced there exactly; on another (same code, its own fresh install, an AMD EPYC
processor) 43 of the 45 reproduced to 1e-9, and two pf pins (sca and hybrid, M = 2) differed by
1.3e-6 and 2.9e-8 relative, with cvxpy 1.9.3 or 1.9.4 and highspy 1.15.1 or 1.16.1 alike (so
not those versions; presumably the processors' floating point, which these BCD paths pass on).
This is a weaker pin: the round-off-sized moves recorded above (1.9e-9, 5.3e-8, under 1e-7, the
hybrid pf pin's under 1e-5) would now pass unseen; the changes of behaviour above (0.5 % to
30 %) would still fail it, as would any move of 1e-5 or more.
"""
import pytest

import uavcvx

#: Relative tolerance of the pins (see the module docstring: machines' floating point differs).
PIN_RTOL = 1e-5

PINNED = {
    ('static', 'min', 1): 1.6571451602656142,
    ('static', 'min', 2): 1.5515451197319265,
    ('static', 'min', 3): 2.130523106207582,
    ('static', 'mean', 1): 2.1720676149796265,
    ('static', 'mean', 2): 2.4937194159403946,
    ('static', 'mean', 3): 3.1663431172583536,
    ('static', 'pf', 1): 2.0772915383718855,
    ('static', 'pf', 2): 3.0466634083701907,
    ('static', 'pf', 3): 4.227113781073852,
    ('circular', 'min', 1): 1.7328738668681414,
    ('circular', 'min', 2): 0.8574720506714281,
    ('circular', 'min', 3): 0.9935270317054036,
    ('circular', 'mean', 1): 2.15073407540282,
    ('circular', 'mean', 2): 1.2648159221012851,
    ('circular', 'mean', 3): 1.351146719345733,
    ('circular', 'pf', 1): 2.2539824216033235,
    ('circular', 'pf', 2): -0.027026419168497184,
    ('circular', 'pf', 3): 0.8708580939601923,
    ('sca', 'min', 1): 1.7356457206681941,
    ('sca', 'min', 2): 2.2117064232090136,
    ('sca', 'min', 3): 2.808869051630207,
    ('sca', 'mean', 1): 2.491806564708998,
    ('sca', 'mean', 2): 2.568378907776926,
    ('sca', 'mean', 3): 3.5961772894962376,
    ('sca', 'pf', 1): 2.3126139908557803,
    ('sca', 'pf', 2): 3.4065156102238636,
    ('sca', 'pf', 3): 4.5145129515314935,
    ('nonconvex', 'min', 1): 1.7474289885013221,
    ('nonconvex', 'min', 2): 2.33028169674977,
    ('nonconvex', 'min', 3): 3.013212815642737,
    ('nonconvex', 'mean', 1): 2.491806564708998,
    ('nonconvex', 'mean', 2): 2.5684469329353083,
    ('nonconvex', 'mean', 3): 3.597633399848449,
    ('nonconvex', 'pf', 1): 2.313680047180075,
    ('nonconvex', 'pf', 2): 3.4108863018996973,
    ('nonconvex', 'pf', 3): 4.542630874303825,
    ('hybrid', 'min', 1): 1.7446657346157333,
    ('hybrid', 'min', 2): 2.319488818795062,
    ('hybrid', 'min', 3): 2.995089938697776,
    ('hybrid', 'mean', 1): 2.491806564708998,
    ('hybrid', 'mean', 2): 2.568446932958077,
    ('hybrid', 'mean', 3): 3.597633367561592,
    ('hybrid', 'pf', 1): 2.313679958905008,
    ('hybrid', 'pf', 2): 3.41088618170682,
    ('hybrid', 'pf', 3): 4.538765906609152,
}


@pytest.mark.parametrize("method,objective,m", list(PINNED), ids=[f"{a}-{b}-M{c}" for a, b, c in PINNED])
def test_pinned_objective(method, objective, m):
    sc = uavcvx.Scenario.random(4, m, 6.0, side=800.0, rng=10 + m)
    kw = dict(max_iter=2)
    if method == "hybrid":
        kw["polish_rounds"] = 1
    sol = uavcvx.solve(sc, method, objective, **kw)
    assert sol.objective == pytest.approx(PINNED[(method, objective, m)], rel=PIN_RTOL)
    assert uavcvx.check(sc, sol).ok
