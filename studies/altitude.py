"""3-D flight: a fixed altitude against one optimised in [50, 500] m, under free space and the four
probabilistic line-of-sight environments (suburban, urban, dense urban, high-rise).

K = 6 users, M = 1, 2, 3 UAVs, T = 90 s, 10 random layouts; every channel with the altitude fixed
at 100, 200 or 300 m, or optimised per UAV and slot in [50, 500] m (v_climb = 5 m/s). All by sca
from the seed's K-means + GA start (one start per case, to keep the 600 runs affordable; the
default portfolio would race four). Under free space sca uses [23]'s bound in (q, h); under the
LoS channels the linearised trust-region model of the exact rates (the README's Model section).

Figures: the max-min rate per environment and altitude setting (one panel per M); UAV 1's
optimised altitude over the period (layout 0, M = 2); the mean elevation angle of the served
links with the optimised altitude, per environment, beside the hover optimum (the elevation
that maximises a hovering UAV's gain, argmax_theta cos^2(theta) F(theta), the same at every
distance).

    python -m studies.altitude [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import numpy as np

from studies import _common as c

NAME = "altitude"
CHANNELS = ("free-space", "suburban", "urban", "dense-urban", "high-rise")
FIXED = (100.0, 200.0, 300.0)
RANGE = (50.0, 500.0)


def settings(quick):
    if quick:
        return {"layouts": 1, "uavs": [1, 2], "period": 20.0, "max_iter": 4, "channels": ("free-space", "urban"),
                "fixed": (100.0,)}
    return {"layouts": 10, "uavs": [1, 2, 3], "period": 90.0, "max_iter": 60, "channels": CHANNELS, "fixed": FIXED}


def _setting(alt):
    return "optimised" if isinstance(alt, (list, tuple)) else f"H = {alt:g} m"


def cases(quick):
    s = settings(quick)
    out = []
    for lay in range(s["layouts"]):
        for m in s["uavs"]:
            for ch in s["channels"]:
                for alt in tuple(s["fixed"]) + (RANGE,):
                    fields = {"altitude": list(alt) if isinstance(alt, tuple) else alt}
                    if ch != "free-space":
                        fields["channel"] = ch
                    sc = c.layout(lay, 6, m, s["period"], **fields)
                    out.append(c.Case(scenario=sc, method="sca", init="kmeans", max_iter=s["max_iter"],
                                      tags={"layout": lay, "channel": ch, "setting": _setting(alt)}))
    return out, s


def hover_elevation(channel):
    """The elevation angle [deg] that maximises a hovering UAV's gain: g is proportional to
    cos^2(theta) F(theta) / r^2 at horizontal distance r, so the optimum does not depend on r
    (the elevation floor aside). 0 for free space (the lowest altitude is best)."""
    import uavcvx

    if channel == "free-space":
        return 0.0
    ch = uavcvx.channels.get_channel(channel, beta0=1e-6)
    theta = np.linspace(0.01, 89.9, 89891)
    r = 1000.0
    h = r * np.tan(np.radians(theta))
    return float(theta[np.argmax(ch.gain(h, r**2))])


def _settings_of(rows):
    fixed = sorted({r["setting"] for r in rows if r["setting"] != "optimised"},
                   key=lambda s: float(s.split("=")[1].split()[0]))
    return fixed + ["optimised"]


def plot(rows, out_dir):
    ms = sorted({int(r["n_uavs"]) for r in rows})
    chans = [ch for ch in CHANNELS if any(r["channel"] == ch for r in rows)]
    sets = _settings_of(rows)
    fig, axes = c.figure(2, max(len(ms), 2), size=(5.2, 3.8))
    width = 0.8 / len(sets)
    for ax, m in zip(axes[0], ms):
        x = np.arange(len(chans))
        for j, st in enumerate(sets):
            vals = [c.stats([c.fnum(r, "objective") for r in rows
                             if int(r["n_uavs"]) == m and r["channel"] == ch and r["setting"] == st]) for ch in chans]
            ax.bar(x + j * width, [v["mean"] for v in vals], width, yerr=[v["std"] for v in vals], label=st)
        ax.set_xticks(x + width * (len(sets) - 1) / 2, chans, fontsize=8)
        ax.set_title(f"M = {m}: max-min rate (mean, std over layouts)")
        ax.set_ylabel("bps/Hz")
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7)
    for ax in axes[0][len(ms):]:
        ax.axis("off")
    ax = axes[1][0]
    m_prof = 2 if 2 in ms else ms[0]
    for ch in chans:
        rs = [r for r in rows if r["channel"] == ch and r["setting"] == "optimised" and int(r["n_uavs"]) == m_prof
              and r["layout"] == "0" and r.get("altitude_profile")]
        if rs:
            prof = [float(v) for v in rs[0]["altitude_profile"].split(";")]
            ax.plot(np.linspace(0, 1, len(prof)), prof, marker=".", label=ch)
    ax.set_title(f"optimised altitude of UAV 1 (layout 0, M = {m_prof})")
    ax.set_xlabel("time / period")
    ax.set_ylabel("altitude [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[1][1]
    x = np.arange(len(chans))
    for j, m in enumerate(ms):
        el = [c.stats([c.fnum(r, "elevation_mean") for r in rows if r["channel"] == ch and r["setting"] == "optimised"
                       and int(r["n_uavs"]) == m]) for ch in chans]
        ax.bar(x + j * 0.8 / (len(ms) + 1), [e["mean"] for e in el], 0.8 / (len(ms) + 1), label=f"optimised, M = {m}")
    ax.bar(x + len(ms) * 0.8 / (len(ms) + 1), [hover_elevation(ch) for ch in chans], 0.8 / (len(ms) + 1),
           color="k", alpha=0.5, label="hover optimum")
    ax.set_xticks(x + 0.4 - 0.4 / (len(ms) + 1), chans, fontsize=8)
    ax.set_title("mean elevation angle of the served links")
    ax.set_ylabel("degrees")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    for ax in axes[1][2:]:
        ax.axis("off")
    fig.tight_layout()
    return fig


def table(rows):
    sets = _settings_of(rows)
    body = []
    for m in sorted({int(r["n_uavs"]) for r in rows}):
        for ch in [ch for ch in CHANNELS if any(r["channel"] == ch for r in rows)]:
            cell = [r for r in rows if int(r["n_uavs"]) == m and r["channel"] == ch]
            by = {st: {r["layout"]: c.fnum(r, "objective") for r in cell if r["setting"] == st} for st in sets}
            med = [c.stats(list(by[st].values()))["median"] for st in sets]
            lays = sorted(set.intersection(*[set(v) for v in by.values()])) if by else []
            best_fixed = [max(by[st][lay] for st in sets[:-1]) for lay in lays]
            w, lo, t = c.wins([(by["optimised"][lay], bf) for lay, bf in zip(lays, best_fixed)], 1e-3)
            opt = [r for r in cell if r["setting"] == "optimised"]
            alt = c.stats([c.fnum(r, "altitude_mean") for r in opt])["median"]
            el = c.stats([c.fnum(r, "elevation_mean") for r in opt])["median"]
            body.append([m, ch, len(lays)] + [f"{v:.4f}" for v in med] + [f"{w}/{lo}/{t}", f"{alt:.0f}", f"{el:.1f}",
                                                                          f"{hover_elevation(ch):.1f}"])
    head = ["M", "channel", "layouts"] + [f"median, {st}" for st in sets] + [
        "optimised vs best fixed (win/loss/tie, 0.1 %)", "median altitude [m]", "median elevation [deg]",
        "hover optimum [deg]"]
    return c.md_table(head, body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
