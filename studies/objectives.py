"""What the three objectives produce on the same layouts: max-min (``min``), mean rate
(``mean``) and proportional fairness (``pf``), all by sca with power control.

Per layout (K = 6, T = 60 s, M = 1 and 2): the minimum, mean and maximum user rate and Jain's
fairness index. With M = 1 the mean objective is maximised by hovering above any single user
(the README's Model section: 1.6612 bps/Hz for the defaults, whatever the layout), which leaves the other users
with little: the table shows that degeneracy and its cost in fairness. Every objective is run
from the default start (circles); ``mean`` is also run with ``init="best"`` (every
initialisation, the best result kept, which includes hovering above a user), since from circles
BCD can stop at a local optimum below the degenerate one.

    python -m studies.objectives [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import numpy as np

from studies import _common as c

NAME = "objectives"
OBJECTIVES = ("min", "mean", "pf")
# (label, objective, init): every objective from the default start, and mean from every start
VARIANTS = tuple((o, o, None) for o in OBJECTIVES) + (("mean, init best", "mean", "best"),)


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [1, 2], "period": 20.0, "max_iter": 5}
    return {"layouts": 6, "uavs": [1, 2], "period": 60.0, "max_iter": 40}


def cases(quick):
    s = settings(quick)
    out = [c.case(lay, 6, m, s["period"], "sca", objective=o, init=init, max_iter=s["max_iter"])
           for lay in range(s["layouts"]) for m in s["uavs"] for _, o, init in VARIANTS]
    return out, s


def _variant(row):
    init = "best" if row["init"] == "best" else None
    return next(lab for lab, o, i in VARIANTS if o == row["objective_name"] and i == init)


def plot(rows, out_dir):
    ms = sorted({int(r["n_uavs"]) for r in rows})
    fig, axes = c.figure(1, len(ms), size=(5.0, 4.0))
    keys = (("rate_min", "min rate"), ("rate_mean", "mean rate"), ("rate_max", "max rate"), ("jain_index", "Jain index"))
    labels = [v[0] for v in VARIANTS]
    width = 0.8 / len(labels)
    for ax, m in zip(axes[0], ms):
        x = np.arange(len(keys))
        for j, o in enumerate(labels):
            rs = [r for r in rows if int(r["n_uavs"]) == m and _variant(r) == o]
            if not rs:
                continue
            st = [c.stats([c.fnum(r, k) for r in rs]) for k, _ in keys]
            ax.bar(x + j * width, [s["mean"] for s in st], width, yerr=[s["std"] for s in st], label=f"objective {o}")
        ax.set_xticks(x + width * (len(labels) - 1) / 2, [k[1] for k in keys])
        ax.set_title(f"M = {m}")
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("bps/Hz (Jain index: 0-1)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for m in sorted({int(r["n_uavs"]) for r in rows}):
        for o in (v[0] for v in VARIANTS):
            rs = [r for r in rows if int(r["n_uavs"]) == m and _variant(r) == o]
            if not rs:
                continue
            st = {k: c.stats([c.fnum(r, k) for r in rs]) for k in ("rate_min", "rate_mean", "rate_max", "jain_index")}
            body.append([m, o, len(rs)] + [f"{st[k]['mean']:.4f}" for k in ("rate_min", "rate_mean", "rate_max", "jain_index")])
    return c.md_table(["M", "objective", "layouts", "min rate", "mean rate", "max rate", "Jain index"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
