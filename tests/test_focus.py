"""Focused trajectory steps: held UAV-slots in the SCA steps (``moving=``), uavcvx.focus and
solve(focus=...)."""
import numpy as np
import pytest

import uavcvx
from uavcvx.blocks.joint import SCAJointBlock
from uavcvx.blocks.trajectory import SCATrajectoryBlock
from uavcvx.blocks.trajectory_cvxpy import formulate
from uavcvx.blocks.trajectory_model import model_data
from uavcvx.derivatives import Internal
from uavcvx.errors import OptionsError
from uavcvx.focus import focus_mask
from uavcvx.units import LENGTH_SCALE

from .conftest import small

CASES = [  # (scenario, objective): M = 2 and 3, a variable altitude, three objectives
    (lambda: small(n_users=4, n_uavs=2, period=10.0, seed=3), "min"),
    (lambda: small(n_users=5, n_uavs=3, period=12.0, seed=4), "pf"),
    (lambda: small(n_users=4, n_uavs=3, period=10.0, seed=6), "mean"),
    (lambda: uavcvx.Scenario.random(4, 2, 10.0, side=1000.0, rng=3, altitude=(60.0, 300.0)), "min"),
]


def _point(sc, objective):
    """A feasible point one would step from: two BCD iterations from K-means + GA."""
    from uavcvx.channel import with_altitude

    sol = uavcvx.solve(sc, objective=objective, init="kmeans", max_iter=2, joint_step=False)
    q = with_altitude(sc, sol.trajectory, sol.altitude) if sc.variable_altitude else sol.trajectory
    return q, sol.power, sol.schedule


def _mask(sc, seed):
    rng = np.random.default_rng(seed)
    mv = rng.random((sc.n_uavs, sc.n_slots)) < 0.4
    mv[0, 0] = True
    mv[-1, -1] = False  # a held end of a closed path, the other end moving
    return mv


@pytest.mark.parametrize("case", range(len(CASES)))
def test_held_step_is_the_step_with_the_held_positions_pinned(case):
    """Two formulations, one program: the step with held UAV-slots (their slacks and cones left
    out, their interference a constant) has the optimum of the ordinary step's CVXPY model with
    the held positions pinned by equalities; the direct assembly and the CVXPY model of the
    held step agree; held positions come back exactly."""
    import cvxpy as cp

    make, objective = CASES[case]
    sc = make()
    q, p, a = _point(sc, objective)
    mv = _mask(sc, case)
    iu = Internal.of(sc)
    block = SCATrajectoryBlock(sc, objective)
    qr, pn, radius = iu.q_in(q), p / sc.p_max, 200.0 / LENGTH_SCALE
    full = model_data(iu, block.layout, block.objective, qr, pn, a, radius)
    prob, coords = formulate(full)
    held = ~mv.ravel()
    refs = [full.qrx, full.qry] + ([full.hr] if full.variable else [])
    pinned = cp.Problem(prob.objective, prob.constraints + [c[held] == r[held] for c, r in zip(coords, refs)])
    pinned.solve(solver="CLARABEL")
    held_data = model_data(iu, block.layout, block.objective, qr, pn, a, radius, moving=mv)
    prob_h, _ = formulate(held_data)
    prob_h.solve(solver="CLARABEL")
    assert prob_h.value == pytest.approx(pinned.value, rel=1e-5, abs=1e-7)
    if sc.n_uavs > 1:  # held interferers need no slack, and a link whose every interferer is
        # held has a constant interference term: the held program is smaller
        assert len(held_data.zidx) < len(full.zidx) and len(held_data.u_term) < len(full.u_term)
        assert len(held_data.terms) < len(full.terms)
    for model in ("direct", "cvxpy"):
        block.model = model
        new, res = block.solve(q, p, a, 200.0, moving=mv)
        assert res.found and res.objective == pytest.approx(prob_h.value, rel=1e-4, abs=1e-6)
        assert np.array_equal(new[~mv], q[~mv])
        assert np.array_equal(new[:, 0], new[:, -1])
        assert uavcvx.check(sc, trajectory=new, power=p, schedule=a).ok


def test_held_joint_step_holds_position_and_power_and_bounds_from_below():
    sc = small(n_users=5, n_uavs=3, period=12.0, seed=4)
    q, p, a = _point(sc, "min")
    from uavcvx.channel import user_rates

    def value(q_, p_):
        return sc.objective("min").value(user_rates(sc, q_, p_, a))

    now = value(q, p)
    block = SCAJointBlock(sc, "min")
    mv = _mask(sc, 1)
    (new_q, new_p), res = block.solve(q, p, a, 200.0, moving=mv)
    assert res.found
    assert np.array_equal(new_q[~mv], q[~mv]) and np.array_equal(new_p[~mv], p[~mv])
    assert uavcvx.check(sc, trajectory=new_q, power=new_p, schedule=a).ok
    # the program holds the expansion point, where the bound is tight: its optimum is not below
    assert res.objective >= now - 1e-7 * abs(now)
    assert value(new_q, new_p) >= res.objective - 1e-7
    # every UAV-slot moving is the ordinary step
    (q_all, p_all), r_all = block.solve(q, p, a, 200.0, moving=np.ones_like(mv))
    (q_ref, p_ref), r_ref = block.solve(q, p, a, 200.0)
    assert np.array_equal(q_all, q_ref) and np.array_equal(p_all, p_ref)


def test_bad_moving_masks_and_bounds_raise():
    sc = small(n_users=4, n_uavs=2, period=10.0, seed=3)
    q, p, a = _point(sc, "min")
    block = SCATrajectoryBlock(sc, "min")
    with pytest.raises(OptionsError, match="moving"):
        block.solve(q, p, a, 100.0, moving=np.ones((1, sc.n_slots), dtype=bool))
    with pytest.raises(OptionsError, match="moving"):
        block.solve(q, p, a, 100.0, moving=np.zeros((sc.n_uavs, sc.n_slots), dtype=bool))
    with pytest.raises(OptionsError, match="moving"):
        block.solve(q, p, a, 100.0, moving=np.ones((sc.n_uavs, sc.n_slots)))  # not bool
    soc = SCATrajectoryBlock(sc, "min", bound="soc")
    assert not soc.takes_moving and block.takes_moving
    with pytest.raises(OptionsError, match="exp bound"):
        soc.solve(q, p, a, 100.0, moving=_mask(sc, 0))


def test_focus_mask_takes_the_largest_moves_widened_cyclically():
    move = np.zeros((2, 10))
    move[0, 9], move[1, 4] = 5.0, 3.0
    move[1, 0] = 0.1
    mask = focus_mask(move, share=0.1, widen=1)  # two UAV-slots chosen of 20
    assert mask.tolist() == [[True] + [False] * 7 + [True, True],
                             [False, False, False, True, True, True, False, False, False, False]]
    assert focus_mask(np.zeros((2, 10))) is None  # nothing moved
    assert focus_mask(np.ones((2, 10)), share=1.0, widen=0) is None  # everything would move
    ends = np.zeros((2, 10))
    ends[:, 0] = 1.0
    assert focus_mask(ends, share=0.1, widen=5) is None  # widened around the period to all
    # a UAV-slot that did not move is never chosen for its own sake
    assert focus_mask(move, share=1.0, widen=0).sum() == 3


def test_a_focused_solve_is_monotone_feasible_and_ends_on_ordinary_steps():
    sc = uavcvx.Scenario.random(6, 3, 60.0, rng=2)
    sol = uavcvx.solve(sc, init="kmeans", focus=True)
    assert uavcvx.check(sc, sol).ok and sol.options["focus"] is True
    obj = [h["objective"] for h in sol.history]
    assert all(b >= a for a, b in zip(obj, obj[1:]))
    blocks = [h["blocks"].get("trajectory", {}) for h in sol.history[1:]]
    kept = [i + 1 for i, b in enumerate(blocks) if "focus" in b]
    assert kept and all(0 < blocks[i - 1]["focus"] < 1 for i in kept)
    assert all(i % 3 != 0 for i in kept)  # every third iteration takes the ordinary step
    for i in kept:  # a kept focused step held some UAV-slots where they were
        assert blocks[i - 1]["accepted"] and blocks[i - 1]["attempts"][0]["status"] == "optimal"
    off = [h["iteration"] for h in sol.history if h.get("focus_off")]
    assert len(off) == 1 and sol.status == "converged"
    assert not any("focus" in b or "focused" in b for b in blocks[off[0]:])
    assert sol.history[-1]["iteration"] >= off[0] + 5  # at least another window after it


def test_the_coarse_run_takes_ordinary_steps_and_the_fine_run_focused_ones():
    sc = uavcvx.Scenario.random(6, 3, 60.0, rng=2)
    seen = []
    sol = uavcvx.solve(sc, init="kmeans", focus=True, coarsen=2, max_iter=8, callback=seen.append)
    assert uavcvx.check(sc, sol).ok
    coarse = [r for r in seen if r.phase == "coarse"]
    assert coarse and not any("focus" in r.blocks.get("trajectory", {}) or "focused" in r.blocks.get("trajectory", {})
                              for r in coarse)
    assert any("focus" in h["blocks"].get("trajectory", {}) for h in sol.history[1:])


@pytest.mark.parametrize("option, keys", [("handovers", ("handover",)), ("focus", ("focus", "focused"))])
def test_step_options_are_off_by_default_and_checked(option, keys, tmp_path, capsys):
    """The two optional trajectory-step variants (hand-over extrapolation, focused steps): off by
    default and in no record then; bad values and other methods raise; the CLI flag turns each on."""
    from uavcvx.cli import main

    sc = uavcvx.Scenario.random(4, 2, 20.0, side=1000.0, rng=2)
    sol = uavcvx.solve(sc, init="kmeans", max_iter=4)
    assert sol.options[option] is False
    assert not any(k in h.get("blocks", {}).get("trajectory", {}) for h in sol.history for k in keys)
    with pytest.raises(OptionsError, match=option):
        uavcvx.solve(sc, **{option: "yes"})
    for method in ("static", "circular", "nonconvex"):
        with pytest.raises(OptionsError, match="sca and hybrid"):
            uavcvx.solve(sc, method, **{option: True})
    path, out = tmp_path / "s.toml", tmp_path / "r.json"
    sc.to_toml(path)
    assert main(["solve", str(path), "--init", "kmeans", "--max-iter", "5", f"--{option}", "--out", str(out)]) == 0
    capsys.readouterr()
    got = uavcvx.Solution.load(out)
    assert got.options[option] is True and uavcvx.check(sc, got).ok
