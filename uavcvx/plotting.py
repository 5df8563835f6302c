"""Figures. Every function returns a matplotlib Figure and never calls ``plt.show()``."""
from __future__ import annotations

import numpy as np

__all__ = ["plot_trajectories", "plot_power", "plot_convergence"]


def _figure(figsize):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def plot_trajectories(solution, title=None, hover_speed=0.2):
    """Users, one closed coloured path per UAV with direction marks and hover points.

    A slot counts as hovering when the UAV moves less than ``hover_speed`` x S_max in it; those
    points are drawn as filled dots. Per-user rates appear in the user labels.
    """
    sc = solution.scenario
    q = solution.trajectory / 1000.0
    w = sc.users / 1000.0
    fig = _figure((6.4, 6.0))
    ax = fig.add_subplot()
    colours = [f"C{i}" for i in range(10)]
    for m in range(sc.n_uavs):
        c = colours[m % 10]
        ax.plot(q[m, :, 0], q[m, :, 1], "-", color=c, lw=1.4, label=f"UAV {m + 1}")
        step = np.linalg.norm(np.diff(solution.trajectory[m], axis=0), axis=1)
        hov = np.flatnonzero(step < hover_speed * sc.max_step)
        ax.plot(q[m, hov, 0], q[m, hov, 1], "o", color=c, ms=4, alpha=0.6)
        for n in range(0, sc.n_slots - 1, max(sc.n_slots // 12, 1)):
            d = q[m, n + 1] - q[m, n]
            if np.hypot(*d) > 1e-9:
                ax.annotate("", xy=q[m, n] + d, xytext=q[m, n],
                            arrowprops={"arrowstyle": "->", "color": c, "lw": 1.2})
        ax.plot(q[m, 0, 0], q[m, 0, 1], "s", color=c, ms=6)
    ax.plot(w[:, 0], w[:, 1], "k^", ms=8, label="users")
    for k, (x, y) in enumerate(w):
        ax.annotate(f"{k + 1}: {solution.user_rates[k]:.3f}", (x, y), textcoords="offset points",
                    xytext=(5, 5), fontsize=8)
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    name = {"min": "max-min", "mean": "mean", "pf": "sum log"}[solution.objective_name]
    ax.set_title(title or f"{solution.method}: {name} = {solution.objective:.4f}"
                 f" (M={sc.n_uavs}, K={sc.n_users}, T={sc.period:g} s)")
    return fig


def plot_power(solution):
    """Transmit power of each UAV over time."""
    sc = solution.scenario
    fig = _figure((6.4, 3.0))
    ax = fig.add_subplot()
    t = np.arange(sc.n_slots) * sc.slot_length
    for m in range(sc.n_uavs):
        ax.plot(t, solution.power[m] * 1000.0, label=f"UAV {m + 1}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("power [mW]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_convergence(histories, labels):
    """Objective against BCD iteration for several solutions' histories."""
    fig = _figure((6.4, 4.0))
    ax = fig.add_subplot()
    for hist, lab in zip(histories, labels):
        ax.plot([r["iteration"] for r in hist], [r["objective"] for r in hist], marker=".", label=lab)
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
