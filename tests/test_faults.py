"""Fault injection: backends patched to raise, return NaN, return an inaccurate worse point, or
hit their time limit. The solve must still return a feasible, non-worse solution, and the
history must show the fault.

The CVXPY patches act on the CVXPY models (``trajectory_model="cvxpy"``); the directly
assembled Clarabel programs (the default) are broken by patching Clarabel itself."""
import cvxpy as cp
import numpy as np
import pytest

import uavcvx
from uavcvx import gateway

_real_solve = cp.Problem.solve


def _scenario():
    return uavcvx.Scenario.random(4, 2, 10.0, side=1000.0, rng=5)


def _patch_cvxpy(monkeypatch, solvers, mode, counter=None):
    """Make cvxpy solves with a solver in ``solvers`` misbehave in the given ``mode``."""
    def fake(self, *args, **kwargs):
        if kwargs.get("solver") not in solvers:
            return _real_solve(self, *args, **kwargs)
        if counter is not None:
            counter.append(kwargs.get("solver"))
        if mode == "raise":
            raise RuntimeError("injected backend crash")
        if mode == "solver_error":
            raise cp.error.SolverError("injected solver error")
        if mode == "time_limit":
            self._status = cp.USER_LIMIT
            for v in self.variables():
                v.value = None
            return None
        out = _real_solve(self, *args, **kwargs)
        if mode == "nan":
            for v in self.variables():  # past cvxpy's setter, as a solver's own output would be
                v._value = np.full(v.shape, np.nan)
        elif mode == "worse":
            rng = np.random.default_rng(0)
            for v in self.variables():
                if v.value is not None:
                    v.value = v.value + 0.3 * rng.standard_normal(v.shape)
            self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", fake)


def _assert_safe(sc, sol, needle=None):
    assert uavcvx.check(sc, sol).ok
    objs = [h["objective"] for h in sol.history]
    assert all(b >= a - 1e-9 * abs(a) for a, b in zip(objs, objs[1:])), objs
    assert sol.objective >= sol.initial_objective - 1e-12
    faults = sol.faults()
    assert faults, "the fault must be recorded in the history"
    if needle is not None:
        assert any(needle in (f.get("error", "") + f.get("status", "")) for f in faults), faults
    return faults


@pytest.mark.parametrize("mode,needle", [("raise", "injected backend crash"),
                                         ("solver_error", "injected solver error"),
                                         ("nan", "non-finite"), ("time_limit", "time_limit"),
                                         ("worse", "inaccurate")])
def test_clarabel_faults_fall_back_to_scs(monkeypatch, mode, needle):
    sc = _scenario()
    calls = []
    _patch_cvxpy(monkeypatch, {"CLARABEL"}, mode, calls)
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, trajectory_model="cvxpy")
    faults = _assert_safe(sc, sol, needle)
    assert calls, "the patched backend was called"
    # each failing Clarabel step was retried (smaller region, relaxed tolerances) before SCS
    first = sol.history[1]["blocks"]["trajectory"]["attempts"]
    assert [a["backend"] for a in first][:3] == ["clarabel"] * 3
    assert "options" in first[2]  # the relaxed-tolerance attempt
    if mode != "worse":
        assert first[-1]["backend"] == "scs"
        assert any(f["action"] == "retry" for f in faults)


def test_every_backend_failing_keeps_the_initial_point(monkeypatch):
    sc = _scenario()
    _patch_cvxpy(monkeypatch, {"CLARABEL", "SCS"}, "raise")
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, trajectory_model="cvxpy")
    faults = _assert_safe(sc, sol, "injected")
    assert any(f["action"] == "kept previous" for f in faults)
    assert sol.objective == pytest.approx(sol.initial_objective, rel=1e-12)


@pytest.mark.parametrize("mode", ["raise", "time_limit"])
def test_schedule_solver_failure_falls_back(monkeypatch, mode):
    """The directly posed HiGHS LP fails: the schedule comes from Clarabel (CVXPY) instead; a
    HiGHS time limit keeps the previous schedule (no time is left for another solver)."""
    import highspy

    real = highspy.Highs.run

    def fake(self):
        if mode == "raise":
            raise RuntimeError("injected highs crash")
        self.setOptionValue("time_limit", 1e-9)
        return real(self)

    monkeypatch.setattr(highspy.Highs, "run", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", max_iter=2)
    faults = _assert_safe(sc, sol, "injected" if mode == "raise" else "time_limit")
    assert any(f["block"] == "schedule" for f in faults)
    sched = [h["blocks"]["schedule"] for h in sol.history[1:]]
    if mode == "raise":
        assert all(s["fallback"]["backend"] == "clarabel" for s in sched)
    else:
        assert all("fallback" not in s for s in sched)
        # no exact schedule at the start: the greedy one serves every user instead of nobody
        start = sol.history[0]["faults"]
        assert any(f["backend"] == "greedy" for f in start) and sol.initial_objective > 0


def test_schedule_solver_failure_through_cvxpy_falls_back(monkeypatch):
    sc = _scenario()
    _patch_cvxpy(monkeypatch, {"HIGHS"}, "raise")
    from uavcvx.blocks.scheduling import ScheduleBlock

    blk = ScheduleBlock(sc, "min", "highs-cvxpy")
    q = uavcvx.init.initial_trajectory(sc, "circle", np.random.default_rng(0))
    a, res = blk.solve(q, np.full((sc.n_uavs, sc.n_slots), sc.p_max))
    assert a is None and res.status == "error" and "injected" in res.extras["error"]


def test_all_schedule_solvers_failing_still_feasible(monkeypatch):
    import highspy

    def crash(self):
        raise RuntimeError("injected highs crash")

    monkeypatch.setattr(highspy.Highs, "run", crash)
    sc = _scenario()
    _patch_cvxpy(monkeypatch, {"HIGHS", "CLARABEL", "SCS"}, "raise")
    sol = uavcvx.solve(sc, "static", max_iter=2)
    assert uavcvx.check(sc, sol).ok
    assert sol.faults()


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_osqp_faults_fall_back_to_clarabel(monkeypatch, mode):
    import osqp

    real = osqp.OSQP.solve

    def fake(self, *a, **k):
        if mode == "raise":
            raise RuntimeError("injected osqp crash")
        res = real(self, *a, **k)
        res.x[:] = np.nan
        return res

    monkeypatch.setattr(osqp.OSQP, "solve", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", backend="osqp", max_iter=2)
    _assert_safe(sc, sol, "injected osqp crash" if mode == "raise" else "non-finite")
    used = {a["backend"] for h in sol.history[1:] for a in h["blocks"]["trajectory"]["attempts"]}
    assert used == {"osqp", "clarabel"}


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_trust_constr_faults(monkeypatch, mode):
    from uavcvx.blocks import nonconvex

    real = nonconvex.minimize

    def fake(*a, **k):
        if mode == "raise":
            raise np.linalg.LinAlgError("injected trust-constr failure")
        res = real(*a, **dict(k, options=dict(k["options"], maxiter=3)))
        res.x = np.full_like(res.x, np.nan)
        return res

    monkeypatch.setattr(nonconvex, "minimize", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "nonconvex", max_iter=2, nlp_solver="trust-constr")
    _assert_safe(sc, sol, "injected" if mode == "raise" else "non-finite")
    # the hybrid polish fails the same way and keeps the SCA result
    ref = uavcvx.solve(sc, "sca", max_iter=2)
    hyb = uavcvx.solve(sc, "hybrid", max_iter=2, nlp_solver="trust-constr")
    assert uavcvx.check(sc, hyb).ok and hyb.objective >= ref.objective - 1e-12
    assert any(f["block"] == "joint" for f in hyb.faults())


def test_real_time_limit(monkeypatch):
    """A genuinely tiny Clarabel time limit (not a patch of the result)."""
    real = gateway.profile

    def tiny(name):
        d = real(name)
        if name == "clarabel":
            d["time_limit"] = 1e-7
        return d

    from uavcvx.blocks import cone

    monkeypatch.setattr(gateway, "profile", tiny)
    monkeypatch.setattr(cone, "profile", tiny)
    sc = _scenario()
    for model in ("direct", "cvxpy"):
        sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, trajectory_model=model)
        _assert_safe(sc, sol, "time_limit")


@pytest.mark.parametrize("mode", ["raise", "numerical"])
def test_direct_clarabel_failure_falls_back_to_cvxpy_then_scs(monkeypatch, mode):
    """Clarabel itself broken: the direct programs fail, then the CVXPY models (also Clarabel),
    then SCS takes the step; every failure is in the history. ([23]'s trajectory step: the
    joint step has no CVXPY model; its failures go to [23]'s step on SCS, tests/test_joint.py.)"""
    import clarabel

    real = clarabel.DefaultSolver

    class Broken:
        def __init__(self, *a, **k):
            self._inner = real(*a, **k)

        def solve(self):
            if mode == "raise":
                raise RuntimeError("injected clarabel crash")
            sol = self._inner.solve()
            return type("S", (), {"status": "NumericalError", "x": sol.x, "r_prim": sol.r_prim,
                                  "iterations": sol.iterations})()

    monkeypatch.setattr(clarabel, "DefaultSolver", Broken)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, joint_step=False)
    assert uavcvx.check(sc, sol).ok and sol.objective >= sol.initial_objective - 1e-12
    first = sol.history[1]["blocks"]["trajectory"]["attempts"]
    assert first[0]["backend"] == "clarabel" and first[0]["extras"]["direct_status"] == "error"
    assert first[-1]["backend"] == "scs"
    used = {a["backend"] for h in sol.history[1:] for b in ("trajectory", "power")
            for a in h["blocks"][b]["attempts"] if a["status"] in ("optimal", "inaccurate")}
    assert used == {"scs"}


def test_inaccurate_but_better_step_is_accepted_and_recorded(monkeypatch):
    """An 'inaccurate' status with a genuinely good point: accepted after the objective check."""
    def fake(self, *args, **kwargs):
        out = _real_solve(self, *args, **kwargs)
        if kwargs.get("solver") == "CLARABEL":
            self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, trajectory_model="cvxpy")
    faults = _assert_safe(sc, sol)
    assert any(f["action"].startswith("accepted") for f in faults)
    assert sol.objective > sol.initial_objective


def test_scs_reporting_the_users_interrupt_stops_the_solve(monkeypatch):
    """SCS catches SIGINT itself while it runs and reports it as its status -5 (CVXPY would make
    that a generic solver error): it is the user's interrupt, not a fault to retry."""
    from cvxpy.reductions.solvers.solving_chain import SolvingChain

    real = SolvingChain.solve_via_data

    def fake(self, problem, data, *a, **k):
        if self.solver.name() == "SCS":
            return {"info": {"status_val": -5, "status": "interrupted"}}
        return real(self, problem, data, *a, **k)

    monkeypatch.setattr(SolvingChain, "solve_via_data", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", init="circle", backend="scs", max_iter=5)
    assert sol.status == "interrupted" and sol.iterations == 1
    first = sol.history[1]["blocks"]["trajectory"]["attempts"]
    assert [a["status"] for a in first] == ["interrupted"]  # no retries after the interrupt
    assert uavcvx.check(sc, sol).ok and sol.objective >= sol.initial_objective
    # the next solve starts afresh
    monkeypatch.setattr(SolvingChain, "solve_via_data", real)
    assert uavcvx.solve(sc, "sca", init="circle", backend="scs", max_iter=1).status == "max_iter"


def test_trajectory_out_of_time_tries_nothing_more(monkeypatch):
    """Under a time limit, a trajectory program that hits it (here: not started, as when its
    predicted setup outlasts what is left) ends the retry ladder: neither a smaller region (no
    smaller a program) nor the CVXPY fallback, whose canonicalisation no limit covers."""
    from uavcvx.blocks import trajectory_direct
    from uavcvx.status import Status

    sc = _scenario()
    calls = []

    def out_of_time(prog, options=None, info=None):
        calls.append(options)
        if info is not None:
            info["raw_status"] = "NotStarted"
        return None, Status.TIME_LIMIT, 0

    monkeypatch.setattr(trajectory_direct, "solve_program", out_of_time)
    sol = uavcvx.solve(sc, "sca", init="circle", max_iter=2, time_limit=60.0)
    faults = _assert_safe(sc, sol, "time_limit")
    for h in sol.history[1:]:
        attempts = h["blocks"]["trajectory"]["attempts"]
        assert [a["backend"] for a in attempts] == ["clarabel"], attempts
    assert len(calls) == sol.iterations >= 1 and all("time_limit" in (o or {}) for o in calls)
    assert any(f["action"] == "kept previous (time limit)" for f in faults)


@pytest.mark.parametrize("own", ["lower", "failed", "lower on scs"])
def test_the_fallback_backend_is_for_failures_not_for_a_block_at_its_optimum(monkeypatch, own):
    """SCA power block: when Clarabel gives a feasible point at every radius of the retry ladder,
    each lower than the current one ("AlmostSolved" near the optimum), the same convex program
    is not handed to SCS (it cannot do better than a working Clarabel but by accuracy); when
    Clarabel fails (no point), SCS is still tried; and from SCS (``backend="scs"``), lower at
    every radius, Clarabel is still tried."""
    from uavcvx.blocks import SCAPowerBlock
    from uavcvx.blocks.base import BlockResult
    from uavcvx.status import Status

    real = SCAPowerBlock.solve
    calls = []

    mine = "scs" if own == "lower on scs" else "clarabel"
    other = "clarabel" if mine == "scs" else "scs"

    def fake(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        calls.append(backend)
        if backend != mine:
            return real(self, trajectory, power, schedule, radius, backend, options)
        if own == "failed":
            return None, BlockResult("power", backend, Status.ERROR, False)
        # a feasible point, lower than the expansion point (all powers scaled down)
        return 0.8 * power, BlockResult("power", backend, Status.INACCURATE, True, objective=0.0)

    monkeypatch.setattr(SCAPowerBlock, "solve", fake)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", init="circle", backend=mine, max_iter=2, power_steps=1)
    assert uavcvx.check(sc, sol).ok and sol.objective >= sol.initial_objective
    recs = [h["blocks"]["power"] for h in sol.history[1:]]
    assert recs
    backends = [[a["backend"] for a in r["attempts"]] for r in recs]
    if own == "lower":
        assert not any(r.get("accepted") for r in recs)
        assert all(b == [mine] * 3 for b in backends), backends
        assert all(r["fallback_skipped"] for r in recs) and other not in calls
        assert all(a["rejected"] == "objective decreased" for r in recs for a in r["attempts"])
        power = [f["action"] for h in sol.history[1:] for f in h["faults"] if f["block"] == "power"]
        assert power == ["retry", "retry", "kept previous"] * len(recs), power
    else:
        assert all(b == [mine] * 3 + [other] for b in backends), backends
        assert not any("fallback_skipped" in r for r in recs) and other in calls


def test_scs_at_its_own_time_limit_goes_straight_to_the_fallback(monkeypatch):
    """SCS that stops at its own ``time_limit_secs`` reports it (``own_time_limit``), and the
    trajectory block's retry ladder then skips its smaller regions (no smaller a program: each
    would stop at the same limit) for the fallback backend, Clarabel; the solve stays safe."""
    from uavcvx.blocks import SCATrajectoryBlock
    from uavcvx.blocks.base import BlockResult
    from uavcvx.status import Status

    real = SCATrajectoryBlock.solve

    def capped(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        if backend != "scs":
            return real(self, trajectory, power, schedule, radius, backend, options)
        # SCS's point at its time limit: feasible but lower than the expansion point
        worse = trajectory + np.where(np.arange(trajectory.shape[1]) % 2, 1.0, -1.0)[None, :, None]
        return worse, BlockResult("trajectory", "scs", Status.INACCURATE, True, objective=0.0,
                                  extras={"raw_status": "optimal_inaccurate", "own_time_limit": True})

    monkeypatch.setattr(SCATrajectoryBlock, "solve", capped)
    sc = _scenario()
    sol = uavcvx.solve(sc, "sca", init="circle", backend="scs", max_iter=2, joint_step=False)
    assert uavcvx.check(sc, sol).ok and sol.objective >= sol.initial_objective
    recs = [h["blocks"]["trajectory"] for h in sol.history[1:]]
    assert recs
    for r in recs:
        assert [a["backend"] for a in r["attempts"]] == ["scs", "clarabel"], r["attempts"]
        assert r["own_time_limit"] is True


def test_scs_reports_its_own_time_limit():
    """The gateway reads SCS's own status text: a solve cut by ``time_limit_secs`` says so."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(400, 600))
    x = cp.Variable(600)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(a @ x - 1) + cp.norm1(x)))
    att = gateway.solve_cvxpy(prob, "scs", time_limit_secs=1e-3, eps_abs=1e-12, eps_rel=1e-12)
    assert att.own_time_limit is True and att.extras()["own_time_limit"] is True
    ok = gateway.solve_cvxpy(cp.Problem(cp.Minimize(cp.sum_squares(x[:3] - 1))), "scs")
    assert ok.own_time_limit is False and "own_time_limit" not in ok.extras()
