"""The IPOPT (CasADi) form of the non-convex blocks, and the NLP-only nonconvex method."""
import numpy as np
import pytest

import uavcvx
from uavcvx.blocks import clean_schedule
from uavcvx.blocks.ipopt import IpoptModel, model_rates
from uavcvx.blocks.nonconvex import NLP_SOLVERS, NonconvexProblem
from uavcvx.errors import OptionsError
from uavcvx.init import initial_trajectory

from .conftest import small


def _fd(f, x, eps=1e-6):
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((np.atleast_1d(f(x + e)) - np.atleast_1d(f(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)


def _problem(variables, m=2, objective="min", altitude=None, channel=None, rng=None):
    kw = {}
    if altitude is not None:
        kw.update(altitude=altitude)
    if channel is not None:
        kw.update(channel=channel)
    sc = small(n_users=3, n_uavs=m, period=3.0, seed=m, d_min=10.0, **kw)
    rng = np.random.default_rng(5) if rng is None else rng
    q = initial_trajectory(sc, "kmeans", rng=1) + rng.normal(scale=20.0, size=(m, sc.n_slots, 2))
    if sc.variable_altitude:
        q = np.concatenate([q, rng.uniform(80.0, 200.0, (m, sc.n_slots, 1))], axis=-1)
    p = rng.uniform(0.2, 1.0, (m, sc.n_slots)) * sc.p_max
    a = clean_schedule(rng.uniform(0.1, 1, (m, 3, sc.n_slots)))
    return sc, NonconvexProblem(sc, objective, a, q, p, variables)


@pytest.mark.parametrize("variables", [("q",), ("p",), ("q", "p")])
@pytest.mark.parametrize("setting", ["free-space", "urban-3d"])
def test_casadi_rates_and_derivatives_match_the_analytic_model(variables, setting):
    """The CasADi rates equal RateModel's; their automatic derivatives equal RateModel's
    analytic gradients and central finite differences."""
    kw = {} if setting == "free-space" else {"altitude": (60.0, 400.0), "channel": "urban"}
    sc, prob = _problem(variables, **kw)
    model = IpoptModel(prob)
    x = prob.pack(eta=0.3)
    np.testing.assert_allclose(model_rates(model, prob, x), prob.rates(x), rtol=1e-12, atol=1e-14)
    import casadi as ca

    z = ca.SX.sym("z", prob.size)
    par = model.parameters(prob)
    jac_fn = ca.Function("j", [z], [ca.jacobian(model.rates_fn(z, par), z)])
    jz = np.asarray(jac_fn(x / model.d))  # d R / d z
    nv = prob.nq + prob.np_
    analytic = prob.rate_jac(x) * model.d[:nv]   # chain rule: z = x / d
    np.testing.assert_allclose(jz[:, :nv], analytic, rtol=1e-8, atol=1e-10)
    fd = _fd(lambda zz: model_rates(model, prob, model.d * zz), x / model.d)
    np.testing.assert_allclose(jz, fd, rtol=1e-5, atol=1e-8)


def test_kkt_residual_at_ipopt_solution():
    """Stationarity of the Lagrangian at IPOPT's answer, with the objective's and constraints'
    gradients taken by finite differences (independent of CasADi's derivatives): small next
    to the objective gradient; and complementarity of the bound multipliers."""
    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=3, d_min=50.0)
    sol = uavcvx.solve(sc, "sca", max_iter=2)
    prob = NonconvexProblem(sc, "min", sol.schedule, sol.trajectory, sol.power, ("q",))
    model = IpoptModel(prob)
    info = model.solve(prob, radius=None)
    assert info["raw_status"] == "Solve_Succeeded"
    z, par = info["z"], model.parameters(prob)
    f = lambda zz: float(model.f_fn(zz, par))  # noqa: E731
    g = lambda zz: np.asarray(model.g_fn(zz, par)).ravel()  # noqa: E731
    gf = _fd(f, z)
    jg = _fd(g, z)
    res = gf + jg.T @ info["lam_g"] + info["lam_x"]
    assert np.max(np.abs(res)) <= 1e-5 * max(1.0, np.max(np.abs(gf)) + np.max(np.abs(info["lam_g"])))
    # multipliers of inactive constraints vanish (complementarity), within IPOPT's tolerance
    gz = g(z)
    slack = np.minimum(np.abs(gz - model.lbg), np.abs(model.ubg - gz))
    assert np.max(np.abs(info["lam_g"]) * np.minimum(slack, 1e3)) <= 1e-6
    # the answer is not worse than the start, and feasible after the block's own check
    q, _, _ = prob.unpack(info["x"])
    traj = prob.iu.q_out(q)
    new = uavcvx.channel.user_rates(sc, traj, sol.power, sol.schedule).min()
    assert new >= sol.objective - 1e-9


@pytest.mark.parametrize("variables", [("q",), ("p",), ("q", "p"), ("q", "p", "a")])
def test_lifted_pf_solution_is_stationary_for_the_sum_of_log_rates(variables):
    """pf is posed for IPOPT with lifted rate variables (v_k <= R_k, objective sum log v_k): at
    IPOPT's answer each v_k equals its R_k, and the point is a KKT point of the unlifted program
    (max sum_k log R_k under the same constraints), the gradient of sum log R taken by finite
    differences of NumPy's rates, independent of the CasADi model; the answer is not below the
    start."""
    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=3, d_min=50.0)
    sol = uavcvx.solve(sc, "sca", "pf", max_iter=2)
    prob = NonconvexProblem(sc, "pf", sol.schedule, sol.trajectory, sol.power, variables)
    model = IpoptModel(prob)
    assert model.n_lift == sc.n_users and model.nx == prob.size + sc.n_users
    info = model.solve(prob, radius=None)
    assert info["raw_status"] == "Solve_Succeeded"
    z, x, k = info["z"], info["x"], sc.n_users
    v = z[prob.size:] * model.d[prob.size:]
    rates = prob.rates(x) if not prob.use_a else uavcvx.channel.user_rates(
        sc, prob.iu.q_out(prob.unpack(x)[0]), np.asarray(prob.unpack(x)[1]) * sc.p_max, prob.unpack_schedule(x))
    np.testing.assert_allclose(v, rates, rtol=1e-6)

    def unlifted(zz):  # -sum log R at the model's scaled point (the lifted entries unused)
        xx = model.d[:prob.size] * zz
        if prob.use_a:
            q, p, _ = prob.unpack(xx)
            r = uavcvx.channel.user_rates(sc, prob.iu.q_out(q), p * sc.p_max, prob.unpack_schedule(xx))
        else:
            r = NonconvexProblem(sc, "pf", sol.schedule, sol.trajectory, sol.power, variables).rates(xx)
        return -np.sum(np.log(r))

    par = model.parameters(prob)
    g = lambda zz: np.asarray(model.g_fn(np.r_[zz, z[prob.size:]], par)).ravel()[k:]  # noqa: E731
    zp = z[:prob.size]
    gf = _fd(unlifted, zp)
    jg = _fd(g, zp)
    res = gf + jg.T @ info["lam_g"][k:] + info["lam_x"][:prob.size]
    assert np.max(np.abs(res)) <= 1e-4 * max(1.0, np.max(np.abs(gf)))
    assert np.sum(np.log(rates)) >= sol.objective - 1e-6


@pytest.mark.parametrize("nlp", NLP_SOLVERS)
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
def test_nonconvex_takes_no_sca_step(nlp, objective):
    """Every attempt of a nonconvex run is an NLP solve; the accepted steps name their solver."""
    sc = uavcvx.Scenario.random(5, 2, 12.0, side=1000.0, rng=4)
    sol = uavcvx.solve(sc, "nonconvex", objective, max_iter=4, nlp_solver=nlp)
    assert sol.options["nlp_solver"] == nlp
    own = 0
    for h in sol.history[1:]:
        if h.get("phase") == "polish":  # the full polish (IPOPT), then the joint block if rejected
            tried = h["blocks"]["joint"]["attempts"]
            assert tried[0]["backend"] == "ipopt" and tried[0]["block"] == "full", h
            assert {t["backend"] for t in tried} <= set(NLP_SOLVERS), h
            continue
        for kind in ("trajectory", "power"):
            b = h["blocks"][kind]
            assert {a["backend"] for a in b["attempts"]} <= set(NLP_SOLVERS), b
            if b.get("accepted"):
                assert b["accepted_backend"] in NLP_SOLVERS
                own += b["accepted_backend"] == nlp
    assert own > 0  # the named solver's own steps, not all from the fallback
    assert uavcvx.check(sc, sol).ok


@pytest.mark.parametrize("m", [1, 2, 3, 5])
@pytest.mark.parametrize("objective", ["min", "mean", "pf", "weighted-min", "weighted-sum"])
def test_ipopt_nonconvex_monotone_and_feasible(objective, m):
    sc = uavcvx.Scenario.random(6, m, 8.0, side=1000.0, rng=20 + m, weights=np.arange(1.0, 7.0))
    sol = uavcvx.solve(sc, "nonconvex", objective, max_iter=3, nlp_solver="ipopt")
    obj = [r["objective"] for r in sol.history]
    assert all(b >= a - 1e-12 * max(1.0, abs(a)) for a, b in zip(obj, obj[1:])), obj
    assert sol.objective >= sol.initial_objective
    assert uavcvx.check(sc, sol).ok


def test_ipopt_nonconvex_3d_probabilistic_los():
    sc = uavcvx.Scenario.random(5, 2, 10.0, side=1000.0, rng=2, altitude=(60.0, 400.0), channel="urban")
    sol = uavcvx.solve(sc, "nonconvex", max_iter=3)
    obj = [r["objective"] for r in sol.history]
    assert all(b >= a for a, b in zip(obj, obj[1:]))
    assert uavcvx.check(sc, sol).ok
    steps = [h["blocks"]["trajectory"] for h in _bcd(sol.history)]
    assert any(b.get("accepted") and b["accepted_backend"] == "ipopt" for b in steps)


def _bcd(history):
    """The BCD iterations of a history (after the start, before any polish)."""
    return [h for h in history[1:] if h.get("phase") != "polish"]


def _broken(name):
    def fail(*a, **k):
        raise RuntimeError(f"injected {name} failure")
    return fail


@pytest.mark.parametrize("broken", NLP_SOLVERS)
def test_a_broken_nlp_solver_is_recorded_and_the_other_takes_over(monkeypatch, broken):
    from uavcvx.blocks import ipopt, nonconvex

    if broken == "ipopt":
        monkeypatch.setattr(ipopt.IpoptModel, "solve", _broken("ipopt"))
    else:
        monkeypatch.setattr(nonconvex, "minimize", _broken("trust-constr"))
    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=6)
    sol = uavcvx.solve(sc, "nonconvex", max_iter=2, nlp_solver=broken)
    faults = sol.faults()
    assert any(f["backend"] == broken and f["status"] == "error" and "injected" in f["error"] for f in faults)
    other = next(n for n in NLP_SOLVERS if n != broken)
    accepted = {h["blocks"][k]["accepted_backend"] for h in _bcd(sol.history) for k in ("trajectory", "power")
                if h["blocks"][k].get("accepted")}
    assert accepted == {other}  # never an SCA backend, never the broken one
    assert uavcvx.check(sc, sol).ok and sol.objective >= sol.initial_objective


def test_both_nlp_solvers_broken_keeps_the_start(monkeypatch):
    from uavcvx.blocks import ipopt, nonconvex

    monkeypatch.setattr(ipopt.IpoptModel, "solve", _broken("ipopt"))
    monkeypatch.setattr(nonconvex, "minimize", _broken("trust-constr"))
    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=6)
    sol = uavcvx.solve(sc, "nonconvex", max_iter=2)
    assert not any(h["blocks"][k].get("accepted") for h in _bcd(sol.history) for k in ("trajectory", "power"))
    assert not any(h["accepted"]["joint"] for h in sol.history if h.get("phase") == "polish")
    assert uavcvx.check(sc, sol).ok
    assert sol.objective >= sol.initial_objective


def test_nlp_solver_option_is_validated():
    sc = small()
    with pytest.raises(OptionsError, match="nlp_solver"):
        uavcvx.solve(sc, "nonconvex", nlp_solver="fmincon")
    with pytest.raises(OptionsError, match="NLP solver"):
        from uavcvx.blocks.nonconvex import NonconvexTrajectoryBlock

        sol = uavcvx.solve(sc, "sca", max_iter=1)
        NonconvexTrajectoryBlock(sc).solve(sol.trajectory, sol.power, sol.schedule, backend="clarabel")


def test_hybrid_polish_with_each_nlp_solver():
    sc = small(n_users=4, n_uavs=2, period=6.0, seed=11)
    sca = uavcvx.solve(sc, "sca", max_iter=6)
    for nlp in NLP_SOLVERS:
        hyb = uavcvx.solve(sc, "hybrid", max_iter=6, polish_rounds=1, nlp_solver=nlp)
        polish = [r for r in hyb.history if r.get("phase") == "polish"]
        assert polish and polish[0]["blocks"]["joint"]["backend"] == nlp
        assert hyb.objective >= sca.objective - 1e-12 and uavcvx.check(sc, hyb).ok


def test_nlp_solvers_stop_at_a_spent_time_limit_and_at_ctrl_c():
    """A per-call time limit (what is left of the solve's) and Ctrl-C end both NLP solvers at
    their next iteration, with status time_limit / interrupted; without either they solve."""
    from uavcvx import interrupt
    from uavcvx.status import Status

    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=3, d_min=50.0)
    sol = uavcvx.solve(sc, "sca", max_iter=2)
    prob = NonconvexProblem(sc, "min", sol.schedule, sol.trajectory, sol.power, ("q",))
    model = IpoptModel(prob)
    free = model.solve(prob, radius=None, time_limit=60.0)
    assert free["status"] is Status.OPTIMAL and free["nit"] > 2
    spent = model.solve(prob, radius=None, time_limit=0.0)
    assert spent["status"] is Status.TIME_LIMIT and spent["raw_status"] == "User_Requested_Stop"
    assert spent["nit"] <= 1
    _, _, info = prob.solve(time_limit=0.0)
    assert info["stopped"] is Status.TIME_LIMIT and info["nit"] <= 2
    try:
        with interrupt.interrupt_guard():
            interrupt.request()
            cut = model.solve(prob, radius=None)
            _, _, tc = prob.solve()
    finally:
        interrupt._state["requested"] = False
    assert cut["status"] is Status.INTERRUPTED and cut["nit"] <= 1
    assert tc["stopped"] is Status.INTERRUPTED
    # the block reports it, and the solve keeps its best point
    again = model.solve(prob, radius=None)
    assert again["status"] is Status.OPTIMAL


@pytest.mark.parametrize("variables", [("q",), ("p",), ("q", "p")])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("setting", ["free-space", "urban-3d"])
def test_analytic_callbacks_give_ipopt_the_automatic_derivatives(variables, objective, setting):
    """IPOPT's objective gradient, constraint Jacobian and Lagrangian Hessian from the analytic
    callbacks equal CasADi's automatic ones at a random point and random multipliers; in the
    joint block the rates' position-power cross terms are the only difference (left out; pf's
    lifted objective adds only the diagonal 1/v^2 of its rate variables)."""
    kw = {} if setting == "free-space" else {"altitude": (60.0, 400.0), "channel": "urban"}
    sc, prob = _problem(variables, objective=objective, **kw)
    ad = IpoptModel(prob, derivatives="ad")
    an = IpoptModel(prob, derivatives="analytic")
    z = ad.scaled(prob, prob.pack(eta=0.3))
    # each model's own parameters (the automatic one holds the gains in place of a fixed trajectory)
    par_ad, par_an = ad.parameters(prob), an.parameters(prob)
    assert ad.gain_par is (variables == ("p",)) and not an.gain_par
    lam_g = np.random.default_rng(0).normal(size=ad.n_g)
    assert an.n_g == ad.n_g
    np.testing.assert_array_equal(an.lbg, ad.lbg)
    np.testing.assert_array_equal(an.ubg, ad.ubg)
    for name in ("nlp_grad_f", "nlp_jac_g"):
        for a, b in zip(ad.solver.get_function(name)(z, par_ad), an.solver.get_function(name)(z, par_an)):
            np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-10, atol=1e-12)
    h_ad = np.triu(np.array(ad.solver.get_function("nlp_hess_l")(z, par_ad, 0.7, lam_g)))
    h_an = np.triu(np.array(an.solver.get_function("nlp_hess_l")(z, par_an, 0.7, lam_g)))
    if variables == ("q", "p"):
        cross = np.zeros_like(h_ad, dtype=bool)
        cross[:prob.nq, prob.nq:prob.nq + prob.np_] = True
        assert np.all(h_an[cross] == 0.0)
        assert np.max(np.abs(h_ad[cross] - h_an[cross])) > 0.0  # the terms left out do exist
        h_ad[cross] = h_an[cross] = 0.0
    np.testing.assert_allclose(h_an, h_ad, rtol=1e-9, atol=1e-9 * np.max(np.abs(h_ad)))
    x = prob.pack(eta=0.3)
    np.testing.assert_allclose(model_rates(an, prob, x), prob.rates(x), rtol=1e-12, atol=1e-14)


VARIABLE_SETS = [("q",), ("p",), ("q", "p"), ("q", "p", "a")]


SLOT_CASES = ([(v, o, s, 2) for v in VARIABLE_SETS for o in ("min", "mean", "pf") for s in ("free-space", "urban-3d")]
              + [(v, "min", "free-space", m) for v in VARIABLE_SETS for m in (1, 3)])


@pytest.mark.parametrize("variables,objective,setting,m", SLOT_CASES,
                         ids=[f"{''.join(v)}-{o}-{s}-M{m}" for v, o, s, m in SLOT_CASES])
def test_slot_wise_derivatives_equal_the_whole_expressions(variables, objective, setting, m):
    """The slot-wise automatic derivatives ("ad": one slot differentiated, mapped over the
    slots) equal CasADi's derivatives of the whole NLP expression ("ad-whole") at a random
    point and random multipliers: objective gradient, constraint values and Jacobian, and the
    Lagrangian Hessian's upper triangle, every block (the full one too), objective, channel and
    fleet size; and the rates equal RateModel's."""
    kw = {} if setting == "free-space" else {"altitude": (60.0, 400.0), "channel": "urban"}
    sc, prob = _problem(variables, m=m, objective=objective, **kw)
    slot = IpoptModel(prob, derivatives="ad")
    whole = IpoptModel(prob, derivatives="ad-whole")
    assert slot.gain_par is whole.gain_par is (variables == ("p",))
    assert slot.n_g == whole.n_g
    np.testing.assert_array_equal(slot.lbg, whole.lbg)
    np.testing.assert_array_equal(slot.ubg, whole.ubg)
    rng = np.random.default_rng(m)
    z = slot.scaled(prob, prob.pack(eta=0.3)) * (1 + 1e-2 * rng.normal(size=slot.nx))
    par = slot.parameters(prob)
    np.testing.assert_array_equal(par, whole.parameters(prob))
    lam_g = rng.normal(size=slot.n_g)
    for name, args in (("nlp_grad_f", (z, par)), ("nlp_jac_g", (z, par)), ("nlp_hess_l", (z, par, 0.7, lam_g))):
        a, b = slot.solver.get_function(name)(*args), whole.solver.get_function(name)(*args)
        for u, v in zip(a if isinstance(a, (list, tuple)) else [a], b if isinstance(b, (list, tuple)) else [b]):
            u, v = np.array(u), np.array(v)
            if name == "nlp_hess_l":
                u, v = np.triu(u), np.triu(v)
            assert u.shape == v.shape
            np.testing.assert_allclose(u, v, rtol=1e-11, atol=1e-12 * max(1.0, np.max(np.abs(v), initial=0.0)))
    x = prob.pack(eta=0.3)
    np.testing.assert_allclose(model_rates(slot, prob, x), prob.rates(x), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("variables", [("q",), ("p",)])
def test_slot_wise_derivatives_reach_the_whole_expressions_ipopt_solution(variables):
    """Same derivatives, so IPOPT takes the same steps: same status, iterations and point.
    (On long runs, as the full block's 170 iterations from a random point, round-off can take
    the two to different local optima; the derivatives themselves are compared above.)"""
    sc, prob = _problem(variables)
    out = [IpoptModel(prob, derivatives=d).solve(prob, radius=None if "a" in variables else 2.0)
           for d in ("ad", "ad-whole")]
    assert out[0]["raw_status"] == out[1]["raw_status"] == "Solve_Succeeded"
    assert out[0]["nit"] == out[1]["nit"]
    np.testing.assert_allclose(out[0]["x"], out[1]["x"], rtol=1e-7, atol=1e-9)


def test_analytic_callbacks_reach_the_same_ipopt_solution_on_the_power_block():
    """With exact Hessians both ways, IPOPT takes the same steps: same status, iterations and
    point (power block, max-min)."""
    sc, prob = _problem(("p",))
    out = [IpoptModel(prob, derivatives=d).solve(prob) for d in ("ad", "analytic")]
    assert out[0]["raw_status"] == out[1]["raw_status"] == "Solve_Succeeded"
    assert out[0]["nit"] == out[1]["nit"]
    np.testing.assert_allclose(out[1]["x"], out[0]["x"], rtol=1e-7, atol=1e-9)


def test_block_with_analytic_derivatives_improves_and_is_feasible():
    from uavcvx.blocks.nonconvex import NonconvexTrajectoryBlock

    sc = uavcvx.Scenario.random(4, 2, 10.0, side=800.0, rng=3, d_min=50.0)
    sol = uavcvx.solve(sc, "sca", init="kmeans", max_iter=2)
    blk = NonconvexTrajectoryBlock(sc, "min", "ipopt", ipopt_derivatives="analytic")
    q, res = blk.solve(sol.trajectory, sol.power, sol.schedule)
    assert res.found and res.backend == "ipopt"
    assert res.status in ("optimal", "inaccurate"), res
    assert res.objective >= sol.objective - 1e-9
    assert res.objective > sol.objective * (1 + 1e-4)  # it moved the trajectory up
    assert blk._ipopt.derivatives == "analytic"
    assert uavcvx.check(sc, trajectory=q, power=sol.power, schedule=sol.schedule).ok
    with pytest.raises(OptionsError, match="ipopt_derivatives"):
        NonconvexTrajectoryBlock(sc, "min", "ipopt", ipopt_derivatives="symbolic")


@pytest.mark.parametrize("m", [1, 2, 3])
def test_nonconvex_with_analytic_derivatives_follows_the_automatic_run(m):
    """solve(ipopt_derivatives="analytic"): the trajectory and power blocks get the same exact
    derivatives, so the BCD path is the automatic-derivative one to IPOPT's tolerance; the run
    is feasible and takes only IPOPT steps."""
    sc = uavcvx.Scenario.random(5, m, 12.0, side=1000.0, rng=4)
    ad = uavcvx.solve(sc, "nonconvex", max_iter=3)
    an = uavcvx.solve(sc, "nonconvex", max_iter=3, ipopt_derivatives="analytic")
    assert an.options["ipopt_derivatives"] == "analytic" and ad.options["ipopt_derivatives"] == "ad"
    assert len(an.history) == len(ad.history)
    for a, b in zip(ad.history, an.history):
        assert b["objective"] == pytest.approx(a["objective"], rel=1e-6)
    for h in an.history[1:]:
        for kind in ("trajectory", "power"):
            b = h["blocks"].get(kind)
            if b and b.get("accepted"):
                assert b["accepted_backend"] == "ipopt"
    assert uavcvx.check(sc, an).ok
    with pytest.raises(OptionsError, match="ipopt_derivatives"):
        uavcvx.solve(sc, "nonconvex", max_iter=1, ipopt_derivatives="symbolic")


def test_ipopt_derivatives_default_is_slot_wise_with_or_without_a_time_limit():
    """The default derivatives are the slot-wise automatic ones, under a time limit too (their
    model build is as short as the analytic one's); an explicit choice holds either way, and
    the whole-expression form runs the same BCD blocks."""
    sc = uavcvx.Scenario.random(4, 2, 10.0, side=1000.0, rng=1)
    free = uavcvx.solve(sc, "nonconvex", max_iter=2)
    assert free.options["ipopt_derivatives"] == "ad"
    timed = uavcvx.solve(sc, "nonconvex", max_iter=1, time_limit=600.0)
    assert timed.options["ipopt_derivatives"] == "ad" and uavcvx.check(sc, timed).ok
    for name in ("analytic", "ad-whole"):
        forced = uavcvx.solve(sc, "nonconvex", max_iter=2, time_limit=600.0, ipopt_derivatives=name)
        assert forced.options["ipopt_derivatives"] == name and uavcvx.check(sc, forced).ok
    # the BCD's first iteration takes the same steps both ways; later long IPOPT runs (here the
    # second power block's 120-140 iterations) can part by round-off to nearby stationary points
    runs = [uavcvx.solve(sc, "nonconvex", max_iter=2, full_polish=False, ipopt_derivatives=name)
            for name in ("ad", "ad-whole")]
    first = [{b: r.get("attempts", [r])[0]["objective"] for b, r in sol.history[1]["blocks"].items()}
             for sol in runs]
    assert first[0].keys() == first[1].keys() == {"schedule", "trajectory", "power"}
    for b in first[0]:
        assert first[1][b] == pytest.approx(first[0][b], rel=1e-9)
    assert runs[1].objective == pytest.approx(runs[0].objective, rel=1e-3)


def test_ipopt_iterate_at_its_iteration_limit_is_returned_feasible():
    """IPOPT stopped by its iteration limit: the block still returns the last iterate,
    shortened to a feasible point, with status iteration_limit and ``kept_iterate``; its
    objective is the exact one there. A full solve from the same point ends optimal."""
    from uavcvx.blocks.nonconvex import NonconvexTrajectoryBlock

    sc = uavcvx.Scenario.random(5, 2, 30.0, side=1000.0, rng=3)
    q = initial_trajectory(sc, "kmeans", rng=0)
    p = np.full((2, sc.n_slots), sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p)
    blk = NonconvexTrajectoryBlock(sc, "min", "ipopt")
    q_new, res = blk.solve(q, p, a, radius=None, options={"max_iter": 2})
    assert res.status == "iteration_limit" and res.found and q_new is not None
    assert res.extras["raw_status"] == "Maximum_Iterations_Exceeded" and res.extras["kept_iterate"]
    assert uavcvx.check(sc, trajectory=q_new, power=p, schedule=a).ok
    exact = sc.objective("min").value(uavcvx.channel.user_rates(sc, q_new, p, a))
    assert res.objective == pytest.approx(exact, rel=1e-12)
    _, full = blk.solve(q, p, a, radius=None)
    assert full.status == "optimal" and "kept_iterate" not in full.extras


# ---------------------------------------------------------------------- the full polish
def test_full_block_rates_and_derivatives_in_the_schedule():
    """With the schedule as a variable the CasADi rates still equal RateModel's, and their
    derivatives in the schedule are the link rates / N (the rates are linear in it), checked
    against finite differences."""
    sc, prob = _problem(("q", "p", "a"))
    model = IpoptModel(prob)
    x = prob.pack(eta=0.3)
    np.testing.assert_allclose(model_rates(model, prob, x), prob.rates(x), rtol=1e-12, atol=1e-14)
    lo = prob.nq + prob.np_
    fd = _fd(lambda zz: model_rates(model, prob, model.d * zz), x / model.d)[:, lo:lo + prob.na]
    link = uavcvx.channel.rates(sc, prob.iu.q_out(prob.q0), prob.p0 * sc.p_max)  # (M, K, N)
    want = np.zeros((sc.n_users, prob.na))
    m, k, n = link.shape
    for kk in range(k):
        sel = np.zeros((m, k, n))
        sel[:, kk] = link[:, kk] / n
        want[kk] = sel.ravel()
    np.testing.assert_allclose(fd, want, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="IPOPT only"):
        prob.solve()


def test_kkt_residual_at_the_full_block_solution():
    """Stationarity of the full NLP's Lagrangian at IPOPT's answer (finite-difference
    gradients), and a schedule within its limits that the LP cannot improve on."""
    sc = uavcvx.Scenario.random(4, 1, 10.0, side=800.0, rng=3)
    sol = uavcvx.solve(sc, "nonconvex", max_iter=3, full_polish=False)
    prob = NonconvexProblem(sc, "min", sol.schedule, sol.trajectory, sol.power, ("q", "a"))
    model = IpoptModel(prob)
    info = model.solve(prob, radius=None)
    assert info["raw_status"] == "Solve_Succeeded"
    z, par = info["z"], model.parameters(prob)
    gf = _fd(lambda zz: float(model.f_fn(zz, par)), z)
    jg = _fd(lambda zz: np.asarray(model.g_fn(zz, par)).ravel(), z)
    res = gf + jg.T @ info["lam_g"] + info["lam_x"]
    assert np.max(np.abs(res)) <= 1e-5 * max(1.0, np.max(np.abs(gf)) + np.max(np.abs(info["lam_g"])))
    x = info["x"]
    a = clean_schedule(prob.unpack_schedule(x))
    q = prob.iu.q_out(prob.unpack(x)[0])
    q[:, -1] = q[:, 0]
    new = uavcvx.channel.user_rates(sc, q, sol.power, a).min()
    assert new >= sol.objective - 1e-9
    from uavcvx.blocks.scheduling import optimize_schedule

    a_lp, _ = optimize_schedule(sc, q, sol.power)
    assert uavcvx.channel.user_rates(sc, q, sol.power, a_lp).min() <= new * (1 + 1e-5)


def test_full_polish_leaves_a_point_where_bcd_stops():
    """One UAV, a layout where nonconvex BCD stops at a point optimal in each block but not for
    the whole problem: the full polish goes on by more than 1 %, feasibly, and the polished run
    is the unpolished one plus its polish rounds; with a larger ``bcd_tol`` the BCD part is
    the unpolished run at that tolerance, and no longer."""
    sc = uavcvx.Scenario.random(6, 1, 60.0, side=2000.0, rng=0)
    plain = uavcvx.solve(sc, "nonconvex", max_iter=60, full_polish=False)
    full = uavcvx.solve(sc, "nonconvex", max_iter=60)
    assert full.options["full_polish"] is True and plain.options["full_polish"] is False
    assert full.options["bcd_tol"] == 1e-4 == plain.options["bcd_tol"]
    bcd = [h["objective"] for h in full.history if h.get("phase") != "polish"]
    assert bcd == [h["objective"] for h in plain.history]
    loose = uavcvx.solve(sc, "nonconvex", max_iter=60, full_polish=False, bcd_tol=1e-3)
    early = uavcvx.solve(sc, "nonconvex", max_iter=60, bcd_tol=1e-3)
    assert [h["objective"] for h in early.history if h.get("phase") != "polish"] == \
        [h["objective"] for h in loose.history]
    assert loose.iterations <= plain.iterations and uavcvx.check(sc, early).ok
    pol = [h for h in full.history if h.get("phase") == "polish"]
    assert pol and pol[0]["accepted"]["joint"] and pol[0]["blocks"]["joint"]["block"] == "full"
    assert [t["block"] for t in pol[0]["blocks"]["joint"]["attempts"]] == ["full"]
    assert full.objective > 1.01 * plain.objective
    assert uavcvx.check(sc, full).ok


def test_full_polish_runs_past_the_block_iteration_cap(monkeypatch):
    """The full NLP keeps its own cap ([ipopt_full]) over [ipopt]'s: with [ipopt]'s cap lowered
    to 60 iterations, the full NLP from sca's end point on this layout still runs past it
    (325 IPOPT iterations on one machine, 165 on another with the same code) and ends solved,
    higher than when [ipopt_full] stops it at 60 too; the other blocks keep [ipopt]'s cap."""
    from uavcvx import profiles
    from uavcvx.blocks import nonconvex

    sc = uavcvx.Scenario.random(6, 2, 20.0, side=2000.0, rng=1)

    def first_full(sol):
        pol = [h for h in sol.history if h.get("phase") == "polish"]
        return pol[0]["blocks"]["joint"]["attempts"][0]

    assert profiles.profile("ipopt_full")["max_iter"] > profiles.profile("ipopt")["max_iter"]
    cap = 60
    monkeypatch.setitem(profiles._load()["ipopt"], "max_iter", cap)
    assert profiles.profile("ipopt")["max_iter"] == cap < profiles.profile("ipopt_full")["max_iter"]
    blk = nonconvex.NonconvexFullBlock(sc, "min")
    assert blk.ipopt_profile == "ipopt_full" and nonconvex.NonconvexJointBlock.ipopt_profile is None
    sol = uavcvx.solve(sc, "hybrid", init="circle", max_iter=40, polish_rounds=1)
    att = first_full(sol)
    assert att["block"] == "full" and att["status"] == "optimal" and att["iterations"] > cap
    assert uavcvx.check(sc, sol).ok
    monkeypatch.setitem(profiles._load(), "ipopt_full", {"max_iter": cap})
    short = uavcvx.solve(sc, "hybrid", init="circle", max_iter=40, polish_rounds=1)
    assert first_full(short)["status"] == "iteration_limit" and first_full(short)["iterations"] == cap
    assert sol.objective > short.objective


@pytest.mark.parametrize("bad", [-1e-3, float("nan"), float("inf"), "1e-3", True])
def test_bcd_tol_is_validated(bad):
    sc = uavcvx.Scenario.random(3, 1, 4.0, side=500.0, rng=0)
    with pytest.raises(uavcvx.OptionsError, match="bcd_tol"):
        uavcvx.solve(sc, "nonconvex", bcd_tol=bad)


def test_bcd_tol_defaults_to_tol():
    sc = uavcvx.Scenario.random(3, 2, 6.0, side=800.0, rng=1)
    sca = uavcvx.solve(sc, "sca", init="kmeans", max_iter=2, tol=3e-4)
    off = uavcvx.solve(sc, "nonconvex", max_iter=2, tol=3e-4, full_polish=False)
    given = uavcvx.solve(sc, "nonconvex", max_iter=2, tol=3e-4, bcd_tol=5e-3)
    full = uavcvx.solve(sc, "nonconvex", max_iter=2, tol=3e-4, polish_rounds=1)
    hybrid = uavcvx.solve(sc, "hybrid", init="kmeans", max_iter=2, tol=3e-4, polish_rounds=1)
    assert full.options["full_polish"] is True and full.options["bcd_tol"] == 3e-4
    assert hybrid.options["full_polish"] is True and hybrid.options["bcd_tol"] == 3e-4
    assert sca.options["bcd_tol"] == 3e-4 and off.options["bcd_tol"] == 3e-4
    assert given.options["bcd_tol"] == 5e-3


@pytest.mark.parametrize("method", ["nonconvex", "hybrid"])
@pytest.mark.parametrize("objective", ["min", "mean", "pf", "weighted-min"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_full_polish_monotone_feasible_and_never_below_the_bcd(method, objective, m):
    sc = uavcvx.Scenario.random(5, m, 8.0, side=1000.0, rng=40 + m, weights=np.arange(1.0, 6.0))
    sol = uavcvx.solve(sc, method, objective, max_iter=3, full_polish=True)
    obj = [r["objective"] for r in sol.history]
    assert all(b >= a - 1e-12 * max(1.0, abs(a)) for a, b in zip(obj, obj[1:])), obj
    last_bcd = [h for h in sol.history if h.get("phase") != "polish"][-1]["objective"]
    assert sol.objective >= last_bcd
    assert uavcvx.check(sc, sol).ok


def test_full_polish_default_rule_and_validation(monkeypatch):
    from uavcvx.blocks import nonconvex

    sc = uavcvx.Scenario.random(4, 2, 6.0, side=800.0, rng=2)
    assert uavcvx.solve(sc, "nonconvex", max_iter=1).options["full_polish"] is True
    assert uavcvx.solve(sc, "nonconvex", max_iter=1, nlp_solver="trust-constr").options["full_polish"] is False
    assert uavcvx.solve(sc, "sca", max_iter=1, init="circle").options["full_polish"] is False
    # pf (posed with lifted rates, its Hessian sparse) by the same rule
    assert uavcvx.solve(sc, "hybrid", "pf", max_iter=1).options["full_polish"] is True
    monkeypatch.setattr(nonconvex, "FULL_MAX_LINKS", 10)  # above the size: off by default
    for objective in ("min", "pf"):
        sol = uavcvx.solve(sc, "nonconvex", objective, max_iter=1)
        assert sol.options["full_polish"] is False
        assert not any(h.get("phase") == "polish" for h in sol.history)
    pf = uavcvx.solve(sc, "hybrid", "pf", max_iter=1)  # the joint polish, no full block
    assert pf.options["full_polish"] is False
    assert any(h.get("phase") == "polish" for h in pf.history)
    assert all(b.get("block") != "full" for h in pf.history if h.get("phase") == "polish"
               for b in h["blocks"].get("joint", {}).get("attempts", []))
    assert uavcvx.solve(sc, "nonconvex", "pf", max_iter=1, full_polish=True).options["full_polish"] is True
    with pytest.raises(OptionsError, match="full_polish"):
        uavcvx.solve(sc, "nonconvex", full_polish="yes")
    blk = nonconvex.NonconvexFullBlock(sc, "min")
    with pytest.raises(OptionsError, match="NLP solver"):
        blk.solve(np.zeros((2, sc.n_slots, 2)), np.ones((2, sc.n_slots)), np.zeros((2, 4, sc.n_slots)),
                  backend="trust-constr")


def test_a_rejected_full_step_falls_back_to_the_joint_block(monkeypatch):
    """A full polish step that fails is recorded, and the round's step comes from the joint
    trajectory-power block (IPOPT) instead; the result stays feasible and not below the BCD."""
    from uavcvx.blocks import nonconvex

    def fail(self, *a, **k):
        raise RuntimeError("injected full-block failure")

    monkeypatch.setattr(nonconvex.NonconvexFullBlock, "_run_ipopt", fail)
    sc = uavcvx.Scenario.random(4, 2, 8.0, side=800.0, rng=7)
    sol = uavcvx.solve(sc, "hybrid", init="circle", max_iter=3)
    pol = [h for h in sol.history if h.get("phase") == "polish"]
    assert pol
    tried = pol[0]["blocks"]["joint"]["attempts"]
    # the full model fails both ways (the full step, the same model with the schedule fixed),
    # and the joint block's own model takes the step
    assert [t["block"] for t in tried] == ["full", "joint", "joint"]
    assert [t["status"] for t in tried[:2]] == ["error", "error"]
    assert tried[1]["extras"].get("model") == "full" and "model" not in tried[2]["extras"]
    assert any("injected" in f["error"] for f in pol[0]["faults"])
    assert pol[0]["accepted"]["joint"] and pol[0]["blocks"]["joint"]["block"] == "joint"
    last_bcd = [h for h in sol.history if h.get("phase") != "polish"][-1]["objective"]
    assert sol.objective > last_bcd and uavcvx.check(sc, sol).ok


@pytest.mark.parametrize("power", [True, False])
def test_the_full_model_with_the_schedule_fixed_solves_the_joint_program(power):
    """The full block's model with the schedule held (the polish's first fallback) solves the
    joint trajectory-power program (the trajectory program without power variables): the same
    optimum as the joint (trajectory) block's own model, and the schedule unchanged."""
    from uavcvx.blocks import nonconvex

    sc = uavcvx.Scenario.random(5, 2, 10.0, side=1000.0, rng=3)
    sol = uavcvx.solve(sc, "sca", init="kmeans", max_iter=3)
    q, p, a = sol.trajectory, sol.power, sol.schedule
    view = nonconvex.NonconvexFullBlock(sc, "min", power=power).schedule_fixed()
    own = (nonconvex.NonconvexJointBlock if power else nonconvex.NonconvexTrajectoryBlock)(sc, "min")
    (qv, pv, av), rv = view.solve(q, p, a)
    value, ro = own.solve(q, p, a)
    qo, po = value if power else (value, p)
    assert rv.block == ro.block == ("joint" if power else "trajectory") and rv.extras["model"] == "full"
    assert rv.status == ro.status == "optimal"
    assert np.array_equal(av, a)
    if not power:
        assert np.array_equal(pv, p)
    assert rv.objective == pytest.approx(ro.objective, rel=1e-6)
    assert rv.objective > sol.objective
    assert uavcvx.check(sc, trajectory=qv, power=pv, schedule=av).ok


def test_the_joint_block_is_tried_only_after_the_full_model_fails():
    """In a polish round the joint block's own model (the last member of the chain) runs only
    when the full model's attempts gave no usable point, never after a step that was feasible
    and merely no better (the same program would be solved again)."""
    seen = 0
    for rng in range(4):
        sc = uavcvx.Scenario.random(6, 2, 30.0, side=2000.0, rng=rng)
        sol = uavcvx.solve(sc, "nonconvex", max_iter=30)
        for h in sol.history:
            if h.get("phase") != "polish":
                continue
            tried = h["blocks"]["joint"]["attempts"]
            views = [i for i, t in enumerate(tried) if t["extras"].get("model") == "full"]
            seen += bool(views)
            for i in views:
                infeasible = any(f["error"].startswith("infeasible by check") for f in h["faults"])
                if tried[i]["found"] and i + 1 < len(tried) and not infeasible:
                    pytest.fail(f"joint block tried after a usable view step: {tried}")
    assert seen > 0  # the fallback was exercised
