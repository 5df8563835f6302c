"""SCA power steps per BCD iteration (``solve(power_steps=...)``): objective and time, side by side.

    python -m solvers.bench_power_steps [--quick] [--steps 1,3,6,default] [--layouts 20] [--uavs 2,3]
                                        [--periods 90] [--init portfolio,circle,kmeans]
                                        [--bounds exp,soc] [--coarsen 1,2] [--joint auto,off,full,staged]
                                        [--policy 'default;NAME'] [--out CSV]
    python -m solvers.bench_power_steps --race-report CSV [CSV ...]
    python -m solvers.bench_power_steps --joint-report CSV [CSV ...] [--joint-default staged]
    python -m solvers.bench_power_steps --policy-report CSV [CSV ...]
    python -m solvers.bench_power_steps --pair BASE.csv OTHER.csv

Layouts as in ``bench_portfolio`` and the studies (K = 6 users uniform in a 2 km square, seed =
layout index, N = 2T), max-min objective, Clarabel, power control, max_iter 60. For each case
every setting from each start of ``--init`` (default: the start portfolio, the package's default
start) runs one after the other, the order reversed on odd layouts (so they share the machine's
load; before ``--init`` took turns within each case, each start ran the whole grid in turn). Reported per
setting against ``power_steps = 1`` ([23]'s BCD, one power step): the median objective ratio
with its range, wins / losses / ties (ties within 0.05 %), and the median time ratio; and, where
the circle and kmeans single starts ran too, the portfolio against the better of them.
``--bounds`` runs each setting with each SCA trajectory bound (``solve(trajectory_bound=)``) in
turn; a setting with a bound other than "exp" is reported as ``<steps> <bound>`` (rows from
before the ``bound`` column are "exp"). ``--coarsen`` likewise runs each with each coarsening
factor (``solve(coarsen=)``, 1: off), reported as ``<steps> coarsen <f>``. ``--policy`` runs the
portfolio with each race policy (:data:`uavcvx.portfolio.RACE_POLICIES`) in turn, reported as
``<steps> [<policy>]`` (rows without a ``policy`` value raced with the default).

Every row is appended to the CSV as it finishes; a rerun skips the rows already there.

``--joint-report`` reads a grid run with ``--steps default --init portfolio,circle,kmeans
--joint auto,off`` and compares the default with the old default ([23]'s steps) and with the
better single start, per M and T (the table in solvers/README.md). With ``--joint-default
staged`` it reads a grid run with ``--joint staged,auto`` instead (the portfolio with the
staged step and with today's, the single starts staged): the staged portfolio as a candidate
default against today's and against the better staged single start.

``--pair`` compares two CSVs of the same grid, made by two checkouts (each run from its own
checkout): OTHER's objective and time against BASE's, case by case, per M and T.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import time
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["layout", "M", "T", "init", "power_steps", "bound", "coarsen", "objective", "time_s", "iterations",
          "power_solves", "status", "winner", "feasible", "coarse_time_s", "coarse_iterations", "joint", "policy"]
TIE = 5e-4
#: ``--joint`` values other than "auto" (the default) as ``solve(joint_step=...)``
JOINT_VALUES = {"off": False, "full": "full", "staged": "staged"}


def _setting(row):
    """A row's setting label: its ``power_steps``, with the bound appended unless it is "exp", the
    coarsening factor unless it is 1, "nojoint" for ``joint_step=False`` (rows from before
    the ``joint`` column ran before the joint step existed: [23]'s BCD, labelled as they were),
    "full" for ``joint_step="full"`` and "staged" for ``joint_step="staged"``."""
    bound = row.get("bound") or "exp"
    label = row["power_steps"] if bound == "exp" else f"{row['power_steps']} {bound}"
    factor = int(row.get("coarsen") or 1)
    label = label if factor == 1 else f"{label} coarsen {factor}"
    label = f"{label} nojoint" if row.get("joint") == "off" else label
    label = f"{label} {row['joint']}" if row.get("joint") in ("full", "staged") else label
    policy = row.get("policy") or "default"
    return label if policy == "default" else f"{label} [{policy}]"


@contextlib.contextmanager
def race_policy(name):
    """Within the block, ``solve``'s portfolio races with the policy ``name`` of
    :data:`uavcvx.portfolio.RACE_POLICIES` (the one it reads, ``RACE_POLICIES["default"]``, is
    restored after)."""
    from uavcvx.portfolio import RACE_POLICIES

    saved = RACE_POLICIES["default"]
    RACE_POLICIES["default"] = RACE_POLICIES[name]
    try:
        yield
    finally:
        RACE_POLICIES["default"] = saved


def run(steps, layouts, uavs, periods, inits, out, bounds=("exp",), coarsens=(1,), joints=("auto",),
        policies=("default",)):
    """Every case of the grid, from each start of ``inits`` (a list) with each setting; within a
    case the starts and settings take turns (their order reversed on odd layouts), so they share
    the machine's load. ``joints`` ("auto": ``joint_step``'s default; "off": False; "full": the
    full SCA step; "staged": the joint step, then the full one) apply to the portfolio; the
    single starts take the first only. So do ``policies`` (names of
    :data:`uavcvx.portfolio.RACE_POLICIES`, the race policy of the portfolio)."""
    done = set()
    if out.exists():
        with out.open() as fh:
            done = {(int(r["layout"]), int(r["M"]), float(r["T"]), r["init"], _setting(r))
                    for r in csv.DictReader(fh)}
    for t in periods:
        for m in uavs:
            for lay in range(layouts):
                sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay)
                settings = [(init, k, b, f, j, pol) for init in inits for k in steps for b in bounds for f in coarsens
                            for j in (joints if init == "portfolio" else joints[:1])
                            for pol in (policies if init == "portfolio" else ("default",))]
                if lay % 2:  # alternate the order, so that no setting always runs first
                    settings = settings[::-1]
                for init, k, bound, f, j, pol in settings:
                    label = _setting({"power_steps": k, "bound": bound, "coarsen": f, "joint": j, "policy": pol})
                    if (lay, m, float(t), init, label) in done:
                        continue
                    with race_policy(pol):
                        t0 = time.perf_counter()
                        sol = uavcvx.solve(sc, "sca", init=init, power_steps=None if k == "default" else int(k),
                                           trajectory_bound=bound, coarsen=f,
                                           joint_step=JOINT_VALUES.get(j))
                        wall = time.perf_counter() - t0
                    solves = sum(1 + len(r["blocks"]["power"].get("repeats", []))
                                 for r in sol.history[1:] if "power" in (r.get("blocks") or {}))
                    coarse = sol.options.get("coarse") or {}
                    race = sol.race or {}
                    row = {"layout": lay, "M": m, "T": t, "init": init, "power_steps": k, "bound": bound,
                           "coarsen": f, "objective": round(float(sol.objective), 6), "time_s": round(wall, 3),
                           "iterations": sol.iterations, "power_solves": solves, "status": sol.status,
                           "winner": race.get("winner", ""), "feasible": bool(uavcvx.check(sc, sol).ok),
                           "coarse_time_s": round(coarse.get("time", 0.0), 3),
                           "coarse_iterations": coarse.get("iterations", ""), "joint": j,
                           "policy": "" if pol == "default" else pol}
                    append_row(out, FIELDS, row)
                    print(f"layout {lay:2d} M {m} T {t:5.0f}  {init:9s} {label:>14s} x{f}  {sol.objective:.4f}  {wall:6.1f} s  "
                          f"{sol.iterations:2d} it  {row['winner']}", flush=True)


def report(out, steps, base="1"):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        by.setdefault((r["layout"], r["M"], r["T"], r["init"]), {})[_setting(r)] = r
    print(f"\nagainst {base} (cases with both):")
    print("| power_steps | cases | median objective ratio [min, max] | wins / losses / ties | median time ratio "
          "[min, max] | median iterations | feasible |")
    print("|---|---|---|---|---|---|---|")
    for k in steps:
        pairs = [(c[base], c[k]) for c in by.values() if base in c and k in c]
        if not pairs:
            continue
        ratio = np.array([float(b["objective"]) / float(a["objective"]) for a, b in pairs])
        tr = np.array([float(b["time_s"]) / float(a["time_s"]) for a, b in pairs])
        wins, losses = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
        its = np.median([int(b["iterations"]) for _, b in pairs])
        feas = sum(b["feasible"] == "True" for _, b in pairs)
        print(f"| {k} | {len(pairs)} | {np.median(ratio):.4f} [{ratio.min():.4f}, {ratio.max():.4f}] | "
              f"{wins} / {losses} / {len(pairs) - wins - losses} | {np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}] "
              f"| {its:.0f} | {feas}/{len(pairs)} |")


def singles_report(out, steps, within=5e-3):
    """For each ``power_steps`` value of the portfolio: on how many cases it is within
    ``within`` of the better of the circle and kmeans single starts at their default (one
    power step) or above (issue 14's race target), its median gain over that better start, and
    its median time over the slower one."""
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    by = {}
    for r in rows:
        setting = _setting(r)
        if r["init"] != "portfolio" and setting == "default":
            setting = "1"  # a single start's default is one power step: the same run
        by.setdefault((r["layout"], r["M"], r["T"]), {})[(r["init"], setting)] = r
    print("\nthe portfolio against the better of the circle and kmeans single starts (one power step):")
    print("| power_steps | cases | within 0.5 % or above | median gain [min, max] | median gain over circle "
          "(the earlier default) | median time / slower single [min, max] |")
    print("|---|---|---|---|---|---|")
    for k in steps:
        need = {("portfolio", k), ("circle", "1"), ("kmeans", "1")}
        cases = [c for c in by.values() if need <= set(c)]
        if not cases:
            continue
        ci, km, po = ("circle", "1"), ("kmeans", "1"), ("portfolio", k)
        best = np.array([max(float(c[ci]["objective"]), float(c[km]["objective"])) for c in cases])
        port = np.array([float(c[po]["objective"]) for c in cases])
        slow = np.array([max(float(c[ci]["time_s"]), float(c[km]["time_s"])) for c in cases])
        tp = np.array([float(c[po]["time_s"]) for c in cases])
        gain = port / best - 1
        over_circle = port / np.array([float(c[ci]["objective"]) for c in cases]) - 1
        ratio = tp / slow
        print(f"| {k} | {len(cases)} | {int(np.sum(gain >= -within))} | {100 * np.median(gain):+.2f} % "
              f"[{100 * gain.min():+.2f}, {100 * gain.max():+.2f}] | {100 * np.median(over_circle):+.2f} % | "
              f"{np.median(ratio):.2f} [{ratio.min():.2f}, {ratio.max():.2f}] |")


def _portfolio_rows(paths):
    """The rows of the CSVs ``paths`` whose start is the portfolio."""
    rows = []
    for path in paths:
        with Path(path).open() as fh:
            rows += [r for r in csv.DictReader(fh) if r["init"] == "portfolio"]
    return rows


def race_report(paths, within=5e-3):
    """The portfolio rows of the CSVs ``paths`` against the 120-case single-start grid of
    ``bench_portfolio`` (``results/bench_race.csv``: every member alone, one power step): per
    ``power_steps`` setting and period, on how many cases the portfolio is within ``within`` of
    the better of the circle and kmeans single starts or above (issue 14's race target), its
    median gain over that better start, and its result against the one-step race replayed from
    those single starts (the earlier default). The single starts ran at another commit
    (``11a7c11``) and time, so no time ratio is given."""
    from solvers.bench_portfolio import RESULTS as PRESULTS, _group, replay
    from uavcvx.portfolio import RACE_POLICIES
    from uavcvx.sweep import read_rows

    singles = _group(read_rows(PRESULTS / "bench_race.csv"))
    policy = RACE_POLICIES["2 finalists, pruned (the default before)"]  # the default of those rows' time
    rows = _portfolio_rows(paths)
    by = {}
    for r in rows:
        key = (int(r["layout"]), int(r["M"]), float(r["T"]))
        if key in singles:
            by.setdefault(_setting(r), {})[key] = float(r["objective"])
    print("\nthe portfolio against the one-step single starts and the one-step race (results/bench_race.csv):")
    print("| power_steps | T [s] | cases | within 0.5 % of the better of circle, kmeans or above "
          "| gain over it, median [min, max] | against the one-step race: median ratio [min, max] "
          "| higher / lower / tied (0.05 %) |")
    print("|---|---|---|---|---|---|---|")
    for k, cases in by.items():
        for t in sorted({key[2] for key in cases}) + [None]:
            keys = sorted(key for key in cases if t is None or key[2] == t)
            best = np.array([max(float(singles[key][i]["objective"]) for i in ("circle", "kmeans")) for key in keys])
            port = np.array([cases[key] for key in keys])
            raced = np.array([replay(singles[key], **policy)[0] for key in keys])
            gain, ratio = port / best - 1, port / raced
            hi, lo = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
            print(f"| {k} | {'all' if t is None else f'{t:g}'} | {len(keys)} | {int(np.sum(gain >= -within))} "
                  f"| {100 * np.median(gain):+.2f} % [{100 * gain.min():+.2f}, {100 * gain.max():+.2f}] "
                  f"| {np.median(ratio):.4f} [{ratio.min():.4f}, {ratio.max():.4f}] | {hi} / {lo} / {len(keys) - hi - lo} |")


def joint_report(paths, within=5e-3, default_joint="auto"):
    """The grid run with ``--steps default --init portfolio,circle,kmeans`` (and ``--joint
    auto,off``; rows of the CSVs ``paths``), per M and T: the default (the portfolio, ``joint``
    "auto") and, where the grid has it, the old default (``joint`` "off", [23]'s steps) against
    the better of the circle and kmeans single starts (issue 14's race target: within ``within``
    or above, and the median gain), the default against the old default case by case (objective
    ratio, higher / lower beyond ``TIE``, time ratio), the median and spread over cases of the
    default's time over the slower single start's (issue 14's time target), and the median
    times. Cases missing any of the runs are left out. ``default_joint``: the ``joint`` value
    of the portfolio rows taken as "the default" (a candidate default: "staged"); the portfolio
    rows with another ``joint`` value are then "the old default"."""
    rows = []
    for path in paths:
        with Path(path).open() as fh:
            rows += list(csv.DictReader(fh))
    by = {}
    for r in rows:
        joint = r.get("joint") or "auto"
        run = r["init"] if r["init"] != "portfolio" else (
            ("old" if joint == "off" else "default") if default_joint == "auto"
            else ("default" if joint == default_joint else "old"))
        by.setdefault((int(r["M"]), float(r["T"]), int(r["layout"])), {})[run] = r
    with_old = any("old" in v for v in by.values())
    need = ("default", "old", "circle", "kmeans") if with_old else ("default", "circle", "kmeans")
    cases = {k: v for k, v in by.items() if all(n in v for n in need)}
    old_cols = ("| old default within 0.5 % | default / old default objective, median [min, max] "
                "| higher / lower (0.05 %) | time default / old default, median [min, max] ") if with_old else ""
    print("\nthe default against " + ("the old default and " if with_old else "") + "the better single start:")
    print("| M | T [s] | cases | default within 0.5 % of the better single start | default's gain over it, "
          f"median [min, max] {old_cols}| time default / slower single, median [min, max] "
          f"| median time default{' / old' if with_old else ''} [s] | all feasible |")
    print("|---|---|---|---|---|" + ("---|---|---|---|" if with_old else "") + "---|---|---|")
    cells = sorted({k[:2] for k in cases}, key=lambda c: (c[1], c[0])) + [None]
    for cell in cells:
        cs = [v for k, v in sorted(cases.items()) if cell is None or k[:2] == cell]
        f = lambda run, col: np.array([float(c[run][col]) for c in cs])  # noqa: E731
        best = np.maximum(f("circle", "objective"), f("kmeans", "objective"))
        slow = f("default", "time_s") / np.maximum(f("circle", "time_s"), f("kmeans", "time_s"))
        gain = f("default", "objective") / best - 1
        feas = all(c[run]["feasible"] == "True" for c in cs for run in need)
        m, t = ("all", "") if cell is None else (cell[0], f"{cell[1]:g}")
        old = ""
        if with_old:
            old_gain = f("old", "objective") / best - 1
            ratio, tr = f("default", "objective") / f("old", "objective"), f("default", "time_s") / f("old", "time_s")
            hi, lo = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
            old = (f"| {int(np.sum(old_gain >= -within))}/{len(cs)} | {np.median(ratio):.4f} [{ratio.min():.4f}, "
                   f"{ratio.max():.4f}] | {hi} / {lo} | {np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}] ")
        times = f"{np.median(f('default', 'time_s')):.1f}" + (f" / {np.median(f('old', 'time_s')):.1f}" if with_old else "")
        print(f"| {m} | {t} | {len(cs)} | {int(np.sum(gain >= -within))}/{len(cs)} | {100 * np.median(gain):+.2f} % "
              f"[{100 * gain.min():+.2f}, {100 * gain.max():+.2f}] {old}"
              f"| {np.median(slow):.2f} [{slow.min():.2f}, {slow.max():.2f}] | {times} | {'yes' if feas else 'NO'} |")


def policy_report(paths, within=5e-3):
    """The portfolio under each race policy of the CSVs ``paths`` (``--policy``, ``--steps
    default``) against the one that raced with the default of its time (rows without a
    ``policy``, run side by side within each case) and against the single starts of every
    member with the joint step (``results/bench_race_joint.csv``, ``bench_portfolio``; another
    run, so their times are not side by side): per M and T, within ``within`` of the better of
    the circle and kmeans single starts or above (issue 14's race target), objective and time
    against the default's, and time over the slower single start's."""
    from solvers.bench_portfolio import RESULTS as PRESULTS, _group
    from uavcvx.sweep import read_rows

    singles = _group(read_rows(PRESULTS / "bench_race_joint.csv"))
    rows = _portfolio_rows(paths)
    by = {}
    for r in rows:
        by.setdefault((int(r["M"]), float(r["T"]), int(r["layout"])), {})[r.get("policy") or ""] = r
    policies = sorted({p for v in by.values() for p in v})
    print("\nrace policies against the default of their time (\"\") and the single starts of bench_race_joint.csv:")
    print("| policy | M | T [s] | cases | within 0.5 % of the better single start | gain over it, median [min, max] "
          "| objective / default's, median [min, max] | higher / lower (0.05 %) | time / default's, median "
          "[min, max] | time / slower single start's (not side by side), median | median time [s] | all feasible |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for pol in policies:
        cases = {k: v for k, v in by.items() if pol in v and "" in v and (k[2], k[0], k[1]) in singles}
        cells = sorted({k[:2] for k in cases}, key=lambda c: (c[1], c[0])) + [None]
        for cell in cells:
            ks = sorted(k for k in cases if cell is None or k[:2] == cell)
            if not ks:
                continue
            one = lambda k, col, p=pol: float(cases[k][p][col])  # noqa: E731
            ref = [singles[(k[2], k[0], k[1])] for k in ks]
            best = np.array([max(float(s[i]["objective"]) for i in ("circle", "kmeans")) for s in ref])
            slow = np.array([max(float(s[i]["time_s"]) for i in ("circle", "kmeans")) for s in ref])
            obj = np.array([one(k, "objective") for k in ks])
            tm = np.array([one(k, "time_s") for k in ks])
            base = np.array([one(k, "objective", "") for k in ks])
            tbase = np.array([one(k, "time_s", "") for k in ks])
            gain, ratio, tr = obj / best - 1, obj / base, tm / tbase
            hi, lo = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
            feas = all(cases[k][pol]["feasible"] == "True" for k in ks)
            m, t = ("all", "") if cell is None else (cell[0], f"{cell[1]:g}")
            print(f"| {pol or 'default then'} | {m} | {t} | {len(ks)} | {int(np.sum(gain >= -within))}/{len(ks)} "
                  f"| {100 * np.median(gain):+.2f} % [{100 * gain.min():+.2f}, {100 * gain.max():+.2f}] "
                  f"| {np.median(ratio):.4f} [{ratio.min():.4f}, {ratio.max():.4f}] | {hi} / {lo} "
                  f"| {np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}] | {np.median(tm / slow):.2f} "
                  f"| {np.median(tm):.1f} | {'yes' if feas else 'NO'} |")


def pair_report(base_path, other_path):
    """Two CSVs of the same grid made by two checkouts (or profiles): per M and T, the objective
    and time ratios of ``other_path``'s rows against ``base_path``'s for the same case and
    setting, median [min, max], and the cases higher / lower / tied (``TIE``)."""
    def load(path):
        with Path(path).open() as fh:
            return {(r["layout"], r["M"], r["T"], r["init"], _setting(r)): r for r in csv.DictReader(fh)}

    base, other = load(base_path), load(other_path)
    keys = sorted(set(base) & set(other), key=lambda k: (int(k[1]), float(k[2]), int(k[0])))
    print(f"\n{other_path} against {base_path}:")
    print("| M | T [s] | cases | objective ratio, median [min, max] | higher / lower / tied (0.05 %) "
          "| time ratio, median [min, max] | median time base / other [s] | median iterations base / other "
          "| all feasible |")
    print("|---|---|---|---|---|---|---|---|---|")
    cells = sorted({(int(k[1]), float(k[2])) for k in keys}) + [None]
    for cell in cells:
        ks = [k for k in keys if cell is None or (int(k[1]), float(k[2])) == cell]
        ro = np.array([float(other[k]["objective"]) / float(base[k]["objective"]) for k in ks])
        rt = np.array([float(other[k]["time_s"]) / float(base[k]["time_s"]) for k in ks])
        hi, lo = int(np.sum(ro > 1 + TIE)), int(np.sum(ro < 1 - TIE))
        tb, to = (np.median([float(d[k]["time_s"]) for k in ks]) for d in (base, other))
        ib, io = (np.median([int(d[k]["iterations"]) for k in ks]) for d in (base, other))
        feas = all(d[k]["feasible"] == "True" for k in ks for d in (base, other))
        m, t = ("all", "all") if cell is None else (cell[0], f"{cell[1]:g}")
        print(f"| {m} | {t} | {len(ks)} | {np.median(ro):.4f} [{ro.min():.4f}, {ro.max():.4f}] | {hi} / {lo} / "
              f"{len(ks) - hi - lo} | {np.median(rt):.2f} [{rt.min():.2f}, {rt.max():.2f}] | {tb:.1f} / {to:.1f} "
              f"| {ib:g} / {io:g} | {'yes' if feas else 'no'} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", default="1,3,6", help="power_steps values, comma-separated; 'default' "
                    "runs solve's default (with the portfolio: one step in the race, six after)")
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--uavs", default="2,3")
    ap.add_argument("--periods", default="90")
    ap.add_argument("--init", default="portfolio", help="starts, comma-separated (e.g. portfolio,circle,kmeans)")
    ap.add_argument("--bounds", default="exp", help="SCA trajectory bounds, comma-separated (exp,soc)")
    ap.add_argument("--coarsen", default="1", help="coarsening factors, comma-separated (1: off)")
    ap.add_argument("--joint", default="auto", help="joint_step values for the portfolio, comma-separated: "
                    "auto (the default), off ([23]'s BCD), full (the full SCA step), staged (joint, "
                    "then full); the single starts "
                    "take the first")
    ap.add_argument("--policy", default="default", help="race policies of the portfolio (names of "
                    "uavcvx.portfolio.RACE_POLICIES), separated by ';'")
    ap.add_argument("--base", default="1", help="the setting the others are compared with (e.g. 'default')")
    ap.add_argument("--out", default=None)
    ap.add_argument("--race-report", nargs="+", default=None, metavar="CSV",
                    help="only report: the portfolio rows of these CSVs against results/bench_race.csv")
    ap.add_argument("--policy-report", nargs="+", default=None, metavar="CSV",
                    help="the portfolio under each --policy against the default of its time and the single "
                         "starts of results/bench_race_joint.csv")
    ap.add_argument("--joint-default", default="auto", help="with --joint-report: the joint value of the "
                    "portfolio rows taken as the default (the others: the old default)")
    ap.add_argument("--joint-report", nargs="+", default=None, metavar="CSV",
                    help="only report: the default against the single starts (a grid with --init "
                         "portfolio,circle,kmeans), and against the old default where it has --joint auto,off")
    ap.add_argument("--pair", nargs=2, default=None, metavar=("BASE", "OTHER"),
                    help="only report: OTHER's rows against BASE's, case by case (two checkouts' runs of one grid)")
    a = ap.parse_args(argv)
    if a.pair:
        pair_report(*a.pair)
        return
    if a.race_report:
        race_report(a.race_report)
        return
    if a.joint_report:
        joint_report(a.joint_report, default_joint=a.joint_default)
        return
    if a.policy_report:
        policy_report(a.policy_report)
        return
    steps = a.steps.split(",")  # integers, or "default" (power_steps=None)
    if a.quick:
        layouts, uavs, periods = 1, [2], [20.0]
    else:
        layouts, uavs, periods = a.layouts, [int(x) for x in a.uavs.split(",")], [float(x) for x in a.periods.split(",")]
    out = Path(a.out) if a.out else RESULTS / ("bench_power_steps_quick.csv" if a.quick else "bench_power_steps.csv")
    bounds = a.bounds.split(",")
    coarsens = [int(x) for x in a.coarsen.split(",")]
    joints = a.joint.split(",")
    policies = a.policy.split(";")  # policy names hold commas
    run(steps, layouts, uavs, periods, a.init.split(","), out, bounds, coarsens, joints, policies)
    settings = [_setting({"power_steps": k, "bound": b, "coarsen": f, "joint": j, "policy": pol})
                for k in steps for b in bounds for f in coarsens for j in joints for pol in policies]
    report(out, settings, a.base)
    singles_report(out, settings)


if __name__ == "__main__":
    main()
