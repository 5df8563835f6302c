"""Initial trajectories: circle packing ([23]) against K-means + GA tour and K-means without the
GA (each cluster's users visited in random order), each followed by sca and by nonconvex (seed Figs. 5, 12a/b).

Per layout (K = 6, M = 2, T = 60 s): the max-min rate of the initial point (schedule and power
optimised on it) and after each method.

    python -m studies.initialisation [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import numpy as np

from studies import _common as c

NAME = "initialisation"
INITS = ("circle", "kmeans", "kmeans_noga")
METHODS = ("sca", "nonconvex")


def settings(quick):
    if quick:
        return {"layouts": 1, "n_uavs": 2, "period": 20.0, "max_iter": 4, "nonconvex_max_iter": 2,
                "time_limit": 60.0}
    return {"layouts": 5, "n_uavs": 2, "period": 60.0, "max_iter": 40, "nonconvex_max_iter": 12,
            "time_limit": 180.0}


def cases(quick):
    s = settings(quick)
    out = []
    for lay in range(s["layouts"]):
        for init in INITS:
            for meth in METHODS:
                it = s["nonconvex_max_iter"] if meth == "nonconvex" else s["max_iter"]
                out.append(c.case(lay, 6, s["n_uavs"], s["period"], meth, init=init, max_iter=it,
                                  options={"time_limit": s["time_limit"]}))
    return out, s


def plot(rows, out_dir):
    fig, axes = c.figure(1, 1, size=(7.0, 4.2))
    ax = axes[0][0]
    width = 0.8 / (len(METHODS) + 1)
    x = np.arange(len(INITS))
    init_obj = [c.stats([c.fnum(r, "initial_objective") for r in rows if r["init"] == i and r["method"] == "sca"])
                for i in INITS]
    ax.bar(x, [s["mean"] for s in init_obj], width, yerr=[s["std"] for s in init_obj], label="initial point",
           color="tab:gray")
    for j, m in enumerate(METHODS):
        st = [c.stats([c.fnum(r, "objective") for r in rows if r["init"] == i and r["method"] == m]) for i in INITS]
        ax.bar(x + (j + 1) * width, [s["mean"] for s in st], width, yerr=[s["std"] for s in st], label=m)
    ax.set_xticks(x + width * len(METHODS) / 2, INITS)
    ax.set_ylabel("max-min rate [bps/Hz] (mean, std over layouts)")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for i in INITS:
        for m in METHODS:
            rs = [r for r in rows if r["init"] == i and r["method"] == m]
            s0 = c.stats([c.fnum(r, "initial_objective") for r in rs])
            s1 = c.stats([c.fnum(r, "objective") for r in rs])
            t = c.stats([c.fnum(r, "time_s") for r in rs])
            body.append([i, m, s1["n"], f"{s0['mean']:.4f}", f"{s1['mean']:.4f}", f"{s1['min']:.4f}",
                         f"{s1['max']:.4f}", f"{t['median']:.1f}"])
    return c.md_table(["init", "method", "layouts", "initial mean", "final mean", "final min", "final max",
                       "median time [s]"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
