"""SCA against the direct non-convex method and the hybrid on many random layouts.

Per layout (K = 6 users in a 2 km square, M = 2, T = 40 s, N = 80; 50 layouts): the max-min rate,
time and iterations of ``sca`` (from [23]'s circles), ``sca_kmeans`` (sca from the K-means + GA
tour), ``nonconvex`` (the seed's method from K-means + GA), ``hybrid`` (sca from circles, then the
joint trust-constr polish), ``sca_portfolio`` (sca from the raced start portfolio with [23]'s
steps) and ``sca_joint`` (the same with the joint trajectory-power step: the package's default).
The sca and hybrid columns other than ``sca_joint`` take [23]'s steps (``joint_step=False``). Figure: the distributions of objective and time, and each method against sca
per layout. Table: summary and win/loss counts.

    python -m studies.sca_vs_nonconvex [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import numpy as np

from studies import _common as c

NAME = "sca_vs_nonconvex"
#: (key, method, init): sca is run from [23]'s circles and also from the K-means + GA tour the
#: non-convex method starts from, to separate the effect of the start from that of the solver
VARIANTS = (("sca", "sca", None), ("sca_kmeans", "sca", "kmeans"), ("nonconvex", "nonconvex", None),
            ("hybrid", "hybrid", None), ("sca_portfolio", "sca", "portfolio"), ("sca_joint", "sca", "portfolio"))
METHODS = tuple(v[0] for v in VARIANTS)
#: relative difference below which two objectives count as a tie
TIE = 1e-3


def settings(quick):
    if quick:
        return {"layouts": 2, "n_uavs": 2, "n_users": 6, "period": 20.0, "max_iter": 5,
                "nonconvex_max_iter": 3, "time_limit": 60.0, "nlp_solver": "ipopt"}
    return {"layouts": 50, "n_uavs": 2, "n_users": 6, "period": 40.0, "max_iter": 40,
            "nonconvex_max_iter": 40, "time_limit": 300.0, "nlp_solver": "ipopt"}


def cases(quick):
    s = settings(quick)
    out = []
    for lay in range(s["layouts"]):
        for key, meth, init in VARIANTS:
            it = s["nonconvex_max_iter"] if meth == "nonconvex" else s["max_iter"]
            opts = {"time_limit": s["time_limit"]}
            if key == "sca_joint":
                opts["joint_step"] = None  # the package's default: the joint step
            if meth in ("nonconvex", "hybrid"):
                opts["nlp_solver"] = s["nlp_solver"]
            out.append(c.case(lay, s["n_users"], s["n_uavs"], s["period"], meth, init=init, max_iter=it,
                              options=opts, tags={"variant": key}))
    return out, s


def _by_layout(rows):
    table = {}
    for r in rows:
        table.setdefault(int(r["layout"]), {})[r["variant"]] = r
    return {k: v for k, v in table.items() if all(m in v for m in METHODS)}


def _wins(per, a, b):
    return c.wins(((c.fnum(v[a], "objective"), c.fnum(v[b], "objective")) for v in per.values()), TIE)


def plot(rows, out_dir):
    per = _by_layout(rows)
    fig, axes = c.figure(1, 3, size=(4.6, 4.0))
    data = [[c.fnum(v[m], "objective") for v in per.values()] for m in METHODS]
    axes[0][0].boxplot(data, tick_labels=METHODS)
    axes[0][0].set_ylabel("max-min rate [bps/Hz]")
    axes[0][0].set_title(f"objective over {len(per)} layouts")
    times = [[c.fnum(v[m], "time_s") for v in per.values()] for m in METHODS]
    axes[0][1].boxplot(times, tick_labels=METHODS)
    axes[0][1].set_yscale("log")
    axes[0][1].set_ylabel("wall time [s]")
    axes[0][1].set_title("time")
    ax = axes[0][2]
    x = np.array([c.fnum(v["sca"], "objective") for v in per.values()])
    for m, col in (("nonconvex", "tab:red"), ("hybrid", "tab:purple"), ("sca_kmeans", "tab:green"),
                   ("sca_portfolio", "tab:orange"), ("sca_joint", "tab:brown")):
        ax.scatter(x, [c.fnum(v[m], "objective") for v in per.values()], s=12, label=m, color=col)
    if x.size:
        lo, hi = float(np.nanmin(x)) * 0.9, float(np.nanmax(x)) * 1.3
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
    ax.set_xlabel("sca objective")
    ax.set_ylabel("objective")
    ax.legend(fontsize=8)
    ax.set_title("per layout")
    for a in axes[0]:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def table(rows):
    per = _by_layout(rows)
    body = []
    for m in METHODS:
        o = c.stats([c.fnum(v[m], "objective") for v in per.values()])
        t = c.stats([c.fnum(v[m], "time_s") for v in per.values()])
        it = c.stats([c.fnum(v[m], "iterations") for v in per.values()])
        fb = sum(int(float(v[m]["fallback_steps"] or 0)) for v in per.values())
        feas = all(v[m]["feasible"] == "True" for v in per.values())
        body.append([m, o["n"], f"{o['mean']:.4f}", f"{o['median']:.4f}", f"{o['min']:.4f}", f"{o['max']:.4f}",
                     f"{t['median']:.1f}", f"{it['median']:.0f}", fb, "yes" if feas else "NO"])
    text = c.md_table(["method", "layouts", "mean", "median", "min", "max", "median time [s]",
                       "median iters", "fallback steps", "all feasible"], body)
    wl = []
    for a, b in (("nonconvex", "sca"), ("nonconvex", "sca_kmeans"), ("sca_kmeans", "sca"),
                 ("hybrid", "sca"), ("nonconvex", "hybrid"), ("sca_portfolio", "sca"),
                 ("sca_portfolio", "sca_kmeans"), ("sca_portfolio", "nonconvex"), ("sca_portfolio", "hybrid"),
                 ("sca_joint", "sca_portfolio"), ("sca_joint", "nonconvex"), ("sca_joint", "hybrid")):
        w, l, t = _wins(per, a, b)
        wl.append([f"{a} vs {b}", w, l, t])
    text += "\n" + c.md_table(["pair", "wins", "losses", f"ties (within {TIE:g} relative)"], wl)
    gains = [c.fnum(v["hybrid"], "objective") / c.fnum(v["sca"], "objective") - 1 for v in per.values()]
    g = c.stats(gains)
    text += (f"\nPolish gain (hybrid / sca - 1): mean {100 * g['mean']:.3f} %, median {100 * g['median']:.3f} %, "
             f"max {100 * g['max']:.3f} %.\n")
    return text


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
