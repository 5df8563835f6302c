"""Max-min rate against the period T for M = 1, 2, 3 (seed Figs. 6, 8, 11; [23] Figs. 5, 8).

Methods: static hovering, circular ([23]'s circle packing), sca with and without power control,
nonconvex (the seed's direct BCD from K-means + GA, its NLPs by IPOPT) and hybrid, averaged over random
layouts (K = 6, 2 km square, N = 2T; 4 layouts for M = 1, 2 and 2 for M = 3), with the spread (min-max band) and the upper bound
min(M, K)/K * log2(1 + P_max beta0 / (H^2 sigma^2)). For M = 1 the periods go up to 800 s.

    python -m studies.rate_vs_period [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations


from studies import _common as c

NAME = "rate_vs_period"
METHODS = [("static", True), ("circular", True), ("sca", True), ("sca", False),
           ("nonconvex", True), ("hybrid", True)]
COLOURS = {"static": "tab:gray", "circular": "tab:olive", "sca (pc)": "tab:blue",
           "sca (full power)": "tab:cyan", "nonconvex": "tab:red", "hybrid": "tab:purple"}


def settings(quick):
    if quick:
        return {"layouts": {1: 1, 2: 1}, "uavs": [1, 2], "periods": {1: [20, 40], 2: [20, 40]},
                "long_periods_m1": [], "max_iter": 6, "nonconvex_max_iter": 3, "nonconvex_time_limit": 60.0}
    # M = 3 on two layouts only: its nonconvex and hybrid runs take minutes each
    return {"layouts": {1: 4, 2: 4, 3: 2}, "uavs": [1, 2, 3], "periods": {m: [30, 90, 210] for m in (1, 2, 3)},
            "long_periods_m1": [400, 800], "max_iter": 40, "nonconvex_max_iter": 12,
            "nonconvex_time_limit": 120.0}


def cases(quick):
    s = settings(quick)
    out = []
    for m in s["uavs"]:
        for t in s["periods"][m]:
            for lay in range(s["layouts"][m]):
                for meth, pc in METHODS:
                    if m == 1 and not pc:
                        continue  # one UAV: full power is optimal, the two schemes coincide
                    nc = meth == "nonconvex"
                    out.append(c.case(lay, 6, m, float(t), meth, power_control=pc,
                                      max_iter=s["nonconvex_max_iter"] if nc else s["max_iter"],
                                      options={"time_limit": s["nonconvex_time_limit"]} if nc else {}))
        if m == 1:
            for t in s["long_periods_m1"]:
                for lay in range(s["layouts"][1]):
                    for meth in ("static", "circular", "sca"):
                        out.append(c.case(lay, 6, 1, float(t), meth, max_iter=s["max_iter"]))
    return out, s


def plot(rows, out_dir):
    uavs = sorted({int(r["n_uavs"]) for r in rows})
    fig, axes = c.figure(1, len(uavs), size=(5.2, 4.0))
    for ax, m in zip(axes[0], uavs):
        sub = [r for r in rows if int(r["n_uavs"]) == m]
        for lab, rs in sorted(c.group(sub, c.label).items()):
            by_t = c.group(rs, "period")
            ts = sorted(by_t, key=lambda x: float(x[0]))
            st = [c.stats([c.fnum(r, "objective") for r in by_t[t]]) for t in ts]
            x = [float(t[0]) for t in ts]
            ax.plot(x, [s["mean"] for s in st], "o-", ms=3, label=lab[0], color=COLOURS.get(lab[0]))
            ax.fill_between(x, [s["min"] for s in st], [s["max"] for s in st], alpha=0.12,
                            color=COLOURS.get(lab[0]))
        ub = sorted({(float(r["period"]), c.fnum(r, "upper_bound")) for r in sub})
        ax.plot([u[0] for u in ub], [u[1] for u in ub], "k--", lw=1, label="upper bound")
        ax.set_title(f"M = {m}")
        ax.set_xlabel("period T [s]")
        ax.set_ylabel("max-min rate [bps/Hz]")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7)  # the panel with every method (M = 1 has no full-power curve)
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for (m, t, lab), rs in sorted(c.group(rows, "n_uavs", "period", c.label).items(),
                                  key=lambda kv: (int(kv[0][0]), float(kv[0][1]), kv[0][2])):
        s = c.stats([c.fnum(r, "objective") for r in rs])
        it = c.stats([c.fnum(r, "iterations") for r in rs])
        tm = c.stats([c.fnum(r, "time_s") for r in rs])
        feas = all(r["feasible"] == "True" for r in rs)
        body.append([m, f"{float(t):g}", lab, s["n"], f"{s['mean']:.4f}", f"{s['min']:.4f}", f"{s['max']:.4f}",
                     f"{it['median']:.0f}", f"{tm['median']:.1f}", "yes" if feas else "NO",
                     f"{c.fnum(rs[0], 'upper_bound'):.4f}"])
    return c.md_table(["M", "T [s]", "method", "layouts", "mean", "min", "max", "median iters",
                       "median time [s]", "all feasible", "upper bound"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
