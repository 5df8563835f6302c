import numpy as np
import pytest

import uavcvx
from uavcvx.blocks import clean_schedule
from uavcvx.blocks.nonconvex import NonconvexProblem
from uavcvx.channel import evaluate
from uavcvx.init import initial_trajectory

from .conftest import small


def _fd(f, x, eps=1e-6):
    g = np.zeros((np.atleast_1d(f(x)).size, x.size))
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        g[:, i] = (np.atleast_1d(f(x + e)) - np.atleast_1d(f(x - e))) / (2 * eps)
    return g


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_gradients_and_jacobians_match_finite_differences(objective, m, rng):
    sc = small(n_users=3, n_uavs=m, period=3.0, seed=m, d_min=10.0)
    q = initial_trajectory(sc, "kmeans", rng=1) + rng.normal(scale=20.0, size=(m, sc.n_slots, 2))
    p = rng.uniform(0.2, 1.0, (m, sc.n_slots)) * sc.p_max
    a = clean_schedule(rng.uniform(0.1, 1, (m, 3, sc.n_slots)))
    prob = NonconvexProblem(sc, objective, a, q, p, variables=("q", "p"))
    x = prob.pack(eta=0.3)
    np.testing.assert_allclose(prob.rate_jac(x), _fd(prob.rates, x)[:, :prob.nq + prob.np_],
                               rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(prob.grad(x), _fd(prob.fun, x)[0], rtol=1e-5, atol=1e-8)
    for con in prob.constraints():
        if hasattr(con, "jac"):
            jac = con.jac(x)
            jac = jac.toarray() if hasattr(jac, "toarray") else np.asarray(jac)
            np.testing.assert_allclose(jac, _fd(con.fun, x), rtol=1e-5, atol=1e-7)
    if objective != "min":
        # Hessian of the objective (q-q and p-p blocks exact) against differences of the gradient
        h = prob.hess(x)
        v = rng.normal(size=x.size)
        hv = h @ v if not hasattr(h, "matvec") else h.matvec(v)
        fd = (prob.grad(x + 1e-6 * v) - prob.grad(x - 1e-6 * v)) / 2e-6
        qv = np.zeros_like(v)
        qv[:prob.nq] = v[:prob.nq]  # along q only the cross terms vanish
        hq = h @ qv if not hasattr(h, "matvec") else h.matvec(qv)
        fdq = (prob.grad(x + 1e-6 * qv) - prob.grad(x - 1e-6 * qv)) / 2e-6
        np.testing.assert_allclose(hq[:prob.nq], fdq[:prob.nq], rtol=1e-4, atol=1e-6)
        assert np.all(np.isfinite(hv)) and np.all(np.isfinite(fd))


@pytest.mark.parametrize("objective", ["min", "pf"])
def test_hybrid_never_below_sca_and_feasible(objective):
    sc = small(n_users=4, n_uavs=2, period=6.0, seed=11)
    sca = uavcvx.solve(sc, "sca", objective, max_iter=6)
    hyb = uavcvx.solve(sc, "hybrid", objective, max_iter=6, polish_rounds=1, nlp_solver="trust-constr")
    assert hyb.objective >= sca.objective - 1e-12
    assert uavcvx.check(sc, hyb).ok
    polish = [r for r in hyb.history if r.get("phase") == "polish"]
    assert polish, "the hybrid must record its polish rounds"
    kkt = polish[0]["blocks"]["joint"]["extras"].get("optimality")
    assert kkt is not None and np.isfinite(kkt)


#: Tolerance on trust-constr's first-order optimality (KKT) residual at the hybrid's last polish
#: solve: the infinity norm of the Lagrangian's gradient in the solver's scaled variables
#: (positions in steps V_max delta_t, powers in P_max, rates in bps/Hz). The polish stops at its
#: iteration limit rather than at gtol; the residuals measured on 18 small cases (3 objectives,
#: M = 1..3) were 1e-8 to 2.1e-3.
KKT_TOL = 1e-2


@pytest.mark.parametrize("objective,m", [("min", 1), ("min", 2), ("pf", 2), ("mean", 2), ("min", 3)])
def test_kkt_residual_small_at_hybrid_result(objective, m):
    sc = uavcvx.Scenario.random(5, m, 12.0, side=1000.0, rng=1)
    hyb = uavcvx.solve(sc, "hybrid", objective, max_iter=15, nlp_solver="trust-constr")
    polish = [r for r in hyb.history if r.get("phase") == "polish"]
    ex = polish[-1]["blocks"]["joint"]["extras"]
    assert ex["optimality"] <= KKT_TOL, ex
    assert uavcvx.check(sc, hyb).ok


def test_nonconvex_never_below_initial_and_feasible():
    sc = small(n_users=3, n_uavs=2, period=5.0, seed=12)
    sol = uavcvx.solve(sc, "nonconvex", "min", max_iter=2)
    assert sol.objective >= sol.initial_objective
    assert uavcvx.check(sc, sol).ok
    obj = [r["objective"] for r in sol.history]
    assert all(b >= a for a, b in zip(obj, obj[1:]))


@pytest.mark.parametrize("objective", ["min", "pf"])
def test_nonconvex_steps_come_from_trust_constr(objective):
    """With nlp_solver="trust-constr" the direct method's steps are trust-constr's own (not all
    from the IPOPT fallback)."""
    sc = uavcvx.Scenario.random(6, 2, 20.0, rng=1)
    sol = uavcvx.solve(sc, "nonconvex", objective, max_iter=6, nlp_solver="trust-constr")
    for block in ("trajectory", "power"):
        own = [h for h in sol.history[1:] if h["blocks"][block].get("accepted")
               and h["blocks"][block]["accepted_backend"] == "trust-constr"]
        assert own, block


def _augmented(rng, n=40, m=12, dense_rows=2):
    """``[[I, A^T], [A, 0]]`` for a random sparse ``A`` (m x n) with a few dense rows, as
    trust-constr's projections build it."""
    import scipy.sparse as sp

    a = sp.random(m, n, density=0.1, random_state=int(rng.integers(1 << 30)), format="lil")
    a[:dense_rows, :] = rng.normal(size=(dense_rows, n))
    a = sp.csr_matrix(a) + sp.eye(m, n)  # full row rank
    return sp.bmat([[sp.eye(n), a.T], [a, None]], format="csc")


def test_augmented_system_ordering_solves_alike_and_is_restored(rng):
    """Inside ``augmented_system_ordering`` SciPy's ``factorized`` solves the augmented systems
    as before (to rounding) with the minimum-degree ordering; outside, the original is back,
    also after nested and overlapping uses and after an exception."""
    import scipy.sparse.linalg as sla

    from uavcvx.blocks import nonconvex

    original = sla.factorized
    k = _augmented(rng)
    rhs = rng.normal(size=k.shape[0])
    ref = original(k)(rhs)
    with nonconvex.augmented_system_ordering():
        assert sla.factorized is not original
        with nonconvex.augmented_system_ordering():
            got = sla.factorized(k)(rhs)
        assert sla.factorized is not original  # the outer use still holds it
    assert sla.factorized is original
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(k @ got, rhs, atol=1e-9)
    with pytest.raises(ZeroDivisionError):
        with nonconvex.augmented_system_ordering():
            1 / 0
    assert sla.factorized is original
    # a run's first (small) system: the ordering with the smaller factors is kept for the run
    fill = {}
    for name, kw in (("package", nonconvex.AUGMENTED_ORDERING), ("default", nonconvex.DEFAULT_ORDERING)):
        lu = sla.splu(k, **kw)
        fill[name] = lu.L.nnz + lu.U.nnz
    with nonconvex.augmented_system_ordering():
        sla.factorized(k)
        kept = nonconvex._run.state["ordering"]
    best = nonconvex.DEFAULT_ORDERING if fill["default"] < fill["package"] else nonconvex.AUGMENTED_ORDERING
    assert kept == best


def test_trust_constr_same_optimum_under_either_ordering(monkeypatch):
    """The trust-constr trajectory NLP reaches the same optimum with SuperLU's default settings
    (COLAMD) and with the package's (minimum degree on A^T + A, symmetric mode): one program,
    two orderings."""
    from uavcvx.blocks import nonconvex

    sc = small(n_users=4, n_uavs=2, period=6.0, seed=3, d_min=10.0)
    sol = uavcvx.solve(sc, "sca", "min", max_iter=3)
    out = {}
    monkeypatch.setattr(nonconvex, "PROBE_SECONDS", 0.0)  # no probing: each run on one ordering
    for name, spec in (("colamd", {}), ("package", nonconvex.AUGMENTED_ORDERING)):
        monkeypatch.setattr(nonconvex, "AUGMENTED_ORDERING", spec)
        prob = NonconvexProblem(sc, "min", sol.schedule, sol.trajectory, sol.power, ("q",))
        q, _, info = prob.solve(maxiter=3000)
        out[name] = (q, info)
    (qa, ia), (qb, ib) = out.values()
    assert ia["status"] in (1, 2) and ib["status"] in (1, 2)
    fa = evaluate(sc, qa, sol.power, sol.schedule)[1]
    fb = evaluate(sc, qb, sol.power, sol.schedule)[1]
    assert fa == pytest.approx(fb, rel=1e-5)
    assert fa >= sol.objective - 1e-6  # an NLP step from the SCA point does not lose


def test_a_factorisation_is_started_only_if_twice_the_longest_so_far_fits(rng):
    """Within a deadline, the next factorisation must fit ``FACTORISATION_MARGIN`` times the
    longest one so far, of the run or of an earlier system of its shape (one run's systems
    differ in their values, and so in their pivoting and time); otherwise it is not started."""
    import time

    import scipy.sparse.linalg as sla

    from uavcvx.blocks import nonconvex

    k = _augmented(rng)
    with nonconvex.augmented_system_ordering(deadline=time.perf_counter() + 60.0):
        sla.factorized(k)  # the first: no prediction yet
        run = nonconvex._run.state
        assert 0.0 < run["longest"] < 1.0
        run["longest"] = 35.0  # as if one had taken 35 s: 70 s do not fit in the minute left
        with pytest.raises(nonconvex._OutOfTime):
            sla.factorized(k)
        run["longest"] = 5.0  # 10 s do
        sla.factorized(k)
        assert run["longest"] == 5.0  # the longest so far, not the last
    # a later run's first factorisation is predicted from earlier systems of its shape
    saved = dict(nonconvex._longest_by_shape)
    try:
        nonconvex._longest_by_shape[k.shape] = 35.0
        with nonconvex.augmented_system_ordering(deadline=time.perf_counter() + 60.0):
            with pytest.raises(nonconvex._OutOfTime):
                sla.factorized(k)
        with nonconvex.augmented_system_ordering():  # no deadline: always started
            sla.factorized(k)
    finally:
        nonconvex._longest_by_shape.clear()
        nonconvex._longest_by_shape.update(saved)


def test_trust_constr_stops_before_a_factorisation_past_its_deadline():
    """With no time left, trust-constr's run ends before its first factorisation, at the start,
    marked as stopped by the time limit (not an error, not a dense fallback)."""
    from uavcvx.status import Status

    sc = small(n_users=3, n_uavs=2, period=4.0, seed=1, d_min=10.0)
    sol = uavcvx.solve(sc, "sca", "min", max_iter=2)
    prob = NonconvexProblem(sc, "min", sol.schedule, sol.trajectory, sol.power, ("q",))
    q, _, info = prob.solve(time_limit=0.0)
    assert info["stopped"] is Status.TIME_LIMIT and info["status"] == 3
    np.testing.assert_allclose(q, sol.trajectory, atol=1e-9)
