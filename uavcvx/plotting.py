"""Figures. Every function returns a matplotlib Figure and never calls ``plt.show()``."""
from __future__ import annotations

import numpy as np

__all__ = ["plot_trajectories", "plot_altitude", "plot_power", "plot_convergence", "animate_solution", "save_animation",
           "animation_writer"]


def _figure(figsize):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def plot_trajectories(solution, title=None, hover_speed=0.2):
    """Users, one closed coloured path per UAV with direction marks and hover points.

    A slot counts as hovering when the UAV moves less than ``hover_speed`` x S_max in it; those
    points are drawn as filled dots. Per-user rates appear in the user labels. With a variable
    altitude each UAV's altitude over the period is drawn beside the map.
    """
    sc = solution.scenario
    q = solution.trajectory / 1000.0
    w = sc.users / 1000.0
    if sc.variable_altitude:
        fig = _figure((10.4, 6.0))
        ax, side = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
        _altitude_axis(side, solution)
    else:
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
    name = solution.scenario.objective(solution.objective_name).label
    ax.set_title(title or f"{solution.method}: {name} = {solution.objective:.4f}"
                 f" (M={sc.n_uavs}, K={sc.n_users}, T={sc.period:g} s)")
    return fig


def _altitude_axis(ax, solution):
    sc = solution.scenario
    t = np.arange(sc.n_slots) * sc.slot_length
    for m in range(sc.n_uavs):
        ax.plot(t, solution.altitude[m], color=f"C{m % 10}", lw=1.4, label=f"UAV {m + 1}")
    ax.axhline(sc.h_min, color="k", lw=0.8, ls=":")
    ax.axhline(sc.h_max, color="k", lw=0.8, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("altitude [m]")
    ax.set_title(f"altitude ({sc.channel.name}; range {sc.h_min:g}-{sc.h_max:g} m)")
    ax.grid(alpha=0.3)


def plot_altitude(solution):
    """Each UAV's altitude over the period, with the allowed range."""
    fig = _figure((6.4, 3.6))
    _altitude_axis(fig.add_subplot(), solution)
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


def animate_solution(solution, frames=None, fps=10):
    """The period as an animation: UAVs moving over the users, the link each UAV serves in the
    slot drawn to its user, and each user's rate accumulated so far as a bar.

    Parameters
    ----------
    solution : Solution
    frames : int, optional
        Number of frames (slots sampled evenly over the period; default: every slot, at most 200).
    fps : float
        Frames per second of the animation.

    Returns
    -------
    matplotlib.animation.FuncAnimation
        Save with ``anim.save(path, writer=...)`` (Pillow for GIF, ffmpeg for MP4).
    """
    from matplotlib.animation import FuncAnimation

    from . import channel

    sc = solution.scenario
    m_, k_, n_ = sc.n_uavs, sc.n_users, sc.n_slots
    q = solution.trajectory / 1000.0                         # (M, N, 2) [km]
    w = sc.users / 1000.0                                    # (K, 2) [km]
    a = solution.schedule                                    # (M, K, N)
    r = channel.rates(sc, solution.trajectory, solution.power)  # (M, K, N) [bps/Hz]
    acc = np.cumsum(np.einsum("mkn,mkn->kn", a, r), axis=1) / n_  # (K, N): rate accumulated to slot n
    count = min(n_, 200) if frames is None else max(1, min(int(frames), n_))
    slots = np.unique(np.linspace(0, n_ - 1, count).round().astype(int))
    fig = _figure((10.0, 5.0))
    ax, bx = fig.subplots(1, 2, width_ratios=[1.3, 1.0])
    pad = 0.1 * max(np.ptp(np.vstack([q.reshape(-1, 2), w]), axis=0).max(), 0.1)
    lo = np.vstack([q.reshape(-1, 2), w]).min(axis=0) - pad
    hi = np.vstack([q.reshape(-1, 2), w]).max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.plot(w[:, 0], w[:, 1], "k^", ms=8, label="users")
    for kk in range(k_):
        ax.annotate(str(kk + 1), w[kk], textcoords="offset points", xytext=(4, 4), fontsize=8)
    paths, dots, links = [], [], []
    for mm in range(m_):
        c = f"C{mm % 10}"
        ax.plot(q[mm, :, 0], q[mm, :, 1], "-", color=c, lw=0.8, alpha=0.3)
        paths.append(ax.plot([], [], "-", color=c, lw=1.6)[0])
        dots.append(ax.plot([], [], "o", color=c, ms=9, label=f"UAV {mm + 1}")[0])
        links.append(ax.plot([], [], "--", color=c, lw=1.2)[0])
    ax.legend(fontsize=7, loc="upper right")
    title = ax.set_title("")
    bars = bx.bar(np.arange(1, k_ + 1), np.zeros(k_), color="0.5")
    bx.set_ylim(0, max(float(acc[:, -1].max()) * 1.15, 1e-3))
    bx.set_xlabel("user")
    bx.set_ylabel("rate accumulated so far [bps/Hz]")
    bx.set_xticks(np.arange(1, k_ + 1))
    final = bx.plot(np.arange(1, k_ + 1), acc[:, -1], "k_", ms=14, label="over the period")[0]
    bx.legend(fontsize=7, handles=[final])

    def draw(n):
        for mm in range(m_):
            paths[mm].set_data(q[mm, : n + 1, 0], q[mm, : n + 1, 1])
            dots[mm].set_data([q[mm, n, 0]], [q[mm, n, 1]])
            served = int(np.argmax(a[mm, :, n]))
            if a[mm, served, n] > 1e-6:
                links[mm].set_data([q[mm, n, 0], w[served, 0]], [q[mm, n, 1], w[served, 1]])
            else:
                links[mm].set_data([], [])
        for kk, bar in enumerate(bars):
            bar.set_height(acc[kk, n])
        title.set_text(f"t = {n * sc.slot_length:.1f} s of {sc.period:g} s (slot {n + 1}/{n_})")
        return [*paths, *dots, *links, *bars, title]

    return FuncAnimation(fig, draw, frames=list(slots), interval=1000.0 / fps, blit=False)


def animation_writer(path, fps=10):
    """The writer for ``path``: ``.gif`` with Pillow, ``.mp4`` with ffmpeg (if installed);
    anything else raises OptionsError (checked before an animation is built)."""
    from pathlib import Path

    from matplotlib.animation import FFMpegWriter, PillowWriter

    from .errors import OptionsError

    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        return PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not FFMpegWriter.isAvailable():
            raise OptionsError(f"--out: {path}: writing .mp4 needs ffmpeg, which is not installed; use .gif")
        return FFMpegWriter(fps=fps)
    raise OptionsError(f"--out: {path}: unknown animation format {suffix or '(none)'!r}; use .gif or .mp4")


def save_animation(anim, path, fps=10):
    """Write ``anim`` to ``path`` (see :func:`animation_writer`)."""
    from .errors import OptionsError

    writer = animation_writer(path, fps)
    try:
        anim.save(str(path), writer=writer)
    except OSError as exc:
        raise OptionsError(f"--out: cannot write {path}: {exc}") from None
