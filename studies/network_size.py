"""Larger networks (the seed's future work): max-min rate and run time against the number of UAVs.

K = 50 users uniform in a 2 km square, M = 1..10, T = 200 s (N = 400), 5 layouts; methods static
hovering, circular ([23]'s circle packing) and sca as ``uavcvx.solve`` runs it by default (the
raced portfolio, the joint trajectory-power step), each with the schedule (and, M > 1, power)
optimised; with the upper bound min(M, K)/K * log2(1 + P_max beta0 / (H^2 sigma^2)). sca runs
with the package's defaults, which depend on the size (``uavcvx.bcd.scale_defaults``): from
M K N = 40 000 links on (M >= 2 here) the trajectory and power steps are first taken on every
4th slot (``coarsen=4``), with hand-over trials in that coarse run (``handovers="coarse"``), and
from 200 000 (M = 10) the trajectory block uses the second-order-cone interference bound.
``--bound exp|soc`` names the trajectory bound for every M instead (part of each sca case's
identity, so such a run keeps its own rows).

    python -m studies.network_size [--quick] [--workers N] [--bound exp|soc]
    python -m studies.network_size --versus-earlier [CSV]   # the sca rows against EARLIER's (or CSV's), per M
"""
from __future__ import annotations

import statistics as st
import sys

from studies import _common as c

NAME = "network_size"
METHODS = ("static", "circular", "sca")
COLOURS = {"static": "tab:gray", "circular": "tab:olive", "sca (portfolio)": "tab:blue"}
#: sca's trajectory bound in this study's cases (``--bound``; None: the package's default for
#: the size; part of each case's identity)
BOUND = None


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [1, 2], "users": 8, "period": 20.0, "max_iter": 4}
    return {"layouts": 5, "uavs": list(range(1, 11)), "users": 50, "period": 200.0, "max_iter": 60}


def cases(quick):
    s = settings(quick)
    out = []
    for m in s["uavs"]:  # cheap sizes first, so a run cut short leaves whole small-M cells
        for lay in range(s["layouts"]):
            for meth in METHODS:
                kw = {"max_iter": s["max_iter"]}
                if meth == "sca":
                    kw["init"] = "portfolio"
                    kw["options"] = {"joint_step": None}  # the package's default steps
                    if BOUND is not None:
                        kw["options"]["trajectory_bound"] = BOUND
                out.append(c.case(lay, s["users"], m, s["period"], meth, **kw))
    return out, s


def plot(rows, out_dir):
    fig, axes = c.figure(1, 2, size=(5.4, 4.0))
    ax, axt = axes[0]
    for lab, rs in sorted(c.group(rows, c.label).items()):
        by_m = c.group(rs, "n_uavs")
        ms = sorted(by_m, key=lambda x: int(x[0]))
        x = [int(m[0]) for m in ms]
        st = [c.stats([c.fnum(r, "objective") for r in by_m[m]]) for m in ms]
        tm = [c.stats([c.fnum(r, "time_s") for r in by_m[m]]) for m in ms]
        col = COLOURS.get(lab[0])
        ax.plot(x, [s_["mean"] for s_ in st], "o-", ms=3, label=lab[0], color=col)
        ax.fill_between(x, [s_["min"] for s_ in st], [s_["max"] for s_ in st], alpha=0.12, color=col)
        axt.semilogy(x, [t["median"] for t in tm], "o-", ms=3, label=lab[0], color=col)
    ub = sorted({(int(r["n_uavs"]), c.fnum(r, "upper_bound")) for r in rows})
    ax.plot([u[0] for u in ub], [u[1] for u in ub], "k--", lw=1, label="upper bound")
    ax.set_xlabel("UAVs M")
    ax.set_ylabel("max-min rate [bps/Hz]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    axt.set_xlabel("UAVs M")
    axt.set_ylabel("median run time [s]")
    axt.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for (m, lab), rs in sorted(c.group(rows, "n_uavs", c.label).items(), key=lambda kv: (int(kv[0][0]), kv[0][1])):
        s = c.stats([c.fnum(r, "objective") for r in rs])
        it = c.stats([c.fnum(r, "iterations") for r in rs])
        tm = c.stats([c.fnum(r, "time_s") for r in rs])
        feas = all(r["feasible"] == "True" for r in rs)
        body.append([m, lab, s["n"], f"{s['mean']:.4f}", f"{s['min']:.4f}", f"{s['max']:.4f}",
                     f"{it['median']:.0f}", f"{tm['median']:.1f}", "yes" if feas else "NO",
                     f"{c.fnum(rs[0], 'upper_bound'):.4f}"])
    return c.md_table(["M", "method", "layouts", "mean", "min", "max", "median iters", "median time [s]",
                       "all feasible", "upper bound"], body)


#: the sca rows made before the study ran the package's defaults ([23]'s steps, exp, coarsen=1)
EARLIER = c.RESULTS / "network_size_exp_coarsen1.csv"


def versus_earlier(rows, earlier):
    """Per M, this study's sca rows against ``earlier``'s on the same layouts: the objective's
    relative difference (median, range, how many higher and lower than 1e-4) and the time ratio.
    Returns the printed lines."""
    old = {(r["n_uavs"], r["layout"]): r for r in earlier if r["method"] == "sca"}
    by_m = {}
    for r in rows:
        o = old.get((r["n_uavs"], r["layout"]))
        if r["method"] == "sca" and o is not None:
            by_m.setdefault(int(r["n_uavs"]), []).append(
                (c.fnum(r, "objective") / c.fnum(o, "objective") - 1, c.fnum(r, "time_s") / c.fnum(o, "time_s")))
    lines, every = [], []
    for m, v in sorted(by_m.items()):
        g, t = [x[0] for x in v], [x[1] for x in v]
        every += g
        lines.append(f"M = {m}: {len(v)} layouts, objective {100 * st.median(g):+.2f} % median "
                     f"[{100 * min(g):+.2f}, {100 * max(g):+.2f}], higher {sum(x > 1e-4 for x in g)}, "
                     f"lower {sum(x < -1e-4 for x in g)}; time ratio {st.median(t):.2f} median "
                     f"[{min(t):.2f}, {max(t):.2f}]")
    if every:
        lines.append(f"all: {len(every)} layouts, higher {sum(x > 1e-4 for x in every)}, lower "
                     f"{sum(x < -1e-4 for x in every)}, median {100 * st.median(every):+.2f} %")
    return lines


if __name__ == "__main__":
    if "--versus-earlier" in sys.argv:  # optionally followed by the earlier rows' CSV
        from pathlib import Path

        from uavcvx.sweep import read_rows
        i = sys.argv.index("--versus-earlier")
        given = sys.argv[i + 1:i + 2]
        earlier = Path(given[0]) if given and not given[0].startswith("-") else EARLIER
        print("\n".join(versus_earlier(read_rows(c.RESULTS / f"{NAME}.csv"), read_rows(earlier))))
        sys.exit(0)
    if "--bound" in sys.argv:
        i = sys.argv.index("--bound")
        BOUND = sys.argv[i + 1]
        del sys.argv[i:i + 2]
    sys.exit(c.main(sys.modules[__name__]))
