"""What the 60-iteration cap of ``sca_baselines`` costs at T = 210 s.

At T = 210 s (N = 420) sca with Clarabel often stops at the 60-iteration cap of
``sca_baselines`` (power control: 9 of 20 layouts at M = 2, 14 at M = 3). Here the same cases
(layouts 0-5, K = 6, max-min, power control, from circles) run with a cap of 150. The BCD is
deterministic and the cap changes nothing before it is reached, so the objective after 60
iterations of this run is the capped result; the table gives it beside the final one, the
iterations needed and the gain.

    python -m studies.iteration_cap [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import numpy as np

from studies import _common as c

NAME = "iteration_cap"
CAP = 60  # the cap of sca_baselines


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [2], "period": 10.0, "max_iter": 8, "cap": 3}
    return {"layouts": 6, "uavs": [2, 3], "period": 210.0, "max_iter": 150, "cap": CAP}


def cases(quick):
    s = settings(quick)
    out = [c.case(lay, 6, m, s["period"], "sca", max_iter=s["max_iter"], tags={"cap": s["cap"]})
           for m in s["uavs"] for lay in range(s["layouts"])]
    return out, s


def _at(curve, i):
    return curve[min(i, len(curve) - 1)]


def plot(rows, out_dir):
    ms = sorted({int(r["n_uavs"]) for r in rows})
    fig, axes = c.figure(1, len(ms), size=(5.2, 4.0))
    for ax, m in zip(axes[0], ms):
        rs = sorted((r for r in rows if int(r["n_uavs"]) == m), key=lambda r: int(r["layout"]))
        for r in rs:
            y = c.history(r)
            ax.plot(range(len(y)), y, lw=1, label=f"layout {r['layout']}")
        cap = int(rs[0]["cap"])
        ax.axvline(cap, color="k", ls=":", lw=1, label=f"cap of sca_baselines ({cap})")
        c.iteration_axis(ax, f"M = {m}, T = {float(rs[0]['period']):g} s")
    fig.tight_layout()
    return fig


def table(rows):
    body = []
    for m in sorted({int(r["n_uavs"]) for r in rows}):
        rs = sorted((r for r in rows if int(r["n_uavs"]) == m), key=lambda r: int(r["layout"]))
        gains = []
        for r in rs:
            y, cap = c.history(r), int(r["cap"])
            gain = y[-1] / _at(y, cap) - 1
            gains.append(gain)
            body.append([m, r["layout"], f"{_at(y, cap):.4f}", f"{y[-1]:.4f}", r["iterations"],
                         f"{100 * gain:.2f} %", f"{float(r['time_s']):.1f}"])
        body.append([m, "mean", "", "", "", f"{100 * np.mean(gains):.2f} %", ""])
    return c.md_table(["M", "layout", "after the cap", "final", "iterations", "gain", "time [s]"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
