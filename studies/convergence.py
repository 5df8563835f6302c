"""Objective against BCD iteration for each method ([23] Fig. 7).

One layout, K = 6, T = 90 s, M = 2 and 3: sca (Clarabel, with and without power control),
sca with the OSQP backend, nonconvex and hybrid. Drawn from the ``history`` column (the true
max-min rate after each iteration; iteration 0 is the initial point).

    python -m studies.convergence [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

from studies import _common as c

NAME = "convergence"
VARIANTS = (("sca (pc)", dict(method="sca")), ("sca (full power)", dict(method="sca", power_control=False)),
            ("sca osqp", dict(method="sca", backend="osqp")), ("nonconvex", dict(method="nonconvex")),
            ("hybrid", dict(method="hybrid")))
LAYOUT = 3


def settings(quick):
    if quick:
        return {"uavs": [2], "period": 20.0, "max_iter": 5, "nonconvex_max_iter": 3, "layout": LAYOUT}
    return {"uavs": [2, 3], "period": 90.0, "max_iter": 60, "nonconvex_max_iter": 20, "layout": LAYOUT}


def cases(quick):
    s = settings(quick)
    out = []
    for m in s["uavs"]:
        for name, kw in VARIANTS:
            it = s["nonconvex_max_iter"] if kw["method"] == "nonconvex" else s["max_iter"]
            out.append(c.case(s["layout"], 6, m, s["period"], max_iter=it, tags={"variant": name}, **kw))
    return out, s


def plot(rows, out_dir):
    ms = sorted({int(r["n_uavs"]) for r in rows})
    fig, axes = c.figure(1, len(ms), size=(5.2, 4.0))
    for ax, m in zip(axes[0], ms):
        for r in rows:
            if int(r["n_uavs"]) == m and r["history"]:
                y = c.history(r)
                # hybrid follows sca (pc) until its polish: dashed, so both stay visible
                ax.plot(range(len(y)), y, "o--" if r["variant"] == "hybrid" else ".-",
                        ms=3, mfc="none" if r["variant"] == "hybrid" else None, label=r["variant"])
        c.iteration_axis(ax, f"M = {m}, T = {float(rows[0]['period']):g} s")
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for r in sorted(rows, key=lambda r: (int(r["n_uavs"]), r["variant"])):
        y = c.history(r) if r["history"] else []
        body.append([r["n_uavs"], r["variant"], f"{y[0]:.4f}" if y else "", f"{float(r['objective']):.4f}",
                     r["iterations"], f"{float(r['time_s']):.1f}", r["fallback_steps"]])
    return c.md_table(["M", "method", "initial", "final", "iterations", "time [s]", "fallback steps"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
