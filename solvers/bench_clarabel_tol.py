"""Clarabel's tolerances for the SCA blocks: the default solve with each, side by side.

    python -m solvers.bench_clarabel_tol [--tols 1e-7,1e-6] [--layouts 20] [--uavs 2,3]
                                         [--periods 90] [--out CSV]

For each case (K = 6 users uniform in a 2 km square, seed = layout index, N = 2T, as in
``bench_power_steps``) the package's default solve (sca from the start portfolio) runs once per
tolerance, one after the other in this process, so the runs share the machine's load. A
tolerance ``tol`` sets the "clarabel" profile's ``tol_gap_abs``, ``tol_gap_rel`` and
``tol_feas`` (the first value of ``--tols`` is the reference; the profile's others are kept).
Reported per tolerance against the reference: the median objective ratio with its range, wins /
losses / ties (ties within 0.05 %), and the median time ratio with its range.

Every row is appended to the CSV as it finishes; a rerun skips the rows already there.
"""
from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import uavcvx
from solvers._csv import append_row
from uavcvx import profiles

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["layout", "M", "T", "tol", "objective", "time_s", "iterations", "status", "feasible"]
TIE = 5e-4


def _use_tolerance(tol, folder):
    """Point the package at a profiles file with the "clarabel" tolerances set to ``tol``."""
    base = profiles.profile("clarabel")
    table = {**base, "tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}
    path = Path(folder) / f"profiles_{tol:g}.toml"
    lines = ["[clarabel]"] + [f"{k} = {repr(v) if not isinstance(v, bool) else str(v).lower()}"
                              for k, v in table.items()]
    path.write_text("\n".join(lines) + "\n")
    os.environ["UAVCVX_PROFILES"] = str(path)
    profiles._cache = None  # read the file again at the next profile() call


def run(tols, layouts, uavs, periods, out):
    done = set()
    if out.exists():
        with out.open() as fh:
            done = {(int(r["layout"]), int(r["M"]), float(r["T"]), float(r["tol"])) for r in csv.DictReader(fh)}
    saved = os.environ.get("UAVCVX_PROFILES")
    with tempfile.TemporaryDirectory() as folder:
        try:
            for t in periods:
                for m in uavs:
                    for lay in range(layouts):
                        sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay)
                        for tol in tols:
                            if (lay, m, float(t), float(tol)) in done:
                                continue
                            _use_tolerance(tol, folder)
                            t0 = time.perf_counter()
                            sol = uavcvx.solve(sc, "sca")
                            dt = time.perf_counter() - t0
                            row = {"layout": lay, "M": m, "T": t, "tol": tol, "objective": round(sol.objective, 6),
                                   "time_s": round(dt, 3), "iterations": sol.iterations, "status": sol.status,
                                   "feasible": bool(uavcvx.check(sc, sol).ok)}
                            append_row(out, FIELDS, row)
                            print(f"T {t:5.0f}  M {m}  layout {lay:2d}  tol {tol:g}  {sol.objective:.6f}  "
                                  f"{dt:6.1f} s  {sol.iterations:3d} it", flush=True)
        finally:
            if saved is None:
                os.environ.pop("UAVCVX_PROFILES", None)
            else:
                os.environ["UAVCVX_PROFILES"] = saved
            profiles._cache = None
    report(out, tols[0])


def report(out, ref):
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    cases = {}
    for r in rows:
        cases.setdefault((r["layout"], r["M"], r["T"]), {})[float(r["tol"])] = r
    tols = sorted({float(r["tol"]) for r in rows} - {float(ref)})
    print(f"\nagainst tol {ref:g} (ties within {100 * TIE:.2f} %):")
    for tol in tols:
        pairs = [(c[ref], c[tol]) for c in cases.values() if ref in c and tol in c]
        if not pairs:
            continue
        ratio = np.array([float(b["objective"]) / float(a["objective"]) for a, b in pairs])
        tr = np.array([float(b["time_s"]) / float(a["time_s"]) for a, b in pairs])
        wins, losses = int(np.sum(ratio > 1 + TIE)), int(np.sum(ratio < 1 - TIE))
        feas = all(b["feasible"] == "True" for _, b in pairs)
        print(f"  tol {tol:g}: {len(pairs)} cases; objective ratio median {np.median(ratio):.4f} "
              f"[{ratio.min():.4f}, {ratio.max():.4f}]; higher / lower / tied {wins} / {losses} / "
              f"{len(pairs) - wins - losses}; time ratio median {np.median(tr):.2f} [{tr.min():.2f}, {tr.max():.2f}]; "
              f"median time {np.median([float(a['time_s']) for a, _ in pairs]):.1f} / "
              f"{np.median([float(b['time_s']) for _, b in pairs]):.1f} s; all feasible: {feas}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tols", default="1e-7,1e-6")
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--uavs", default="2,3")
    ap.add_argument("--periods", default="90")
    ap.add_argument("--out", default=str(RESULTS / "bench_clarabel_tol.csv"))
    args = ap.parse_args(argv)
    run([float(x) for x in args.tols.split(",")], args.layouts, [int(x) for x in args.uavs.split(",")],
        [float(x) for x in args.periods.split(",")], Path(args.out))


if __name__ == "__main__":
    main()
