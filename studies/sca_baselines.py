"""Max-min rate of static, circular and sca (with and without power control) on random layouts,
for both SCA backends (Clarabel, OSQP): the numbers of the SCA issue, beside [23]'s 1.8434
(power control) and 1.5947 (full power) for M = 2, T = 90 s.

Layouts: K = 6 users uniform in a 2 km square (seed = layout index), MODEL.md defaults, N = 2T.

    python -m studies.sca_baselines [--quick] [--scheduler ADDRESS] [--workers N]
                                    [--layouts 20] [--uavs 1,2,3] [--periods 60,90,210]
"""
from __future__ import annotations

import os

from studies import _common as c

NAME = "sca_baselines"
COLOURS = {}


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [1, 2], "periods": [20.0], "backends": ["clarabel", "osqp"], "max_iter": 5}
    env = os.environ.get
    return {"layouts": int(env("SCA_BASELINES_LAYOUTS", 20)),
            "uavs": [int(x) for x in env("SCA_BASELINES_UAVS", "1,2,3").split(",")],
            "periods": [float(x) for x in env("SCA_BASELINES_PERIODS", "60,90,210").split(",")],
            "backends": ["clarabel", "osqp"], "max_iter": 60}


def cases(quick):
    s = settings(quick)
    out = []
    for m in s["uavs"]:
        for t in s["periods"]:
            for lay in range(s["layouts"]):
                out.append(c.case(lay, 6, m, t, "static", max_iter=s["max_iter"]))
                out.append(c.case(lay, 6, m, t, "circular", max_iter=s["max_iter"]))
                for be in s["backends"]:
                    for pc in ((True, False) if m > 1 else (True,)):
                        out.append(c.case(lay, 6, m, t, "sca", backend=be, power_control=pc, max_iter=s["max_iter"]))
    return out, s


def _label(r):
    lab = c.label(r)
    return lab + (f" [{r['backend']}]" if r["method"] == "sca" else "")


def plot(rows, out_dir):
    keys = sorted({(int(r["n_uavs"]), float(r["period"])) for r in rows})
    labels = sorted({_label(r) for r in rows})
    fig, axes = c.figure(1, 1, size=(max(6.0, 1.2 * len(keys)), 4.2))
    ax = axes[0][0]
    w = 0.8 / len(labels)
    for j, lab in enumerate(labels):
        data = [[c.fnum(r, "objective") for r in rows if (int(r["n_uavs"]), float(r["period"])) == k
                 and _label(r) == lab] for k in keys]
        pos = [i + j * w for i in range(len(keys))]
        ax.boxplot([d if d else [float("nan")] for d in data], positions=pos, widths=w * 0.9,
                   patch_artist=True, boxprops={"facecolor": f"C{j}"}, manage_ticks=False)
        ax.plot([], [], "s", color=f"C{j}", label=lab)
    ax.set_xticks([i + 0.4 - w / 2 for i in range(len(keys))], [f"M={m}\nT={t:g}" for m, t in keys])
    ax.set_ylabel("max-min rate [bps/Hz]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for (m, t, lab), rs in sorted(c.group(rows, "n_uavs", "period", _label).items(),
                                  key=lambda kv: (int(kv[0][0]), float(kv[0][1]), kv[0][2])):
        s = c.stats([c.fnum(r, "objective") for r in rs])
        it = c.stats([c.fnum(r, "iterations") for r in rs])
        tm = c.stats([c.fnum(r, "time_s") for r in rs])
        fb = sum(int(float(r["fallback_steps"] or 0)) for r in rs)
        body.append([m, f"{float(t):g}", lab, s["n"], f"{s['median']:.4f}", f"{s['min']:.4f}", f"{s['max']:.4f}",
                     f"{it['median']:.0f}", f"{tm['median']:.1f}", fb,
                     "yes" if all(r["feasible"] == "True" for r in rs) else "NO"])
    return c.md_table(["M", "T [s]", "method", "layouts", "median", "min", "max", "median iters",
                       "median time [s]", "fallback steps", "all feasible"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
