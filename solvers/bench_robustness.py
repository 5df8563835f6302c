"""Random scenarios and random option combinations through :func:`uavcvx.solve`.

    python -m solvers.bench_robustness [--cases 300] [--seed 1] [--time-limit 60]
                                       [--out solvers/results/bench_robustness.csv]
    python -m solvers.bench_robustness --report-only [--out CSV]
    python -m solvers.bench_robustness --pair BEFORE.csv AFTER.csv
    python -m solvers.bench_robustness --only 83,94 [--seed 1]
    python -m solvers.bench_robustness --large [--cases 40] [--time-limit 20]

``--large`` draws larger networks instead (:func:`draw_large`; its own CSV,
``results/bench_robustness_large.csv`` by default), where the time limit, not ``max_iter``,
usually ends a solve: the check is that it is kept and the best point so far is feasible.

``--only`` runs the listed cases again without writing the CSV, and prints each case's row
and, per block, the backends and raw statuses of every attempt in the returned run's history.

``--pair`` compares two runs of the same cases (two checkouts, for example run side by side
from two worktrees) case by case: outcomes, objectives (higher / lower / tied within
:data:`TIE`) and times, and lists every case whose outcome or objective differs.

Every call must either return a solution that passes :func:`uavcvx.check`, or refuse with a
:class:`uavcvx.UavcvxError` (a ``ScenarioError`` or ``OptionsError`` naming what is wrong).
Anything else (another exception, an infeasible solution, a solve far over its time limit) is
a failure. Case ``i`` is drawn from ``numpy.random.default_rng(seed * 100000 + i)``:

- the scenario: K = 1-7 users, M = 1-3 UAVs, T in {8, 20, 45, 90} s, users in a square of side
  50 m-6 km; with some probability a probabilistic-LoS environment, a variable altitude in
  [30 or 60, 200 or 400] m, user weights, or an explicit slot count of 4-59;
- the method (sca twice as likely as each of hybrid, nonconvex, static and circular) and
  objective (any of :data:`uavcvx.OBJECTIVES`);
- options: ``max_iter`` in {3, 8, 20} and the ``--time-limit``; for sca and hybrid sometimes a
  named start, the OSQP backend, ``power_control=False``; for sca sometimes ``joint_step``,
  ``trajectory_bound``, ``coarsen=2``, ``handovers``, ``focus``; for nonconvex and hybrid
  sometimes trust-constr.

Options that do not apply to a scenario (for example the joint step with one UAV) are meant to
be refused; the report counts the refusals by message. Rows are appended as each case ends; a
rerun skips the cases already there.
"""
from __future__ import annotations

import argparse
import csv
import json
import statistics
import time
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row, done_keys

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["seed", "case", "K", "M", "T", "side", "scenario_options", "method", "objective", "options", "outcome",
          "status", "objective_value", "time_s", "message"]
#: A solve this many times over its time limit (plus a second) counts as a failure.
OVER_LIMIT = 1.2
#: Relative objective difference within which two runs of a case count as tied (``--pair``).
TIE = 5e-4
ENVIRONMENTS = ("suburban", "urban", "dense-urban", "high-rise")
STARTS = ("circle", "kmeans", "kmeans_noga", "kmeans_circles", "hover_tour", "hover", "static", "portfolio")


def draw(rng):
    """``(scenario keyword arguments, K, M, T, side, method, objective, solve options)`` of one case."""
    k, m = int(rng.integers(1, 8)), int(rng.integers(1, 4))
    period = float(rng.choice([8.0, 20.0, 45.0, 90.0]))
    sc_kw = {}
    if rng.random() < 0.3:
        sc_kw["channel"] = str(rng.choice(ENVIRONMENTS))
    if rng.random() < 0.3:
        sc_kw["altitude"] = [float(rng.choice([30, 60])), float(rng.choice([200, 400]))]
    if rng.random() < 0.2:
        sc_kw["weights"] = [round(float(w), 3) for w in rng.uniform(0.5, 2.0, k)]
    if rng.random() < 0.2:
        sc_kw["n_slots"] = int(rng.integers(4, 60))
    side = float(rng.choice([50.0, 500.0, 2000.0, 6000.0]))
    method = str(rng.choice(["sca", "sca", "hybrid", "nonconvex", "static", "circular"]))
    objective = str(rng.choice(list(uavcvx.OBJECTIVES)))
    opts = {"max_iter": int(rng.choice([3, 8, 20]))}
    if method in ("sca", "hybrid"):
        if rng.random() < 0.5:
            opts["init"] = str(rng.choice(STARTS))
        if rng.random() < 0.3:
            opts["backend"] = str(rng.choice(["osqp", "clarabel"]))
    if rng.random() < 0.2:
        opts["power_control"] = False
    if method == "sca":
        if rng.random() < 0.3:
            opts["joint_step"] = [None, True, False, "full", "staged"][int(rng.integers(5))]
        if rng.random() < 0.2:
            opts["trajectory_bound"] = str(rng.choice(["exp", "soc", "soc-exp"]))
        if rng.random() < 0.15:
            opts["coarsen"] = 2
        if rng.random() < 0.15:
            opts["handovers"] = True
        if rng.random() < 0.1:
            opts["focus"] = True
    if method in ("nonconvex", "hybrid") and rng.random() < 0.3:
        opts["nlp_solver"] = "trust-constr"
    return sc_kw, k, m, period, side, method, objective, opts


def draw_large(rng):
    """As :func:`draw`, for larger networks (``--large``): K = 8-40 users, M = 3-8 UAVs, T in
    {30, 60, 120, 200} s, users in a square of 500 m-4 km, ``max_iter`` in {3, 8}; the same
    environments, altitudes, weights and options otherwise (no explicit slot count)."""
    sc_kw, _, _, _, _, method, objective, opts = draw(rng)
    sc_kw.pop("n_slots", None)
    if "weights" in sc_kw:
        sc_kw["weights"] = None  # drawn below, one per user
    k, m = int(rng.integers(8, 41)), int(rng.integers(3, 9))
    period = float(rng.choice([30.0, 60.0, 120.0, 200.0]))
    side = float(rng.choice([500.0, 1000.0, 2000.0, 4000.0]))
    if "weights" in sc_kw:
        sc_kw["weights"] = [round(float(w), 3) for w in rng.uniform(0.5, 2.0, k)]
    opts["max_iter"] = int(rng.choice([3, 8]))
    return sc_kw, k, m, period, side, method, objective, opts


def run_case(seed, i, time_limit, attempts=None, large=False):
    rng = np.random.default_rng(seed * 100000 + i)
    sc_kw, k, m, period, side, method, objective, opts = (draw_large if large else draw)(rng)
    row = {"seed": seed, "case": i, "K": k, "M": m, "T": period, "side": side,
           "scenario_options": json.dumps(sc_kw), "method": method, "objective": objective,
           "options": json.dumps(opts), "status": "", "objective_value": "", "message": ""}
    t0 = time.perf_counter()
    try:
        sc = uavcvx.Scenario.random(k, m, period, side=side, rng=int(rng.integers(1_000_000)), **sc_kw)
        sol = uavcvx.solve(sc, method, objective, time_limit=time_limit, **opts)
        elapsed = time.perf_counter() - t0
        if attempts is not None:
            attempts.update(_attempts(sol))
        rep = uavcvx.check(sc, sol)
        row.update(status=str(sol.status), objective_value=sol.objective)
        if not rep.ok:
            row.update(outcome="infeasible", message=rep.message)
        elif elapsed > OVER_LIMIT * time_limit + 1.0:
            row.update(outcome="over time limit")
        else:
            row.update(outcome="solved")
    except uavcvx.UavcvxError as exc:
        row.update(outcome="refused", message=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 - what this benchmark looks for
        row.update(outcome="crashed", message=f"{type(exc).__name__}: {exc} | "
                   + traceback.format_exc(limit=3).replace("\n", " / ")[-600:])
    row["time_s"] = round(time.perf_counter() - t0, 3)
    return row


def _attempts(sol):
    """(block, backend, raw status) of every block attempt in ``sol.history``, counted."""
    out = Counter()
    for rec in sol.history:
        for name, blk in (rec.get("blocks") or {}).items():
            if isinstance(blk, dict):
                for att in blk.get("attempts", [blk]):
                    out[(name, att.get("backend"), (att.get("extras") or {}).get("raw_status", att.get("status")))] += 1
    return out


def report(out):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    outcomes = Counter(r["outcome"] for r in rows)
    print(f"{len(rows)} cases: " + ", ".join(f"{n} {o}" for o, n in outcomes.most_common()))
    by_method = Counter((r["method"], r["outcome"]) for r in rows)
    for meth in sorted({r["method"] for r in rows}):
        sel = [r for r in rows if r["method"] == meth]
        t = sorted(float(r["time_s"]) for r in sel)
        print(f"  {meth:<10} {len(sel):4d} cases, " + ", ".join(
            f"{n} {o}" for (mm, o), n in sorted(by_method.items()) if mm == meth)
            + f"; time median {t[len(t) // 2]:.1f} s, max {t[-1]:.1f} s")
    refusals = Counter(r["message"].split(" (")[0] for r in rows if r["outcome"] == "refused")
    for msg, n in refusals.most_common():
        print(f"  refused {n}x: {msg}")
    for r in rows:
        if r["outcome"] not in ("solved", "refused"):
            print(f"  {r['outcome']}: case {r['case']} (seed {r['seed']}) {r['method']} {r['objective']} "
                  f"{r['scenario_options']} {r['options']} {r['time_s']} s: {r['message'][:300]}")
    slow = sorted(rows, key=lambda r: -float(r["time_s"]))[:5]
    print("  slowest: " + "; ".join(f"case {r['case']} {r['method']} {r['scenario_options']} "
                                    f"{r['time_s']} s" for r in slow))


def _read(path):
    with Path(path).open() as fh:
        return {(r["seed"], r["case"]): r for r in csv.DictReader(fh)}


def pair(before, after):
    old, new = _read(before), _read(after)
    both = [k for k in new if k in old]
    print(f"{len(both)} cases in both ({before} -> {after})")
    same = sum(old[k]["outcome"] == new[k]["outcome"] for k in both)
    print(f"  outcome equal on {same}; before: " + ", ".join(
        f"{n} {o}" for o, n in Counter(old[k]["outcome"] for k in both).most_common())
          + "; after: " + ", ".join(f"{n} {o}" for o, n in Counter(new[k]["outcome"] for k in both).most_common()))
    solved = [k for k in both if old[k]["outcome"] == new[k]["outcome"] == "solved"]
    ratio = {k: float(new[k]["objective_value"]) / float(old[k]["objective_value"]) for k in solved
             if float(old[k]["objective_value"]) > 0}
    up = [k for k, x in ratio.items() if x > 1 + TIE]
    down = [k for k, x in ratio.items() if x < 1 - TIE]
    print(f"  both solved {len(solved)} (objective > 0 on {len(ratio)}): higher {len(up)}, lower {len(down)}, "
          f"tied {len(ratio) - len(up) - len(down)}")
    t_old = sum(float(old[k]["time_s"]) for k in both)
    t_new = sum(float(new[k]["time_s"]) for k in both)
    tr = sorted(float(new[k]["time_s"]) / max(float(old[k]["time_s"]), 1e-3) for k in both)
    print(f"  total time {t_old:.1f} s -> {t_new:.1f} s; per case median ratio {statistics.median(tr):.2f} "
          f"[{tr[0]:.2f}, {tr[-1]:.2f}]")
    for k in both:
        o, n = old[k], new[k]
        if o["outcome"] != n["outcome"] or k in up or k in down or abs(float(n["time_s"]) - float(o["time_s"])) > 5.0:
            print(f"  case {k[1]}: {o['method']} {o['objective']} {o['scenario_options']} {o['options']}: "
                  f"{o['outcome']} {o['objective_value'][:10]} in {o['time_s']} s -> "
                  f"{n['outcome']} {n['objective_value'][:10]} in {n['time_s']} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--large", action="store_true", help="larger networks (draw_large), own CSV")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--pair", nargs=2, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--only", help="comma-separated case numbers to run again, printed, not written")
    args = ap.parse_args(argv)
    if args.pair:
        pair(*args.pair)
        return
    args.out = args.out or RESULTS / ("bench_robustness_large.csv" if args.large else "bench_robustness.csv")
    if args.only:
        for i in (int(c) for c in args.only.split(",")):
            attempts = Counter()
            row = run_case(args.seed, i, args.time_limit, attempts, args.large)
            print(json.dumps(row))
            for key, n in sorted(attempts.items(), key=str):
                print(f"  {key}: {n}")
        return
    if not args.report_only:
        done = done_keys(args.out, lambda r: (r["seed"], r["case"]))
        for i in range(args.cases):
            if (str(args.seed), str(i)) in done:
                continue
            row = run_case(args.seed, i, args.time_limit, large=args.large)
            append_row(args.out, FIELDS, row)
            print(f"case {i}: {row['method']} {row['outcome']} {row['time_s']:.1f} s {row['message'][:120]}",
                  flush=True)
    report(args.out)


if __name__ == "__main__":
    main()
