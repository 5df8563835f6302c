"""The non-convex blocks' NLP solvers side by side: IPOPT (CasADi, slot-wise automatic
derivatives, the default), IPOPT with CasADi's derivatives of the whole expression
(``ipopt-whole``), IPOPT with the project's analytic rate derivatives as CasADi callbacks
(``ipopt-analytic``), and SciPy trust-constr (the analytic derivatives), on the same block problems.

    python -m solvers.bench_nlp [--quick] [--layouts 5] [--solvers ipopt,ipopt-whole,...]
                                [--out solvers/results/bench_nlp.csv]
                                (rows are appended as they finish; a rerun skips those there)
    python -m solvers.bench_nlp --end-to-end [--layouts 10] [--uavs 2,3] [--skip "VARIANT"]...

``--end-to-end``: whole solves side by side, per layout one after the other in one process
(K = 6, T = 90 s): ``nonconvex`` (IPOPT, with and without the full polish, and with the
derivatives of the whole NLP expression, ``ipopt_derivatives="ad-whole"``, in place of the
slot-wise default) and ``nonconvex`` (trust-constr) from the K-means + GA tour, ``sca`` from the same tour, and ``sca`` with its default start (the portfolio), each at
most 60 iterations; time, iterations and objective (``results/bench_nlp_end_to_end.csv``). Also
nonconvex and hybrid (from the portfolio) with the hand-off, their BCD stopped at ten times
``tol`` before the full polish (``bcd_tol=1e-3``). Rows are appended as they finish; a rerun
skips those in the file.

For each size and layout the state is taken after three sca iterations from the K-means + GA
tour (a realistic BCD point); then each block (trajectory, power, joint) is solved once from it
by each solver. Per call: build time (IPOPT: the CasADi model and its compiled solver, built
once per run and reused by every later call), solve time, iterations, the solver's status, and
the exact max-min rate of the returned point after the feasibility shortening (``back_to_feasible``).

It also times one evaluation of the derivatives each solver needs per iteration at that point:
CasADi's Lagrangian Hessian and constraint Jacobian (``ad_eval_s``) against the project's
analytic rate Jacobian and Hessian blocks in NumPy (``analytic_eval_s``). That ratio bounds what
the analytic derivatives could gain as CasADi callbacks: a callback would evaluate the same NumPy
code, plus Python call overhead, at each IPOPT iteration.
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row
from uavcvx.blocks.nonconvex import (NonconvexJointBlock, NonconvexPowerBlock, NonconvexProblem,
                                     NonconvexTrajectoryBlock)

RESULTS = Path(__file__).resolve().parent / "results"
GRID = [(2, 6, 180), (3, 6, 180), (3, 10, 400)]
QUICK_GRID = [(2, 4, 40)]
FIELDS = ["M", "K", "N", "layout", "block", "solver", "build_s", "solve_s", "iterations", "status",
          "objective_start", "objective", "ad_eval_s", "analytic_eval_s"]
#: IPOPT with CasADi's slot-wise automatic derivatives (the default), with CasADi's derivatives
#: of the whole expression (``ipopt_derivatives="ad-whole"``), with the analytic ones as callbacks
#: (``ipopt_derivatives="analytic"``), and trust-constr: name -> (nlp_solver, ipopt_derivatives)
SOLVERS = {"ipopt": ("ipopt", "ad"), "ipopt-whole": ("ipopt", "ad-whole"),
           "ipopt-analytic": ("ipopt", "analytic"), "trust-constr": ("trust-constr", "ad")}
BLOCKS = (("trajectory", NonconvexTrajectoryBlock, ("q",)), ("power", NonconvexPowerBlock, ("p",)),
          ("joint", NonconvexJointBlock, ("q", "p")))


def _eval_times(sc, q, p, a, variables, repeats=5):
    """One evaluation of the per-iteration derivatives: CasADi (Hessian of the Lagrangian and
    constraint Jacobian) and the analytic NumPy ones (rate Jacobian and Hessian blocks)."""
    from uavcvx.blocks.ipopt import IpoptModel

    prob = NonconvexProblem(sc, "min", a, q, p, variables)
    model = IpoptModel(prob)
    z = prob.pack(eta=prob.eta0) / model.d
    par = model.parameters(prob)
    lam = np.ones(model.n_g)
    hl = model.solver.get_function("nlp_hess_l")
    jg = model.solver.get_function("nlp_jac_g")
    t0 = time.perf_counter()
    for _ in range(repeats):
        hl(z, par, 1.0, lam)
        jg(z, par)
    ad = (time.perf_counter() - t0) / repeats
    x = prob.pack(eta=prob.eta0)
    w = np.ones(sc.n_users)
    t0 = time.perf_counter()
    for _ in range(repeats):
        prob._cache_x = None  # a new point each time, as in the solver
        prob.rate_jac(x)
        prob.rate_hess(x, w)
        for c in prob.constraints():
            if hasattr(c, "jac"):
                c.jac(x)
    analytic = (time.perf_counter() - t0) / repeats
    return ad, analytic


def _key(r):
    return (int(r["M"]), int(r["K"]), int(r["N"]), int(r["layout"]), r["block"], r["solver"])


def _read(out):
    """The rows already in ``out`` (numbers parsed), [] without it."""
    if not out.exists():
        return []
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for f in ("build_s", "solve_s", "objective_start", "objective", "ad_eval_s", "analytic_eval_s"):
            r[f] = float(r[f])
        r["iterations"] = int(r["iterations"])
    return rows


def run(grid, layouts, out, solvers=tuple(SOLVERS)):
    """Solve every block problem with every solver in ``solvers``; each row is appended to
    ``out`` as it finishes, and a rerun skips the rows already there (a layout whose rows are
    all there is not even started)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = _read(out)
    done = {_key(r) for r in rows}
    for (m, k, n) in grid:
        for lay in range(layouts):
            todo = [(name, cls, variables, solver) for name, cls, variables in BLOCKS for solver in solvers
                    if not (m == 1 and name != "trajectory") and (m, k, n, lay, name, solver) not in done]
            if not todo:
                continue
            sc = uavcvx.Scenario.random(k, m, n / 2.0, rng=lay)
            start = uavcvx.solve(sc, "sca", init="kmeans", max_iter=3)
            q, p, a = start.trajectory, start.power, start.schedule
            evals = {}
            for name, cls, variables, solver in todo:
                if name not in evals:
                    evals[name] = _eval_times(sc, q, p, a, variables)
                ad, analytic = evals[name]
                nlp, der = SOLVERS[solver]
                blk = cls(sc, "min", nlp, ipopt_derivatives=der)
                t0 = time.perf_counter()
                value, res = blk.solve(q, p, a)
                total = time.perf_counter() - t0
                build = getattr(blk._ipopt, "build_time", 0.0) if nlp == "ipopt" else res.build_time
                row = {"M": m, "K": k, "N": n, "layout": lay, "block": name, "solver": solver,
                       "build_s": round(build, 4), "solve_s": round(total - build, 4),
                       "iterations": res.iterations, "status": str(res.status),
                       "objective_start": start.objective, "objective": res.objective,
                       "ad_eval_s": ad, "analytic_eval_s": analytic}
                append_row(out, FIELDS, row)
                rows.append(row)
                print(f"M={m} K={k} N={n} layout {lay} {name:10s} {solver:14s} build {build:6.2f} s "
                      f"solve {total - build:7.2f} s  it {res.iterations:4d} {str(res.status):15s} "
                      f"{start.objective:.5f} -> {res.objective:.5f}", flush=True)
    return rows


def _pair(rs, first, second):
    """The rows of solvers ``first`` and ``second`` (same problems, same order), their median
    solve times, and on how many problems ``first`` ended higher and lower (relative 1e-6; a
    call that returned no point, objective nan, counts as neither)."""
    a = [r for r in rs if r["solver"] == first]
    b = [r for r in rs if r["solver"] == second]
    hi = sum(x["objective"] > y["objective"] * (1 + 1e-6) for x, y in zip(a, b))
    lo = sum(x["objective"] < y["objective"] * (1 - 1e-6) for x, y in zip(a, b))
    return a, b, np.median([r["solve_s"] for r in a]), np.median([r["solve_s"] for r in b]), hi, lo


def report(rows):
    from collections import defaultdict

    g = defaultdict(list)
    for r in rows:
        g[(r["M"], r["K"], r["N"], r["block"])].append(r)
    print("\n| M | K | N | block | calls | IPOPT solve [s] | trust-constr solve [s] | ratio | IPOPT build [s] "
          "| IPOPT higher / lower / tie | IPOPT solved | AD / analytic eval |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key, rs in g.items():
        if not any(r["solver"] == "trust-constr" for r in rs):
            continue
        ip, tc, ti, tt, hi, lo = _pair(rs, "ipopt", "trust-constr")
        ok = sum(r["status"] in ("optimal", "inaccurate") for r in ip)
        ev = np.median([r["ad_eval_s"] / r["analytic_eval_s"] for r in ip])
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {len(ip)} | {ti:.3f} | {tt:.3f} | {tt / ti:.1f} "
              f"| {np.median([r['build_s'] for r in ip]):.2f} | {hi} / {lo} / {len(ip) - hi - lo} | {ok}/{len(ip)} "
              f"| {ev:.2f} |")
    print("\n| M | K | N | block | calls | AD solve [s] | analytic solve [s] | analytic / AD | AD build [s] "
          "| analytic build [s] | AD iterations | analytic iterations | analytic higher / lower / tie |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key, rs in g.items():
        if not any(r["solver"] == "ipopt-analytic" for r in rs):
            continue
        an, ad, tn, ta, hi, lo = _pair(rs, "ipopt-analytic", "ipopt")
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {len(an)} | {ta:.3f} | {tn:.3f} "
              f"| {np.median([b['solve_s'] / a['solve_s'] for a, b in zip(ad, an)]):.2f} "
              f"| {np.median([r['build_s'] for r in ad]):.2f} | {np.median([r['build_s'] for r in an]):.2f} "
              f"| {np.median([r['iterations'] for r in ad]):.0f} | {np.median([r['iterations'] for r in an]):.0f} "
              f"| {hi} / {lo} / {len(an) - hi - lo} |")
    print("\n| M | K | N | block | calls | slot-wise build [s] | whole build [s] | build whole / slot-wise "
          "| slot-wise solve [s] | whole solve [s] | solve whole / slot-wise | same iterations | slot-wise higher / lower / tie |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key, rs in g.items():
        if not any(r["solver"] == "ipopt-whole" for r in rs):
            continue
        sl, wh, ts, tw, hi, lo = _pair(rs, "ipopt", "ipopt-whole")
        same = sum(a["iterations"] == b["iterations"] for a, b in zip(sl, wh))
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {len(sl)} "
              f"| {np.median([r['build_s'] for r in sl]):.3f} | {np.median([r['build_s'] for r in wh]):.3f} "
              f"| {np.median([b['build_s'] / a['build_s'] for a, b in zip(sl, wh)]):.1f} | {ts:.3f} | {tw:.3f} "
              f"| {np.median([b['solve_s'] / a['solve_s'] for a, b in zip(sl, wh)]):.2f} | {same}/{len(sl)} "
              f"| {hi} / {lo} / {len(sl) - hi - lo} |")


E2E_FIELDS = ["M", "layout", "variant", "objective", "time_s", "iterations", "sca_steps", "polish_rounds"]
E2E_VARIANTS = (("nonconvex (ipopt)", "nonconvex", {"nlp_solver": "ipopt"}),
                ("nonconvex (ipopt, ad-whole)", "nonconvex", {"nlp_solver": "ipopt", "ipopt_derivatives": "ad-whole"}),
                ("nonconvex (ipopt, hand-off)", "nonconvex", {"nlp_solver": "ipopt", "bcd_tol": 1e-3}),
                ("nonconvex (ipopt, no full polish)", "nonconvex", {"nlp_solver": "ipopt", "full_polish": False}),
                ("nonconvex (trust-constr)", "nonconvex", {"nlp_solver": "trust-constr"}),
                ("sca (kmeans)", "sca", {"init": "kmeans"}), ("sca (portfolio)", "sca", {}),
                ("hybrid (portfolio)", "hybrid", {}),
                ("hybrid (portfolio, hand-off)", "hybrid", {"bcd_tol": 1e-3}))


def _done(out):
    """{(M, layout, variant): row} of the rows already in ``out``."""
    if not out.exists():
        return {}
    with out.open(newline="") as fh:
        return {(int(r["M"]), int(r["layout"]), r["variant"]): r for r in csv.DictReader(fh)}


def end_to_end(layouts, uavs, out, skip=()):
    """Whole solves side by side, appended to ``out`` as they finish (a rerun skips the rows
    there); prints the table of medians and win counts over every row in ``out``."""
    variants = [v for v in E2E_VARIANTS if v[0] not in skip]
    done = _done(out)
    for m in uavs:
        for lay in range(layouts):
            sc = uavcvx.Scenario.random(6, m, 90.0, rng=lay)
            for name, method, kw in variants:
                if (m, lay, name) in done:
                    continue
                t0 = time.perf_counter()
                sol = uavcvx.solve(sc, method, max_iter=60, **kw)
                dt = time.perf_counter() - t0
                sca_steps = sum(1 for h in sol.history[1:] for b in ("trajectory", "power")
                                if (h.get("blocks") or {}).get(b, {}).get("accepted")
                                and h["blocks"][b]["accepted_backend"] in ("clarabel", "scs", "osqp"))
                row = {"M": m, "layout": lay, "variant": name, "objective": sol.objective, "time_s": dt,
                       "iterations": sol.iterations, "sca_steps": sca_steps if method == "nonconvex" else "",
                       "polish_rounds": sum(1 for h in sol.history if h.get("phase") == "polish")}
                append_row(out, E2E_FIELDS, row)
                done[(m, lay, name)] = row
                print(row, flush=True)
    rows = list(_done(out).values())
    print("\n| M | variant | layouts | median objective | median time [s] | time / sca (kmeans), median "
          "of per-layout ratios | median time / sca (kmeans)'s | objective / nonconvex (ipopt), median "
          "[min, max] | higher / lower (by 1e-5) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in uavs:
        at = {(int(r["layout"]), r["variant"]): r for r in rows if int(r["M"]) == m}
        lays = sorted({k[0] for k in at})
        for name, _, _ in variants:
            rs = [(lay, at[lay, name]) for lay in lays if (lay, name) in at]
            if not rs:
                continue
            tr = [float(r["time_s"]) / float(at[lay, "sca (kmeans)"]["time_s"]) for lay, r in rs
                  if (lay, "sca (kmeans)") in at]
            ref = "nonconvex (ipopt)"
            orat = [float(r["objective"]) / float(at[lay, ref]["objective"]) for lay, r in rs if (lay, ref) in at]
            hi = sum(x > 1 + 1e-5 for x in orat)
            lo = sum(x < 1 - 1e-5 for x in orat)
            rng = f"{np.median(orat):.4f} [{min(orat):.4f}, {max(orat):.4f}]" if orat else "-"
            # the ratio of the two median times, over the layouts both ran
            both = [lay for lay, _ in rs if (lay, "sca (kmeans)") in at]
            med = (np.median([float(at[lay, name]["time_s"]) for lay in both])
                   / np.median([float(at[lay, "sca (kmeans)"]["time_s"]) for lay in both])) if both else float("nan")
            print(f"| {m} | {name} | {len(rs)} | {np.median([float(r['objective']) for _, r in rs]):.4f} "
                  f"| {np.median([float(r['time_s']) for _, r in rs]):.1f} "
                  f"| {np.median(tr) if tr else float('nan'):.2f} | {med:.2f} | {rng} | {hi} / {lo} |")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--layouts", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--end-to-end", action="store_true")
    ap.add_argument("--uavs", default="2,3")
    ap.add_argument("--solvers", default=",".join(SOLVERS),
                    help=f"block problems: the solvers to run, comma-separated (of {', '.join(SOLVERS)})")
    ap.add_argument("--skip", action="append", default=[],
                    help="--end-to-end: a variant left out (repeatable; a name without a comma may also "
                         "be given in a comma-separated list)")
    args = ap.parse_args(argv)
    if args.end_to_end:
        out = args.out or RESULTS / ("bench_nlp_end_to_end_quick.csv" if args.quick else "bench_nlp_end_to_end.csv")
        names = {v[0] for v in E2E_VARIANTS}
        skip = set()
        for val in args.skip:
            skip |= {val.strip()} if val.strip() in names else {x.strip() for x in val.split(",") if x.strip()}
        unknown = skip - names
        if unknown:
            ap.error(f"--skip: unknown variants {sorted(unknown)}")
        end_to_end(1 if args.quick else args.layouts, [int(x) for x in args.uavs.split(",")], out, skip)
        print(f"wrote {out}")
        return
    grid = QUICK_GRID if args.quick else GRID
    out = args.out or RESULTS / ("bench_nlp_quick.csv" if args.quick else "bench_nlp.csv")
    solvers = tuple(x.strip() for x in args.solvers.split(",") if x.strip())
    if set(solvers) - set(SOLVERS):
        ap.error(f"--solvers: unknown {sorted(set(solvers) - set(SOLVERS))}")
    rows = run(grid, 1 if args.quick else args.layouts, out, solvers)
    report(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
