import subprocess
import sys

import numpy as np
import pytest

import uavcvx
from uavcvx import channel
from uavcvx.blocks import power_lower_bound, trajectory_lower_bound
from uavcvx.init import initial_trajectory

from .conftest import assert_follows_then_switches, small


def _monotone(history, rel=1e-9):
    obj = [r["objective"] for r in history]
    return all(b >= a - rel * abs(a) for a, b in zip(obj, obj[1:]))


@pytest.mark.parametrize("objective", ["min", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_sca_with_soc_bound_monotone_and_feasible(objective, m):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, "sca", objective, init="kmeans", max_iter=6, trajectory_bound="soc")
    assert sol.options["trajectory_bound"] == "soc"
    assert _monotone(sol.history) and uavcvx.check(sc, sol).ok
    assert sol.objective > sol.initial_objective
    with pytest.raises(uavcvx.OptionsError, match="trajectory_bound"):
        uavcvx.solve(sc, "sca", objective, max_iter=1, trajectory_bound="log")


@pytest.mark.parametrize("objective", ["min", "pf"])
@pytest.mark.parametrize("m", [2, 3])
def test_staged_bound_follows_soc_then_steps_with_exp(objective, m, tmp_path):
    """trajectory_bound="soc-exp": the soc run's path up to the iteration where its stopping
    rule fires, the switch recorded there, exp steps after it; monotone, feasible, never below
    the soc run's answer."""
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    kw = dict(init="kmeans", max_iter=40, tol=1e-3, window=2)
    soc = uavcvx.solve(sc, "sca", objective, trajectory_bound="soc", **kw)
    staged = uavcvx.solve(sc, "sca", objective, trajectory_bound="soc-exp", **kw)
    stop = assert_follows_then_switches(soc, staged, "exp")
    bounds = [h["blocks"]["trajectory"]["attempts"][0]["extras"]["bound"] for h in staged.history[1:]]
    assert bounds == ["soc"] * stop + ["exp"] * (staged.iterations - stop)
    assert staged.options["trajectory_bound"] == "soc-exp"
    assert _monotone(staged.history) and uavcvx.check(sc, staged).ok
    assert staged.objective >= soc.objective * (1 - 1e-9)
    staged.save(tmp_path / "s.json")
    again = uavcvx.Solution.load(tmp_path / "s.json")
    assert [h.get("bound_switch") for h in again.history] == [h.get("bound_switch") for h in staged.history]


def test_staged_bound_fallback_steps_at_the_blocks_stage(monkeypatch):
    """After the switch to exp, a step that Clarabel fails is taken by the fallback backend (SCS)
    with the exp bound too, not from the first stage of a fresh staged block."""
    from uavcvx.blocks import SCATrajectoryBlock
    from uavcvx.blocks.base import BlockResult
    from uavcvx.status import Status

    real = SCATrajectoryBlock.solve

    def broken_after_switch(self, trajectory, power, schedule, radius, backend="clarabel", options=None):
        if backend == "clarabel" and self.bound == "exp":
            return None, BlockResult(self.block, backend, Status.ERROR, False, extras={"bound": self.bound})
        return real(self, trajectory, power, schedule, radius, backend, options)

    monkeypatch.setattr(SCATrajectoryBlock, "solve", broken_after_switch)
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=2)
    sol = uavcvx.solve(sc, "sca", init="kmeans", max_iter=40, tol=1e-3, window=2, trajectory_bound="soc-exp")
    stop = next(h["iteration"] for h in sol.history if h.get("bound_switch"))
    after = [h["blocks"]["trajectory"] for h in sol.history[stop + 1:]]
    assert after and all(t["attempts"][-1]["backend"] == "scs" for t in after)
    assert all(att["extras"]["bound"] == "exp" for t in after for att in t["attempts"])
    assert _monotone(sol.history) and uavcvx.check(sc, sol).ok


def test_staged_bound_is_not_a_step_bound():
    """A single SCA step takes "exp" or "soc" only; the block walks a staged bound's stages."""
    from uavcvx.blocks import SCATrajectoryBlock
    from uavcvx.blocks.trajectory_model import bound_stages, check_bound

    assert bound_stages("soc-exp") == ("soc", "exp") and bound_stages("exp") == ("exp",)
    with pytest.raises(uavcvx.OptionsError, match="trajectory_bound"):
        check_bound("soc-exp", staged=False)
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=2)
    blk = SCATrajectoryBlock(sc, bound="soc-exp")
    assert blk.bound == "soc" and blk.tighten() == "exp" and blk.bound == "exp" and blk.tighten() is None
    assert SCATrajectoryBlock(sc, bound="exp").tighten() is None


@pytest.mark.parametrize("backend", ["clarabel", "osqp"])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_sca_monotone_and_feasible(backend, objective, m):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, "sca", objective, backend=backend, max_iter=6)
    assert _monotone(sol.history)
    assert sol.objective >= sol.initial_objective
    assert uavcvx.check(sc, sol).ok
    assert sol.objective == pytest.approx(sol.history[-1]["objective"])
    assert np.min(sol.user_rates) <= sc.upper_bound + 1e-9


@pytest.mark.parametrize("m", [1, 2, 3])
def test_trajectory_bound_tight_and_below(m, rng):
    """[23]'s bound ("exp") and the tangent bound ("soc"): both tight at the expansion point,
    soc <= exp <= the true rates elsewhere."""
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=3, d_min=0.0)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = rng.uniform(0.0, sc.p_max, (m, sc.n_slots))
    p[0, :3] = 0.0  # silent UAV slots must be harmless
    a = rng.uniform(0, 1, (m, 4, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(a)
    true = channel.user_rates(sc, q, p, a)
    for bound in ("exp", "soc"):
        np.testing.assert_allclose(trajectory_lower_bound(sc, q, q, p, a, bound=bound), true, rtol=1e-8, atol=1e-10)
    gaps = []
    for _ in range(20):
        q2 = q + rng.normal(scale=150.0, size=q.shape)
        lb = trajectory_lower_bound(sc, q2, q, p, a)
        lb_soc = trajectory_lower_bound(sc, q2, q, p, a, bound="soc")
        assert np.all(lb <= channel.user_rates(sc, q2, p, a) + 1e-10)
        assert np.all(lb_soc <= lb + 1e-10)
        fin = np.isfinite(lb_soc)
        gaps.append(np.max(lb[fin] - lb_soc[fin]) if fin.any() else 0.0)
    if m > 1:  # with interference the two bounds differ away from the point
        assert max(gaps) > 1e-6


@pytest.mark.parametrize("m", [2, 3])
def test_soc_bound_gradient_equals_the_rates(m, rng):
    """The soc bound has the true rates' gradient at the expansion point (central differences)."""
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=2, d_min=0.0)
    q = initial_trajectory(sc, "kmeans", rng=1)
    p = rng.uniform(0.2 * sc.p_max, sc.p_max, (m, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(rng.uniform(0, 1, (m, 4, sc.n_slots)))
    for _ in range(5):
        d = rng.normal(size=q.shape)
        h = 0.02  # [m]
        g_true = (channel.user_rates(sc, q + h * d, p, a) - channel.user_rates(sc, q - h * d, p, a)) / (2 * h)
        g_soc = (trajectory_lower_bound(sc, q + h * d, q, p, a, bound="soc")
                 - trajectory_lower_bound(sc, q - h * d, q, p, a, bound="soc")) / (2 * h)
        np.testing.assert_allclose(g_soc, g_true, rtol=1e-5, atol=1e-10)


@pytest.mark.parametrize("m", [2, 3])
def test_power_bound_tight_and_below(m, rng):
    sc = small(n_users=4, n_uavs=m, period=10.0, seed=4)
    q = initial_trajectory(sc, "circle")
    p = rng.uniform(0.0, sc.p_max, (m, sc.n_slots))
    a = uavcvx.blocks.clean_schedule(rng.uniform(0, 1, (m, 4, sc.n_slots)))
    np.testing.assert_allclose(power_lower_bound(sc, q, p, p, a), channel.user_rates(sc, q, p, a),
                               rtol=1e-8, atol=1e-10)
    for _ in range(20):
        p2 = rng.uniform(0.0, sc.p_max, p.shape)
        assert np.all(power_lower_bound(sc, q, p2, p, a) <= channel.user_rates(sc, q, p2, a) + 1e-10)


def test_cvxpy_model_value_matches_numpy_bound():
    """The solver's optimum of the lower bound equals the NumPy bound at the returned point."""
    sc = small(n_users=3, n_uavs=2, period=8.0, seed=5)
    q = initial_trajectory(sc, "circle")
    p = np.full((2, sc.n_slots), sc.p_max)
    a, _ = uavcvx.optimize_schedule(sc, q, p, "min")
    blk = uavcvx.SCATrajectoryBlock(sc, "min", model="cvxpy")
    q2, res = blk.solve(q, p, a, 100.0)
    assert res.found
    assert res.extras["model_value"] == pytest.approx(res.objective, rel=1e-5)
    assert res.objective >= channel.objective_value("min", channel.user_rates(sc, q, p, a)) - 1e-7
    assert channel.objective_value("min", channel.user_rates(sc, q2, p, a)) >= res.objective - 1e-7


@pytest.mark.parametrize("objective", ["min", "pf"])
def test_solve_with_cvxpy_models_matches_default(objective):
    """trajectory_model="cvxpy" (the reference models) follows the direct programs' iterates
    ([23]'s BCD: the joint step, on by default, has no CVXPY model).

    To 1e-3 for the first five iterations and 1 % after six: max-min optimisers are not unique,
    so the paths drift apart from the solvers' tolerance on (measured: 1e-5 after five
    iterations, 2.6e-3 after six for "min"). The path is compared with one power step per
    iteration (the default from a single start); with six the repeated power steps carry the
    solvers' differences further (pf: 2e-3 by the fifth iteration), so there only the final
    objectives are compared."""
    sc = small(n_users=3, n_uavs=2, period=8.0, seed=5)
    ref6 = uavcvx.solve(sc, "sca", objective, init="circle", max_iter=6, power_steps=6, joint_step=False)
    sol6 = uavcvx.solve(sc, "sca", objective, init="circle", max_iter=6, trajectory_model="cvxpy", power_steps=6)
    assert uavcvx.check(sc, sol6).ok and _monotone(sol6.history)
    assert sol6.objective == pytest.approx(ref6.objective, rel=1e-2)
    ref = uavcvx.solve(sc, "sca", objective, init="circle", max_iter=6, power_steps=1, joint_step=False)
    sol = uavcvx.solve(sc, "sca", objective, init="circle", max_iter=6, trajectory_model="cvxpy", power_steps=1)
    assert sol.options["trajectory_model"] == "cvxpy" and ref.options["trajectory_model"] == "direct"
    assert uavcvx.check(sc, sol).ok and _monotone(sol.history)
    for s_, direct in ((sol, False), (ref, True)):
        att = [a for r in s_.history[1:] for blk in ("trajectory", "power")
               for a in r["blocks"][blk]["attempts"] if a["backend"] == "clarabel"]
        assert len(att) >= 12
        assert all(a["extras"]["direct"] is direct for a in att)
    assert len(sol.history) == len(ref.history) == 7
    for a, b in zip(sol.history[:6], ref.history[:6]):
        assert a["objective"] == pytest.approx(b["objective"], rel=1e-3)
    assert sol.objective == pytest.approx(ref.objective, rel=1e-2)


@pytest.mark.parametrize("objective", ["min", "pf"])
@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("alt", [None, (60.0, 300.0)])
def test_soc_bound_direct_program_equals_cvxpy_model(m, objective, alt):
    """With bound="soc", the direct Clarabel program and the CVXPY model (inv_pos) have the same
    optimum, equal to the NumPy soc bound at the returned point; a step never leaves the trust region."""
    kw = {} if alt is None else {"altitude": alt}
    sc = small(n_users=5, n_uavs=m, period=15.0, seed=3, **kw)
    # the point after one iteration with one power step (with six, the CVXPY model of one of
    # these eight cases, 3-D pf with M = 2, ends "inaccurate" there; the direct program solves)
    sol = uavcvx.solve(sc, "sca", objective, init="kmeans", max_iter=1, power_steps=1)
    q = np.concatenate([sol.trajectory, sol.altitude[..., None]], -1) if alt else sol.trajectory
    p, a = sol.power.copy(), sol.schedule
    p[1, ::4] = 0.0  # a silent UAV in some slots
    q1, r1 = uavcvx.SCATrajectoryBlock(sc, objective, model="cvxpy", bound="soc").solve(q, p, a, 80.0)
    q2, r2 = uavcvx.SCATrajectoryBlock(sc, objective, bound="soc").solve(q, p, a, 80.0)
    assert r1.found and r2.found and r2.extras["direct"] and not r1.extras["direct"]
    assert r2.objective == pytest.approx(r1.objective, rel=3e-5)  # measured: 1e-5 at worst (3-D, pf, M = 3)
    assert r1.extras["model_value"] == pytest.approx(r1.objective, rel=1e-5)
    start = channel.objective_value(objective, channel.user_rates(sc, q, p, a))
    assert r2.objective >= start - 1e-7
    assert np.all(np.linalg.norm(q2 - q, axis=-1) <= 80.0 * (1 + 1e-6))


@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_direct_program_equals_cvxpy_model(m, objective):
    """The directly assembled Clarabel programs (trajectory and power) have the CVXPY models' optima."""
    sc = small(n_users=5, n_uavs=m, period=15.0, seed=3)
    q = initial_trajectory(sc, "circle")
    p = np.full((m, sc.n_slots), sc.p_max)
    if m > 1:
        p[1, ::4] = 0.0  # a silent UAV in some slots
    a, _ = uavcvx.optimize_schedule(sc, q, p, objective)
    q1, r1 = uavcvx.SCATrajectoryBlock(sc, objective, model="cvxpy").solve(q, p, a, 80.0)
    q2, r2 = uavcvx.SCATrajectoryBlock(sc, objective).solve(q, p, a, 80.0)
    assert r1.found and r2.found and r2.extras["direct"] and not r1.extras["direct"]
    assert r2.objective == pytest.approx(r1.objective, rel=1e-6)
    assert r2.objective >= channel.objective_value(objective, channel.user_rates(sc, q, p, a)) - 1e-7
    assert uavcvx.check(sc, trajectory=q2, power=p, schedule=a).ok
    assert np.all(np.linalg.norm(q2 - q, axis=-1) <= 80.0 * (1 + 1e-6))
    if m == 1:
        return
    p1, s1 = uavcvx.SCAPowerBlock(sc, objective, model="cvxpy").solve(q, p, a, 0.3)
    p2, s2 = uavcvx.SCAPowerBlock(sc, objective).solve(q, p, a, 0.3)
    assert s1.found and s2.found and s2.extras["direct"] and not s1.extras["direct"]
    assert s2.objective == pytest.approx(s1.objective, rel=1e-6)
    assert s2.objective >= channel.objective_value(objective, channel.user_rates(sc, q, p, a)) - 1e-7
    assert uavcvx.check(sc, trajectory=q, power=p2, schedule=a).ok
    assert np.all(np.abs(p2 - p) <= 0.3 * sc.p_max * (1 + 1e-6))


def test_clarabel_status_table_is_complete_and_stalled_iterates_checked():
    """Every Clarabel status is mapped; a stalled solve's iterate is used only when nearly feasible."""
    import clarabel
    import scipy.sparse as sp

    from uavcvx.blocks.cone import ConeProgram, Variables, solve_clarabel
    from uavcvx.status import CLARABEL_STATUS, OSQP_STATUS, Status

    names = {n for n in dir(clarabel.SolverStatus) if not n.startswith("_")}
    assert names == set(CLARABEL_STATUS)
    assert all(isinstance(v, Status) for v in CLARABEL_STATUS.values())
    import osqp

    # OSQP: every status of the installed version has an entry (its names, as info.status spells them)
    spelled = {s.name.removeprefix("OSQP_").lower().replace("_", " ") for s in osqp.SolverStatus}
    spelled = {x.replace("max iter reached", "maximum iterations reached").replace("non cvx", "problem non convex")
               .replace("time limit reached", "run time limit reached").replace("sigint", "interrupted")
               for x in spelled}
    assert spelled == set(OSQP_STATUS)
    # max x1 + x2 s.t. x1^2 + x2^2 <= 1 (SOC): optimum sqrt(2)
    x = Variables()
    x.add("x", 2)
    prog = ConeProgram(x)
    prog.cones("soc", [(x.zeros(1), 1.0), (x.eye("x", [0]), 0.0), (x.eye("x", [1]), 0.0)])
    prog.c[:] = -1.0
    sol, status, _, raw = solve_clarabel(prog)
    assert status == "optimal" and raw == "Solved"
    np.testing.assert_allclose(sol, [2**-0.5] * 2, atol=1e-6)
    # with x1 + x2 = 1.3 added and cut off after one iteration: "stalled", its iterate off the
    # constraints (relative residual 2.6e-2), so not used; run to the end it is solved
    prog.linear("zero", x.eye("x", [0]) + x.eye("x", [1]), -1.3)
    sol, status, iters, raw = solve_clarabel(prog, {"max_iter": 1})
    assert raw == "MaxIterations" and sol is None and status == "error"
    sol, status, iters, raw = solve_clarabel(prog)
    assert status == "optimal" and sol.sum() == pytest.approx(1.3, abs=1e-7)
    # infeasible: x1 >= 2 inside the unit disc
    prog.linear("nonneg", x.eye("x", [0]), -2.0)
    sol, status, _, _ = solve_clarabel(prog)
    assert sol is None and status == "infeasible"
    assert sp.issparse(prog.assemble()[0])


class _CapturedProgram:
    """A cone program saved as Clarabel's ``(A, b, cones)`` (``tests/data/*.npz``), with the
    interface :func:`uavcvx.blocks.cone.solve_clarabel` reads (``assemble``, ``c``, ``x.n``)."""

    def __init__(self, path):
        import json
        import types

        import scipy.sparse as sp

        z = np.load(path)
        self.a = sp.csc_matrix((z["data"], z["indices"], z["indptr"]), shape=tuple(z["shape"]))
        self.b, self.c = z["b"], z["c"]
        self.kinds = json.loads(str(z["kinds"]))  # (kind, dim, count) per block, rows in order
        self.x = types.SimpleNamespace(n=self.a.shape[1])

    def assemble(self):
        import clarabel

        make = {"zero": lambda d, c: [clarabel.ZeroConeT(c)], "nonneg": lambda d, c: [clarabel.NonnegativeConeT(c)],
                "exp": lambda d, c: [clarabel.ExponentialConeT() for _ in range(c)]}
        return self.a, self.b, [cone for kind, d, c in self.kinds for cone in make[kind](d, c)]

    def violation(self, x):
        """Largest violation of ``b - A x`` in its cones (nonnegative orthant, exponential cones)."""
        s, worst, row = self.b - self.a @ x, 0.0, 0
        for kind, dim, count in self.kinds:
            blk = s[row:row + dim * count].reshape(count, dim)
            row += dim * count
            if kind == "nonneg":
                worst = max(worst, float(-blk.min()))
            elif kind == "exp":  # (a, b, c): b exp(a / b) <= c, b > 0
                worst = max(worst, float(-blk[:, 1].min()),
                            float(np.max(blk[:, 1] * np.exp(blk[:, 0] / np.maximum(blk[:, 1], 1e-300)) - blk[:, 2])))
        return worst


def test_a_stalled_program_is_solved_again_without_equilibration():
    """A badly scaled SCA power program (pf objective, five users in a 50 m square, suburban LoS,
    a variable altitude; coefficients from 1e-9 to 3e3), captured where Clarabel stalls
    ("InsufficientProgress") with its equilibration on: the retry without it returns a feasible
    point, recorded in ``info``; a program that solves is not repeated."""
    from pathlib import Path

    import clarabel
    import scipy.sparse as sp

    from uavcvx.blocks.cone import ConeProgram, Variables, clarabel_settings, solve_clarabel

    prog = _CapturedProgram(Path(__file__).parent / "data" / "stalled_power_program.npz")
    a, b, cones = prog.assemble()
    once = clarabel.DefaultSolver(sp.csc_matrix((prog.x.n, prog.x.n)), prog.c, a, b, cones,
                                  clarabel_settings()).solve()
    assert str(once.status) == "InsufficientProgress" and once.r_prim > 1e-3  # the failure it was captured on
    info = {}
    x, status, iters, raw = solve_clarabel(prog, info=info)
    assert x is not None and status.usable and raw == "Solved"
    assert info == {"unequilibrated_after": "InsufficientProgress"} and iters > once.iterations
    assert prog.violation(x) < 1e-6
    # the optimum itself: an unequilibrated solve to it
    settings = clarabel_settings()
    settings.equilibrate_enable = False
    ref = clarabel.DefaultSolver(sp.csc_matrix((prog.x.n, prog.x.n)), prog.c, a, b, cones, settings).solve()
    assert float(prog.c @ x) == pytest.approx(ref.obj_val, rel=1e-6)
    # a program that solves at once: one solve, nothing recorded
    v = Variables()
    v.add("x", 2)
    ok = ConeProgram(v)
    ok.cones("soc", [(v.zeros(1), 1.0), (v.eye("x", [0]), 0.0), (v.eye("x", [1]), 0.0)])
    ok.c[:] = -1.0
    info = {}
    assert solve_clarabel(ok, info=info)[3] == "Solved" and info == {}


def test_cone_rows_placed_at_their_columns():
    """``Variables.eye`` and ``put`` give the rows a dense construction gives: ``eye`` one entry
    per row (a zero scale still stored), ``put`` of a sparse block its canonical form (duplicates
    summed, indices sorted, stored zeros kept) shifted to the variable's columns, of a dense
    block its nonzeros."""
    import scipy.sparse as sp

    from uavcvx.blocks.cone import Variables

    x = Variables()
    x.add("a", 3)
    x.add("b", 4)
    e = x.eye("b", [3, 0, 3], scale=np.array([2.0, 0.0, -1.0]))
    dense = np.zeros((3, 7))
    dense[0, 6], dense[2, 6] = 2.0, -1.0
    np.testing.assert_array_equal(e.toarray(), dense)
    assert e.nnz == 3 and e.has_canonical_format
    np.testing.assert_array_equal(x.eye("a").toarray(), np.hstack([np.eye(3), np.zeros((3, 4))]))
    block = sp.coo_matrix(([1.0, 2.0, 0.0, 5.0], ([1, 1, 0, 1], [2, 2, 0, 1])), shape=(2, 4)).tocsr()
    placed = x.put("b", block)
    want = np.zeros((2, 7))
    want[1, 5], want[1, 4] = 3.0, 5.0
    np.testing.assert_array_equal(placed.toarray(), want)
    assert placed.has_canonical_format and placed.nnz == 3  # the stored zero at (0, 3) stays
    np.testing.assert_array_equal(x.put("a", np.array([[0.0, 1.0, 0.0]])).toarray(), [[0, 1, 0, 0, 0, 0, 0]])
    assert x.put("a", np.array([[0.0, 1.0, 0.0]])).nnz == 1
    with pytest.raises(IndexError):
        x.eye("a", [3])


def test_clarabel_time_limit_counts_its_setup(monkeypatch):
    """A time limit covers the assembly and Clarabel's setup, not only its iterations: a setup
    that takes longer than the limit leaves the iterations (almost) nothing."""
    import time

    import clarabel

    from uavcvx.blocks.cone import ConeProgram, Variables, solve_clarabel

    x = Variables()
    x.add("x", 2)
    prog = ConeProgram(x)
    prog.cones("soc", [(x.zeros(1), 1.0), (x.eye("x", [0]), 0.0), (x.eye("x", [1]), 0.0)])
    prog.c[:] = -1.0
    real, limits = clarabel.DefaultSolver, []

    class SlowSetup:
        def __init__(self, *args):
            self._s = real(*args)
            time.sleep(0.3)

        def update(self, settings):
            limits.append(settings.time_limit)
            self._s.update(settings=settings)

        def solve(self):
            return self._s.solve()

    monkeypatch.setattr(clarabel, "DefaultSolver", SlowSetup)
    solve_clarabel(prog, {"time_limit": 0.2})
    assert limits == [pytest.approx(1e-3)]
    sol, status, iters, raw = solve_clarabel(prog, {"time_limit": 30.0})
    assert 29.0 < limits[-1] <= 30.0 - 0.3 and status == "optimal"
    # a setup predicted to outlast the limit is not started at all
    from uavcvx.blocks import cone

    monkeypatch.setitem(cone._setup, "rate", 100.0)  # 100 s per nonzero (2 here): past 30 s
    built = len(limits)
    sol, status, iters, raw = solve_clarabel(prog, {"time_limit": 30.0})
    assert sol is None and (status, iters, raw) == ("time_limit", 0, "NotStarted") and len(limits) == built


def test_one_user_hovers_above_it():
    sc = uavcvx.Scenario([[200.0, -100.0]], 1, 10.0)
    ang = 2 * np.pi * np.arange(sc.n_slots) / (sc.n_slots - 1)
    q0 = np.array([[200.0, -100.0]]) + 30.0 * np.stack([np.cos(ang), np.sin(ang)], -1)[None]
    sol = uavcvx.solve(sc, "sca", "min", init=q0, max_iter=60, tol=1e-10)
    assert sol.objective == pytest.approx(sc.hover_rate, rel=1e-4)
    assert np.max(np.linalg.norm(sol.trajectory[0] - sc.users[0], axis=1)) < 2.0


@pytest.mark.parametrize("init", ["best", None])
@pytest.mark.parametrize("seed", [0, 1])
def test_mean_single_uav_reaches_analytic_optimum(seed, init):
    """init="best" and the default (the portfolio, with its hover-above-each-user members)."""
    sc = uavcvx.Scenario.random(6, 1, 15.0, rng=seed)
    sol = uavcvx.solve(sc, "sca", "mean", init=init, max_iter=5)
    assert sol.objective == pytest.approx(1.6612, abs=1e-4)
    assert sol.objective == pytest.approx(sc.upper_bound, rel=1e-9)


def test_best_runs_every_start_within_one_time_limit():
    from uavcvx.init import INITS

    sc = uavcvx.Scenario.random(4, 2, 12.0, side=800.0, rng=3)
    full = uavcvx.solve(sc, "sca", "min", init="best", max_iter=3)
    assert [r[0] for r in full.options["best_of"]] == list(INITS)
    assert full.objective == max(r[1] for r in full.options["best_of"])
    assert uavcvx.check(sc, full).ok
    # a limit spent by the first start: no other start begins (it had applied per start)
    cut = uavcvx.solve(sc, "sca", "min", init="best", max_iter=3, time_limit=1e-3)
    assert len(cut.options["best_of"]) == 1 and cut.options["time_limit"] == 1e-3
    assert uavcvx.check(sc, cut).ok
    # a callback's stop ends the whole search, not just the start it stopped
    stopped = uavcvx.solve(sc, "sca", "min", init="best", max_iter=3, callback=lambda rec: False)
    assert [r[2] for r in stopped.options["best_of"]] == ["callback"]


def test_far_apart_groups_decouple():
    rng = np.random.default_rng(2)
    ga = rng.uniform(0, 600, (3, 2))
    gb = rng.uniform(0, 600, (3, 2)) + [50_000.0, 0.0]
    opts = dict(init="kmeans", max_iter=25)
    both = uavcvx.solve(uavcvx.Scenario(np.vstack([ga, gb]), 2, 20.0), "sca", "min", **opts)
    alone = [uavcvx.solve(uavcvx.Scenario(g, 1, 20.0), "sca", "min", **opts).objective for g in (ga, gb)]
    # interference across 50 km costs ~0.6% of rate; the joint min matches the weaker group
    assert both.objective == pytest.approx(min(alone), rel=0.02)


def test_converges_within_max_iter():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=9)
    sol = uavcvx.solve(sc, "sca", "min", max_iter=80, tol=1e-4)
    assert sol.iterations < 80
    assert sol.history[-1].get("stopped") == "converged"
    last = [r["objective"] for r in sol.history[-2:]]
    assert (last[1] - last[0]) / abs(last[0]) < 1e-4


def test_full_power_scheme_keeps_p_max():
    sc = small(n_users=4, n_uavs=2, period=10.0)
    sol = uavcvx.solve(sc, "sca", "min", power_control=False, max_iter=4)
    np.testing.assert_array_equal(sol.power, sc.p_max)


@pytest.mark.parametrize("method", ["static", "circular"])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
def test_baselines_all_objectives(method, objective, m):
    sc = small(n_users=6, n_uavs=m, period=10.0, seed=m)
    sol = uavcvx.solve(sc, method, objective, max_iter=4)
    assert uavcvx.check(sc, sol).ok
    assert _monotone(sol.history)
    if method == "static":
        assert np.allclose(sol.trajectory, sol.trajectory[:, :1])


@pytest.mark.parametrize("backend", ["clarabel", "osqp"])
def test_backend_steps_come_from_that_backend(backend):
    """The fallback must not hide a broken backend: most accepted steps are the backend's own."""
    sc = uavcvx.Scenario.random(6, 2, 30.0, rng=5)
    sol = uavcvx.solve(sc, "sca", backend=backend, max_iter=10)
    for block in ("trajectory", "power"):
        recs = [h["blocks"][block] for h in sol.history[1:] if h["blocks"][block].get("accepted")]
        own = [r for r in recs if r["accepted_backend"] == backend]
        assert recs and len(own) >= 0.8 * len(recs), (block, [r["accepted_backend"] for r in recs])
    errors = [f for f in sol.faults() if f["status"] == "error"]
    assert not errors, errors


@pytest.mark.slow
@pytest.mark.parametrize("m", [4, 5])
@pytest.mark.parametrize("objective", ["min", "mean", "pf"])
@pytest.mark.parametrize("method,backend", [("sca", "clarabel"), ("sca", "osqp"), ("nonconvex", "clarabel"),
                                            ("hybrid", "clarabel")])
def test_four_and_five_uavs(m, objective, method, backend):
    sc = uavcvx.Scenario.random(7, m, 8.0, side=2000.0, rng=m)
    sol = uavcvx.solve(sc, method, objective, backend=backend, max_iter=2, polish_rounds=1)
    assert uavcvx.check(sc, sol).ok
    assert _monotone(sol.history)
    assert sol.objective >= sol.initial_objective


def test_a_solve_without_refinement_is_repeated_with_it_only_if_off_the_constraints(monkeypatch):
    """``quick_first`` (the trajectory programs): Clarabel runs first without iterative refinement;
    a first solve that does not end "Solved" and whose point is off the constraints is repeated
    with the refinement, and its iterations are counted; one that ends feasible to ``tol_feas``
    is kept as it is."""
    import clarabel

    from uavcvx.blocks import cone
    from uavcvx.blocks.cone import ConeProgram, Variables, solve_clarabel

    def disc(chord):
        x = Variables()
        x.add("x", 2)
        prog = ConeProgram(x)
        prog.cones("soc", [(x.zeros(1), 1.0), (x.eye("x", [0]), 0.0), (x.eye("x", [1]), 0.0)])
        prog.linear("zero", x.eye("x", [0]) - 2.0 * x.eye("x", [1]), 0.0)  # x1 = 2 x2
        if chord:
            prog.linear("nonneg", -x.eye("x", [0]), 0.8)  # x1 <= 0.8
        prog.c[:] = -1.0  # max x1 + x2
        return prog

    real, built = clarabel.DefaultSolver, []

    def recording(*args):
        built.append(args[-1].iterative_refinement_enable)
        return real(*args)

    monkeypatch.setattr(clarabel, "DefaultSolver", recording)
    sol, status, iters, raw = solve_clarabel(disc(False), quick_first=True)
    assert built == [False] and raw == "Solved"  # solved without it: not repeated
    np.testing.assert_allclose(sol, np.array([2.0, 1.0]) / 5**0.5, atol=1e-6)

    def cut_short(*args):  # a first solve without the refinement stops after one iteration
        built.append(args[-1].iterative_refinement_enable)
        args[-1].max_iter = 100 if args[-1].iterative_refinement_enable else 1  # (one settings object)
        return real(*args)

    monkeypatch.setattr(clarabel, "DefaultSolver", cut_short)
    paths = []
    for chord in (False, True):
        prog = disc(chord)
        built.clear()
        a, b, cones = prog.assemble()
        first = real(sp_zero(prog), prog.c, a, b, cones, _settings(max_iter=1, refine=False)).solve()
        sol, status, iters, raw = solve_clarabel(prog, quick_first=True)
        paths.append("kept" if first.r_prim <= 1e-7 else "repeated")
        if first.r_prim <= 1e-7:  # feasible to tol_feas after one iteration: kept as it ended
            assert raw != "Solved" and built == [False] and raw == str(first.status) and iters == 1
            np.testing.assert_allclose(sol, np.asarray(first.x), rtol=0, atol=0)
        else:  # off the constraints: solved again, with the refinement, to the optimum
            assert built == [False, True] and raw == "Solved" and status == "optimal" and iters > 1
            opt = np.array([0.8, 0.4]) if chord else np.array([2.0, 1.0]) / 5**0.5
            np.testing.assert_allclose(sol, opt, atol=1e-6)
    assert paths == ["kept", "repeated"], paths  # each way taken once (the disc's first point is
    # feasible after one iteration, the chord's is not)
    # an interrupt or the time limit is not repeated; without quick_first (the default: the
    # power block, the tests above) the one solve has the refinement
    assert {"MaxTime", "CallbackTerminated", "Solved"} <= set(cone.NOT_REPEATED)
    built.clear()
    monkeypatch.setattr(clarabel, "DefaultSolver", recording)
    sol, status, iters, raw = solve_clarabel(disc(False))
    assert built == [True] and raw == "Solved"


def sp_zero(prog):
    import scipy.sparse as sp

    return sp.csc_matrix((prog.x.n, prog.x.n))


def _settings(max_iter, refine):
    import clarabel

    from uavcvx.profiles import profile

    st = clarabel.DefaultSettings()
    st.verbose = False
    for key, val in profile("clarabel").items():
        setattr(st, key, val)
    st.max_iter, st.iterative_refinement_enable = max_iter, refine
    return st


def test_the_default_path_never_imports_cvxpy():
    """CVXPY is imported where a CVXPY model is built, not with the package: ``import uavcvx``
    and a default max-min solve (start portfolio, direct cone programs, the schedule LP in
    HiGHS) leave it unimported; a pf solve (its schedule step is a CVXPY model) imports it."""
    code = ("import sys, uavcvx\n"
            "seen = ['cvxpy' in sys.modules]\n"
            "sc = uavcvx.Scenario.random(4, 2, 10.0, side=1000.0, rng=2)\n"
            "uavcvx.solve(sc, max_iter=3)\n"
            "seen.append('cvxpy' in sys.modules)\n"
            "uavcvx.solve(sc, objective='pf', max_iter=2)\n"
            "seen.append('cvxpy' in sys.modules)\n"
            "print(seen)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[False, False, True]"
