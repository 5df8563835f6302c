"""The papers' trajectory figures for one layout: M = 1, 2, 3; T = 60, 90, 210 s; K = 6 and 10.

Each panel shows the users, the SCA trajectories (power control, max-min objective) and their
hover points (slots where a UAV moves slower than 10% of V_max); a second figure shows each UAV's
transmit power over the period for M = 2 and 3 ([23] Figs. 3, 4, 6; seed Figs. 7, 9, 10). The
positions and powers are written to ``trajectories_points.csv`` (one row per UAV and slot), and
the figures are drawn from the two CSVs.

    python -m studies.trajectories [--quick] [--scheduler ADDRESS] [--workers N]
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import uavcvx
from studies import _common as c

NAME = "trajectories"
SAVE_SOLUTIONS = True
LAYOUT = 3
HOVER = 0.1  # fraction of V_max below which a slot counts as hovering


def settings(quick):
    if quick:
        return {"uavs": [1, 2], "periods": [20.0], "users": [6], "max_iter": 5, "layout": LAYOUT}
    return {"uavs": [1, 2, 3], "periods": [60.0, 90.0, 210.0], "users": [6, 10], "max_iter": 40,
            "layout": LAYOUT}


def cases(quick):
    s = settings(quick)
    out = [c.case(s["layout"], k, m, t, "sca", max_iter=s["max_iter"])
           for k in s["users"] for m in s["uavs"] for t in s["periods"]]
    return out, s


def after_sweep(rows, out_dir):
    """Write the per-slot positions and powers of each case to ``trajectories_points.csv``."""
    sdir = Path(out_dir) / f"{NAME}_solutions"
    lines = []
    for r in rows:
        path = sdir / f"{r['case_id']}.json"
        if not path.exists():
            continue
        sol = uavcvx.Solution.load(path)
        for m in range(sol.trajectory.shape[0]):
            for n in range(sol.trajectory.shape[1]):
                lines.append([r["case_id"], m, n, f"{sol.trajectory[m, n, 0]:.3f}",
                              f"{sol.trajectory[m, n, 1]:.3f}", f"{sol.power[m, n]:.6g}"])
    users = {}
    for r in rows:
        sc = uavcvx.Scenario.from_dict(c.layout(int(r["layout"]), int(r["n_users"]), int(r["n_uavs"]),
                                                float(r["period"])))
        users[r["case_id"]] = sc.users
    with open(Path(out_dir) / f"{NAME}_points.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["case_id", "uav", "slot", "x", "y", "power"])
        w.writerows(lines)
        for cid, u in users.items():  # users as uav = -1
            for k, (x, y) in enumerate(u):
                w.writerow([cid, -1, k, f"{x:.3f}", f"{y:.3f}", ""])


def _points(out_dir):
    pts = {}
    with open(Path(out_dir) / f"{NAME}_points.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            pts.setdefault(r["case_id"], []).append(r)
    return pts


def plot(rows, out_dir):
    pts = _points(out_dir)
    ks = sorted({int(r["n_users"]) for r in rows})
    ms = sorted({int(r["n_uavs"]) for r in rows})
    ts = sorted({float(r["period"]) for r in rows})
    fig, axes = c.figure(len(ks) * len(ms), len(ts), size=(3.4, 3.4))
    colours = ["tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple"]
    for r in rows:
        i = ks.index(int(r["n_users"])) * len(ms) + ms.index(int(r["n_uavs"]))
        ax = axes[i][ts.index(float(r["period"]))]
        p = pts.get(r["case_id"], [])
        u = np.array([[float(x["x"]), float(x["y"])] for x in p if x["uav"] == "-1"])
        if u.size:
            ax.plot(u[:, 0], u[:, 1], "k^", ms=5)
        step = uavcvx.Scenario.from_dict(c.layout(int(r["layout"]), int(r["n_users"]), int(r["n_uavs"]),
                                                  float(r["period"]))).max_step
        for m in range(int(r["n_uavs"])):
            q = np.array([[float(x["x"]), float(x["y"])] for x in p if x["uav"] == str(m)])
            if not q.size:
                continue
            col = colours[m % len(colours)]
            ax.plot(q[:, 0], q[:, 1], "-", color=col, lw=1)
            sp = np.linalg.norm(np.diff(q, axis=0), axis=1)
            hv = q[:-1][sp < HOVER * step]
            ax.plot(hv[:, 0], hv[:, 1], "o", color=col, ms=3, mfc="none")
        ax.set_title(f"K={r['n_users']} M={r['n_uavs']} T={float(r['period']):g}s: {float(r['objective']):.3f}",
                     fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    _plot_power(rows, pts, out_dir)
    return fig


def _plot_power(rows, pts, out_dir):
    sel = [r for r in rows if int(r["n_uavs"]) > 1]
    if not sel:
        return
    fig, axes = c.figure(len(sel), 1, size=(6.0, 1.8))
    for ax, r in zip(axes[:, 0], sel):
        p = pts.get(r["case_id"], [])
        for m in range(int(r["n_uavs"])):
            pw = [float(x["power"]) for x in p if x["uav"] == str(m)]
            t = np.linspace(0, float(r["period"]), len(pw))
            ax.plot(t, pw, lw=1, label=f"UAV {m + 1}")
        ax.set_title(f"K={r['n_users']} M={r['n_uavs']} T={float(r['period']):g}s", fontsize=8)
        ax.set_ylabel("power [W]", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[-1][0].set_xlabel("time [s]")
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(Path(out_dir) / f"{NAME}_power.png")


def table(rows):
    body = []
    for r in sorted(rows, key=lambda r: (int(r["n_users"]), int(r["n_uavs"]), float(r["period"]))):
        body.append([r["n_users"], r["n_uavs"], f"{float(r['period']):g}", f"{float(r['objective']):.4f}",
                     f"{float(r['upper_bound']):.4f}", r["iterations"], f"{float(r['time_s']):.1f}", r["feasible"]])
    return c.md_table(["K", "M", "T [s]", "max-min rate", "upper bound", "iterations", "time [s]", "feasible"], body)


if __name__ == "__main__":
    import sys
    sys.exit(c.main(sys.modules[__name__]))
