"""Max-min rate of static, circular, sca (with and without power control, both SCA backends),
nonconvex and hybrid on the same random layouts: the numbers of the SCA and non-convex issues,
beside [23]'s 1.8434 (power control) and 1.5947 (full power) for M = 2, T = 90 s.

Layouts: K = 6 users uniform in a 2 km square (seed = layout index), the README's Model defaults, N = 2T.
The cases run in priority order, each (M, T) cell over all layouts before the next, so a sweep
cut short leaves whole cells (the sweep resumes where it stopped):

1. M = 2, T = 90 s, every method and backend;
2. T = 60, 90 s for M = 1, 2, 3 with Clarabel, nonconvex and hybrid;
3. the OSQP backend at those cells;
4. T = 210 s with Clarabel, nonconvex and hybrid, for M = 1, 2, 3;
5. the OSQP backend at T = 210 s;
6. sca from the raced start portfolio with [23]'s steps (``sca (portfolio)``, the package's
   default before the joint trajectory-power step), cell by cell in the same order; the other
   sca columns start from [23]'s circles;
7. the package's default (``sca (joint)``: the start portfolio with the joint trajectory-power
   step), cell by cell in the same order, M = 2, 3 only (at M = 1 the default leaves the joint
   step off: its rows would be the ``sca (portfolio)`` ones).

    python -m studies.sca_baselines [--quick] [--scheduler ADDRESS] [--workers N]

The environment variables SCA_BASELINES_LAYOUTS (default 20), SCA_BASELINES_UAVS ("1,2,3") and
SCA_BASELINES_PERIODS ("60,90,210") narrow the grid.
"""
from __future__ import annotations

import os

import numpy as np

from studies import _common as c

NAME = "sca_baselines"
#: relative difference below which two objectives count as a tie
TIE = 1e-3


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [1, 2], "periods": [20.0], "max_iter": 5,
                "nonconvex_max_iter": 3, "nonconvex_time_limit": 60.0, "nlp_solver": "ipopt"}
    env = os.environ.get
    return {"layouts": int(env("SCA_BASELINES_LAYOUTS", 20)),
            "uavs": [int(x) for x in env("SCA_BASELINES_UAVS", "1,2,3").split(",")],
            "periods": [float(x) for x in env("SCA_BASELINES_PERIODS", "60,90,210").split(",")],
            "max_iter": 60, "nonconvex_max_iter": 60, "nonconvex_time_limit": 120.0,
            "nlp_solver": "ipopt"}


def _cell_cases(s, m, t, group):
    """The cases of one (M, T) cell; group "clarabel" (static, circular, sca, nonconvex, hybrid),
    "osqp" (sca with the OSQP backend), "portfolio" (sca from the start portfolio with [23]'s
    steps) or "joint" (the package's default: the portfolio with the joint step, tagged
    ``variant="joint"``)."""
    pcs = (True, False) if m > 1 else (True,)  # M = 1: full power is optimal, the schemes coincide
    out = []
    for lay in range(s["layouts"]):
        if group == "clarabel":
            out.append(c.case(lay, 6, m, t, "static", max_iter=s["max_iter"]))
            out.append(c.case(lay, 6, m, t, "circular", max_iter=s["max_iter"]))
            for pc in pcs:
                out.append(c.case(lay, 6, m, t, "sca", backend="clarabel", power_control=pc,
                                  max_iter=s["max_iter"]))
            out.append(c.case(lay, 6, m, t, "hybrid", max_iter=s["max_iter"],
                              options={"nlp_solver": s["nlp_solver"]}))
            out.append(c.case(lay, 6, m, t, "nonconvex", max_iter=s["nonconvex_max_iter"],
                              options={"time_limit": s["nonconvex_time_limit"], "nlp_solver": s["nlp_solver"]}))
        elif group == "portfolio":
            out.append(c.case(lay, 6, m, t, "sca", init="portfolio", max_iter=s["max_iter"]))
        elif group == "joint":
            if m > 1:
                out.append(c.case(lay, 6, m, t, "sca", init="portfolio", max_iter=s["max_iter"],
                                  options={"joint_step": None}, tags={"variant": "joint"}))
        else:
            for pc in pcs:
                out.append(c.case(lay, 6, m, t, "sca", backend="osqp", power_control=pc,
                                  max_iter=s["max_iter"]))
    return out


def cases(quick):
    s = settings(quick)
    cells = [(m, t) for m in s["uavs"] for t in s["periods"]]
    first = [(2, 90.0)] if (2, 90.0) in cells else []
    short = [x for x in cells if x[1] < 200 and x not in first]
    long_ = [x for x in cells if x[1] >= 200]
    order = ([(x, "clarabel") for x in first] + [(x, "osqp") for x in first]
             + [(x, "clarabel") for x in short] + [(x, "osqp") for x in short]
             + [(x, "clarabel") for x in long_] + [(x, "osqp") for x in long_]
             + [(x, "portfolio") for x in first + short + long_]
             + [(x, "joint") for x in first + short + long_])
    out = []
    for (m, t), g in order:
        out += _cell_cases(s, m, t, g)
    return out, s


def _label(r):
    if r.get("variant") == "joint":
        return "sca (joint) [clarabel]"
    lab = c.label(r)
    return lab + (f" [{r['backend']}]" if r["method"] == "sca" else "")


def _cells(rows):
    return sorted({(int(r["n_uavs"]), float(r["period"])) for r in rows})


def plot(rows, out_dir):
    keys = _cells(rows)
    labels = sorted({_label(r) for r in rows})
    fig, axes = c.figure(1, 1, size=(max(6.0, 1.6 * len(keys)), 4.4))
    ax = axes[0][0]
    w = 0.8 / len(labels)
    for j, lab in enumerate(labels):
        data = [[c.fnum(r, "objective") for r in rows if (int(r["n_uavs"]), float(r["period"])) == k
                 and _label(r) == lab] for k in keys]
        pos = [i + j * w for i in range(len(keys))]
        ax.boxplot([d if d else [float("nan")] for d in data], positions=pos, widths=w * 0.9,
                   patch_artist=True, boxprops={"facecolor": f"C{j % 10}"}, manage_ticks=False)
        ax.plot([], [], "s", color=f"C{j % 10}", label=lab)
    ax.set_xticks([i + 0.4 - w / 2 for i in range(len(keys))], [f"M={m}\nT={t:g}" for m, t in keys])
    ax.set_ylabel("max-min rate [bps/Hz]")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def _per_layout(rows, m, t):
    """{layout: {label: row}} for one cell."""
    out = {}
    for r in rows:
        if (int(r["n_uavs"]), float(r["period"])) == (m, t):
            out.setdefault(int(r["layout"]), {})[_label(r)] = r
    return out


def _compare(per, a, b):
    """wins, losses, ties of label a against label b over the layouts that have both."""
    return c.wins(((c.fnum(v[a], "objective"), c.fnum(v[b], "objective")) for v in per.values()
                   if a in v and b in v), TIE)


PAIRS = (("nonconvex", "sca (pc) [clarabel]"), ("hybrid", "sca (pc) [clarabel]"), ("nonconvex", "hybrid"),
         ("sca (pc) [osqp]", "sca (pc) [clarabel]"), ("sca (pc) [clarabel]", "circular"),
         ("sca (portfolio) [clarabel]", "sca (pc) [clarabel]"), ("sca (portfolio) [clarabel]", "hybrid"),
         ("sca (portfolio) [clarabel]", "nonconvex"), ("sca (joint) [clarabel]", "sca (portfolio) [clarabel]"),
         ("sca (joint) [clarabel]", "sca (pc) [clarabel]"), ("sca (joint) [clarabel]", "hybrid"),
         ("sca (joint) [clarabel]", "nonconvex"))


def table(rows):
    body = []
    for (m, t, lab), rs in sorted(c.group(rows, "n_uavs", "period", _label).items(),
                                  key=lambda kv: (int(kv[0][0]), float(kv[0][1]), kv[0][2])):
        s = c.stats([c.fnum(r, "objective") for r in rs])
        it = c.stats([c.fnum(r, "iterations") for r in rs])
        tm = c.stats([c.fnum(r, "time_s") for r in rs])
        fb = sum(int(float(r["fallback_steps"] or 0)) for r in rs)
        body.append([m, f"{float(t):g}", lab, s["n"], f"{s['mean']:.4f}", f"{s['median']:.4f}", f"{s['min']:.4f}",
                     f"{s['max']:.4f}", f"{it['median']:.0f}", f"{tm['median']:.1f}", fb,
                     "yes" if all(r["feasible"] == "True" for r in rs) else "NO"])
    text = c.md_table(["M", "T [s]", "method", "layouts", "mean", "median", "min", "max", "median iters",
                       "median time [s]", "fallback steps", "all feasible"], body)
    wl = []
    for m, t in _cells(rows):
        per = _per_layout(rows, m, t)
        for a, b in PAIRS:
            w, l, ti = _compare(per, a, b)
            if w + l + ti:
                wl.append([m, f"{t:g}", f"{a} vs {b}", w, l, ti])
        gains = [c.fnum(v["hybrid"], "objective") / c.fnum(v["sca (pc) [clarabel]"], "objective") - 1
                 for v in per.values() if "hybrid" in v and "sca (pc) [clarabel]" in v]
        if gains:
            g = np.asarray(gains)
            wl.append([m, f"{t:g}", "polish gain hybrid / sca - 1 (mean, median, max)",
                       f"{100 * g.mean():.2f} %", f"{100 * np.median(g):.2f} %", f"{100 * g.max():.2f} %"])
    text += "\n" + c.md_table(["M", "T [s]", "pair", "wins", "losses", f"ties (within {TIE:g} relative)"], wl)
    return text


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
