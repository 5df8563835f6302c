"""The default start (the raced portfolio) against the single starts it races, side by side.

    python -m solvers.bench_portfolio [--quick] [--workers N] [--report-only] [--live-layouts 2]

Grid: 20 random layouts (K = 6 users uniform in a 2 km square, seed = layout index, as in
``studies/sca_baselines``) x M in {2, 3} x T in {60, 90, 210} s, N = 2T, max-min rate, sca with
Clarabel and power control, max_iter 60. Each (layout, M, T) runs every portfolio member
(:data:`uavcvx.portfolio.PORTFOLIO`: circle, kmeans, kmeans_circles, hover_tour) as a single
start in the same sweep, the starts of a layout together, cells in order of cost (T = 60 s
first), so a run cut short leaves paired results; it resumes from the CSV. Then, on the first
``--live-layouts`` layouts of every cell, the default (``init="portfolio"``) is run live into a
second CSV (``bench_race_live.csv``).

**Replay.** A portfolio member's run is the one it makes alone (each member is its own BCD
driver; tested), so a race's outcome is fixed by its members' single-start histories. The
report feeds those histories (objective and time after every iteration, the ``history`` and
``history_time`` columns) through :func:`uavcvx.portfolio.race` itself, wrapped in
:class:`Replayed` members, for every race policy in :data:`POLICIES`; the replayed time of a
race is the sum over members of each one's time at the last iteration it ran. The live rows
check the replay: same objective, and the live time against the replayed one.

The report (printed, and written beside the CSV as ``.md``) gives, per cell and over all
cases, for each policy: how often the portfolio is within 0.5 % of the better of the circle
and kmeans single starts or above it, the median and spread of its gain over that better
start and over today's default before the portfolio existed (the ``sca (pc)`` rows of
``studies/results/sca_baselines.csv``: circles, the CVXPY models and the one-iteration
stopping rule, on the same layouts), and its time against the slower of those two single
starts (median of the per-case ratios).

**Power steps.** The committed single-start and live rows were made when every start took one
SCA power step per BCD iteration. By default the portfolio still halves its members at one
step (``uavcvx.bcd.RACE_POWER_STEPS``), but its finalists then take six
(``uavcvx.bcd.POWER_STEPS``), so the replay here is the one-step race (``power_steps=1``), not
today's default; today's default against these single starts and this replay is reported by
``python -m solvers.bench_power_steps --race-report`` (its own live portfolio rows).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import uavcvx
from uavcvx.portfolio import PORTFOLIO, RACE_POLICIES, race
from uavcvx.sweep import Case, read_rows, run_sweep

RESULTS = Path(__file__).resolve().parent / "results"
BASELINES = Path(__file__).resolve().parent.parent / "studies" / "results" / "sca_baselines.csv"
SINGLES = tuple(PORTFOLIO)
#: the two single starts the portfolio is judged against
REFERENCES = ("circle", "kmeans")
#: the portfolio "matches" a single start when within this fraction of it
MATCH = 0.005
#: race policies replayed: name -> keyword arguments of :func:`uavcvx.portfolio.race`
POLICIES = RACE_POLICIES
#: the name of the default policy in :data:`POLICIES`, recorded in the live sidecar
DEFAULT_POLICY = "3 finalists, horizon 20"
#: live sidecars written before the policies had these names: recorded name -> name in POLICIES
LEGACY_POLICY_NAMES = {"rung 2, 2 finalists, pruned": "2 finalists, pruned (the default before)"}
#: the policy that was the default when live rows were written into the singles' CSV (at 11a7c11)
EARLY_POLICY = "before (rung 3, halving to one)"


def cases(quick=False, live_layouts=None):
    """The single starts of every member on the grid; with ``live_layouts`` = L instead the live
    default runs (``init="portfolio"``) on the first L layouts of every cell."""
    layouts = 2 if quick else 20
    cells = [(2, 20.0), (3, 20.0)] if quick else [(m, t) for t in (60.0, 90.0, 210.0) for m in (2, 3)]
    max_iter = 8 if quick else 60
    out = []
    for m, t in cells:
        for lay in range(layouts if live_layouts is None else min(live_layouts, layouts)):
            sc = uavcvx.Scenario.random(6, m, t, side=2000.0, rng=lay).to_dict()
            for init in (SINGLES if live_layouts is None else ("portfolio",)):
                out.append(Case(scenario=sc, method="sca", init=init, max_iter=max_iter,
                                tags={"layout": lay, "bench": "portfolio"}))
    return out


class Replayed:
    """A portfolio member replayed from its single-start history, with the attributes of a
    :class:`uavcvx.bcd.BCDDriver` that :func:`uavcvx.portfolio.race` uses.

    objectives : list of float, the objective after each record (record 0 the start)
    times : list of float [s], each record's time since that solve began
    """

    def __init__(self, objectives, times, max_iter=60):
        self.objectives, self.times = list(objectives), list(times)
        self.iteration = 0
        self.max_iter = max_iter

    @property
    def history(self):
        return [{"objective": v} for v in self.objectives[:self.iteration + 1]]

    @property
    def last(self):
        return len(self.objectives) - 1

    @property
    def stopped(self):
        return "replayed" if self.iteration >= self.last else None

    @property
    def state(self):
        return {"objective": self.objectives[self.iteration]}

    def advance(self, n=None):
        self.iteration = self.last if n is None else min(self.iteration + int(n), self.last)

    @property
    def time(self):
        return self.times[self.iteration]


def replay(rows_by_init, **policy):
    """Replay a race over the members' rows: ``(objective, time [s], winner)``."""
    members = []
    for name in SINGLES:
        r = rows_by_init[name]
        members.append(Replayed([float(v) for v in r["history"].split(";")],
                                [float(v) for v in r["history_time"].split(";")], int(r["max_iter"])))
    winner, _ = race(members, list(SINGLES), **policy)
    return members[winner].state["objective"], sum(m.time for m in members), SINGLES[winner]


def _num(row, key):
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def _baseline():
    """(layout, M, T) -> objective of today's default (circles) from the sca_baselines CSV."""
    out = {}
    for r in read_rows(BASELINES):
        if r["method"] == "sca" and r["backend"] == "clarabel" and r["power_control"] == "True" \
                and r.get("init") == "circle" and not r.get("error"):
            out[(int(r["layout"]), int(r["n_uavs"]), float(r["period"]))] = _num(r, "objective")
    return out


def _q(v):
    v = np.asarray([x for x in v if np.isfinite(x)])
    if not len(v):
        return "n/a"
    return f"{np.median(v):+.2%} [{np.min(v):+.2%}, {np.max(v):+.2%}]"


def _group(rows):
    by = {}
    for r in rows:
        if r.get("error"):
            continue
        key = (int(r["layout"]), int(r["n_uavs"]), float(r["period"]))
        by.setdefault(key, {})[r["init"]] = r
    return {k: v for k, v in by.items() if all(i in v and v[i].get("history_time") for i in SINGLES)}


def report(rows, layouts=None, title=None):
    """The markdown report of the rows so far (``layouts``: only these layout indices)."""
    base = _baseline()
    by = _group(rows)
    if layouts is not None:
        by = {k: v for k, v in by.items() if k[0] in layouts}
    cells = sorted({(k[1], k[2]) for k in by}, key=lambda c: (c[1], c[0]))
    lines = [f"### {title}", ""] if title else []
    lines += ["| policy | M | T [s] | cases | within 0.5 % of the better of circle, kmeans or above | "
              "gain over it, median [min, max] | gain over today's default (circles) | "
              "time / slower of circle, kmeans: median [min, max] | winners |",
              "|---|---|---|---|---|---|---|---|---|"]
    for pname, policy in POLICIES.items():
        for m, t in cells + [(None, None)]:
            keys = sorted(k for k in by if m is None or (k[1], k[2]) == (m, t))
            if not keys:
                continue
            ok, gain, gain_old, ratio, winners = 0, [], [], [], {}
            for k in keys:
                obj, tm, win = replay(by[k], **policy)
                best = max(_num(by[k][i], "objective") for i in REFERENCES)
                ok += obj >= (1 - MATCH) * best
                gain.append(obj / best - 1)
                if k in base:
                    gain_old.append(obj / base[k] - 1)
                ratio.append(tm / max(_num(by[k][i], "time_s") for i in REFERENCES))
                winners[win] = winners.get(win, 0) + 1
            win = ", ".join(f"{w} {n}" for w, n in sorted(winners.items(), key=lambda x: -x[1]))
            label = ("all", "") if m is None else (str(m), f"{t:g}")
            lines.append(f"| {pname} | {label[0]} | {label[1]} | {len(keys)} | {ok}/{len(keys)} ({ok / len(keys):.0%}) | "
                         f"{_q(gain)} | {_q(gain_old)} | {np.median(ratio):.2f} [{np.min(ratio):.2f}, {np.max(ratio):.2f}] | {win} |")
    return "\n".join(lines)


def live_check(rows, live_rows, policy_name):
    """Live default runs (``live_rows``, made under the race policy ``policy_name`` of
    :data:`POLICIES`) against their replay under that policy."""
    by = _group(rows)
    lines = ["| policy | M | T [s] | layout | live objective | replayed | live time [s] | replayed time [s] | live winner | replayed winner |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    live_by = {(int(r["layout"]), int(r["n_uavs"]), float(r["period"])): r for r in live_rows
               if r.get("init") == "portfolio" and not r.get("error")}
    for k in sorted(live_by, key=lambda k: (k[2], k[1], k[0])):
        if k not in by:
            continue
        live = live_by[k]
        obj, tm, win = replay(by[k], **POLICIES[policy_name])
        lines.append(f"| {policy_name} | {k[1]} | {k[2]:g} | {k[0]} | {_num(live, 'objective'):.6f} | {obj:.6f} | "
                     f"{_num(live, 'time_s'):.1f} | {tm:.1f} | {live.get('start_winner', '')} | {win} |")
    return "\n".join(lines)


def _live_policy(live_out):
    """The name in :data:`POLICIES` of the policy the live rows of ``live_out`` raced with (from
    its sidecar; the default when there is none)."""
    side = Path(str(live_out) + ".json")
    name = json.loads(side.read_text()).get("config", {}).get("policy", DEFAULT_POLICY) if side.exists() \
        else DEFAULT_POLICY
    return LEGACY_POLICY_NAMES.get(name, name)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--live-layouts", type=int, default=2,
                    help="layouts per cell on which the default portfolio also runs live (into --live-out)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--live-out", type=Path, default=None)
    args = ap.parse_args(argv)
    stem = "bench_race_quick" if args.quick else "bench_race"
    out = args.out or RESULTS / f"{stem}.csv"
    live_out = args.live_out or out.with_name(out.stem + "_live.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    cs, live_cs = cases(args.quick), cases(args.quick, args.live_layouts)
    if not args.report_only:
        run_sweep(cs, out, workers=args.workers, config={"bench": "portfolio", "quick": args.quick},
                  solutions_dir=None)
        run_sweep(live_cs, live_out, workers=args.workers,
                  config={"bench": "portfolio-live", "policy": DEFAULT_POLICY, "quick": args.quick},
                  solutions_dir=None)
    all_rows = read_rows(out)
    rows = [r for r in all_rows if r["init"] in SINGLES]
    # live rows in the singles' CSV were run there under the policy that was the default then
    early_live = [r for r in all_rows if r["init"] == "portfolio"]
    n_lay = 2 if args.quick else 20
    half = set(range(n_lay // 2))
    text = "\n\n".join([
        report(rows, title="all layouts"),
        report(rows, layouts=half, title=f"layouts 0-{n_lay // 2 - 1} (the policy was chosen on these)"),
        report(rows, layouts=set(range(n_lay)) - half, title=f"layouts {n_lay // 2}-{n_lay - 1} (held out)"),
        "### live default runs against their replay\n\n" + live_check(rows, read_rows(live_out), _live_policy(live_out))
        + ("\n" + "\n".join(live_check(rows, early_live, EARLY_POLICY).splitlines()[2:]) if early_live else "")])
    out.with_suffix(".md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
