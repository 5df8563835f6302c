"""The ``uavcvx`` command."""
from __future__ import annotations

import argparse
import sys

from .bcd import BACKENDS, METHODS, COARSEN_MIN_LINKS, SCALE_BOUND, SCALE_COARSEN, SOC_MIN_LINKS
from .objectives import objective_names
from .errors import UavcvxError
from .blocks.ipopt import DERIVATIVES
from .blocks.nonconvex import NLP_SOLVERS
from .blocks.trajectory_model import MODELS, TRAJECTORY_BOUNDS
from .init import START_CHOICES


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error becomes one line (printed by :func:`main`), not a usage dump."""

    def error(self, message):
        raise _UsageError(f"{self.prog}: {message}")


def _parser():
    ap = _Parser(prog="uavcvx", description="Multi-UAV trajectory, scheduling and power design.")
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("solve", help="solve a scenario (the built-in default if none is given)")
    s.add_argument("scenario", nargs="?", help="scenario TOML file (default: 3 UAVs, 6 users, T = 90 s)")
    s.add_argument("--method", default="sca", choices=METHODS)
    s.add_argument("--objective", default="min", choices=objective_names())
    s.add_argument("--init", default=None,
                   help=f"one of {', '.join(START_CHOICES)} (default: portfolio for sca and hybrid, "
                        "kmeans for nonconvex)")
    s.add_argument("--backend", default="clarabel", choices=BACKENDS,
                   help="solver of the SCA blocks: clarabel (default), osqp (the blocks as QPs) or scs "
                        "(slow on these programs; mainly Clarabel's fallback)")
    s.add_argument("--no-power-control", action="store_true", help="keep every UAV at p_max")
    s.add_argument("--trajectory-model", default="direct", choices=MODELS,
                   help="how the SCA trajectory and power programs are posed: assembled directly for "
                        "Clarabel (default) or as CVXPY models (the reference)")
    s.add_argument("--trajectory-bound", default=None, choices=TRAJECTORY_BOUNDS,
                   help="interference bound of the SCA trajectory step: exp ([23]'s), soc "
                        "(looser, second-order cones only; cheaper at scale) or soc-exp (soc until "
                        f"the stopping rule fires, then exp); default exp, {SCALE_BOUND} for sca and "
                        f"hybrid from M K N = {SOC_MIN_LINKS} links on")
    s.add_argument("--joint-step", default="auto", choices=("auto", "on", "off", "full", "staged"),
                   help="sca, hybrid: the SCA trajectory step moves the power too, in one convex step in "
                        "trajectory and log-power (auto: where it applies: clarabel, power control, M > 1, "
                        "free space, the exp bound; off: [23]'s BCD; full: the schedule too, the links "
                        "near served slots in the step; staged: the joint step until the stopping "
                        "rule fires, then the full one)")
    s.add_argument("--nlp-solver", default=None, choices=NLP_SOLVERS,
                   help="NLP solver of the non-convex blocks (nonconvex, hybrid polish); default ipopt")
    s.add_argument("--full-polish", default="auto", choices=("auto", "on", "off"),
                   help="nonconvex, hybrid: end with one IPOPT NLP over schedule, trajectory and power "
                        "(auto: with IPOPT, up to M K N = 20000 links)")
    s.add_argument("--ipopt-derivatives", default=None, choices=DERIVATIVES,
                   help="IPOPT's rate derivatives: ad (CasADi's automatic differentiation of one slot, "
                        "mapped over the slots; default), ad-whole (of the whole NLP expression: slower "
                        "to build) or analytic (the package's, as NumPy callbacks)")
    s.add_argument("--max-iter", type=int, default=60)
    s.add_argument("--tol", type=float, default=1e-4)
    s.add_argument("--bcd-tol", type=float, default=None,
                   help="the BCD's own tol, the polish keeping --tol (default: tol); larger hands over "
                        "to the full polish sooner")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--time-limit", type=float, default=None, help="seconds")
    s.add_argument("--power-steps", type=int, default=None,
                   help="SCA power steps per BCD iteration (default: 1 from a single start; with the start "
                        "portfolio 1 while its members are halved, then 6 for the finalists)")
    s.add_argument("--coarsen", type=int, default=None,
                   help="sca and hybrid: solve on N/F slots first, then refine onto the N slots "
                        f"(1: off; default off, {SCALE_COARSEN} from M K N = {COARSEN_MIN_LINKS} links on)")
    s.add_argument("--handovers", nargs="?", const="on", default=None, choices=["on", "off", "coarse"],
                   help="sca and hybrid: before each trajectory step try one with the schedule's drifting "
                        "hand-overs moved on a few slots, kept if the objective rose; on (the flag alone): "
                        "in every run, coarse: in the coarse run of --coarsen only, off: in none (default: "
                        "coarse where there is a coarse run, otherwise off)")
    s.add_argument("--focus", action="store_true",
                   help="sca and hybrid: focused trajectory steps, two of every three moving only the "
                        "UAV-slots that moved most in the iteration before (default off)")
    s.add_argument("--threads", type=int, default=None,
                   help="portfolio members raced at once; with --handovers, 2 or more also take a run's own "
                        "trajectory step beside each hand-over trial (default: the CPUs available)")
    s.add_argument("--memory-limit", type=float, default=None,
                   help="GB; refuse a scenario whose estimated memory need is above it (default: the memory available)")
    s.add_argument("-v", "--verbose", action="store_true",
                   help="print one line per BCD iteration as it happens (on stderr)")
    s.add_argument("--out", help="write the solution as JSON")
    s.add_argument("--plot", help="write a trajectory figure (PNG)")
    c = sub.add_parser("check", help="re-check a saved solution")
    c.add_argument("result")
    pl = sub.add_parser("plot", help="draw the trajectory figure of a saved solution")
    pl.add_argument("result")
    pl.add_argument("--out", required=True, help="the figure file (PNG, PDF, SVG, ...)")
    an = sub.add_parser("animate", help="animate a saved solution over its period (GIF, or MP4 with ffmpeg)")
    an.add_argument("result")
    an.add_argument("--out", required=True, help="fly.gif (Pillow) or fly.mp4 (needs ffmpeg)")
    an.add_argument("--fps", type=float, default=10.0)
    an.add_argument("--frames", type=int, default=None, help="frames (slots sampled evenly; default: all, at most 200)")
    return ap


class _Progress:
    """The ``callback`` of ``uavcvx solve``: with ``verbose`` one line per iteration; otherwise,
    on a terminal, one line rewritten in place; otherwise nothing."""

    def __init__(self, stream, verbose):
        self.stream, self.verbose = stream, verbose
        try:
            self.tty = stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.shown = False

    @staticmethod
    def line(rec):
        start = f"  [{rec.start}]" if rec.start else ""
        if rec.phase == "coarse":
            start = "  [coarse" + (f", {rec.start}]" if rec.start else "]")
        return (f"iter {rec.iteration:3d}  objective {rec.objective:.6f}  bound {rec.lower_bound:.6f}  "
                f"radius {rec.radius_q:.1f} m / {rec.radius_p:.3g}  {rec.time:6.1f} s  "
                f"faults {len(rec.faults)}{start}" + (f"  {rec.stopped}" if rec.stopped else ""))

    def __call__(self, rec):
        text = self.line(rec)
        if self.verbose:
            print(text, file=self.stream, flush=True)
        elif self.tty:
            print("\r" + text[:100].ljust(100), end="", file=self.stream, flush=True)
            self.shown = True
        return True

    def close(self):
        if self.shown:
            print(file=self.stream, flush=True)
            self.shown = False


def main(argv=None) -> int:
    ap = _parser()
    try:
        args = ap.parse_args(argv)
    except _UsageError as exc:
        print(f"uavcvx: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    try:
        return _run(args)
    except UavcvxError as exc:
        print(f"uavcvx: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uavcvx: interrupted", file=sys.stderr)
        return 130


def _run(args) -> int:
    from . import check, solve
    from .scenario import Scenario, default_scenario
    from .solution import Solution

    if args.command == "check":
        sol = Solution.load(args.result)
        rep = check(sol.scenario, sol)
        print(sol.summary())
        return 0 if rep.ok else 1
    if args.command == "animate":
        from .errors import OptionsError
        from .plotting import animate_solution, animation_writer, save_animation

        animation_writer(args.out)  # an unusable format is refused before any work
        if not args.fps > 0:
            raise OptionsError(f"--fps: expected a positive number, got {args.fps:g}")
        if args.frames is not None and args.frames < 1:
            raise OptionsError(f"--frames: expected a positive integer, got {args.frames}")
        sol = Solution.load(args.result)
        save_animation(animate_solution(sol, args.frames, args.fps), args.out, args.fps)
        print(f"animation  {args.out}")
        return 0
    if args.command == "plot":
        _save_figure(Solution.load(args.result), args.out, "--out")
        print(f"figure     {args.out}")
        return 0
    sc = Scenario.from_toml(args.scenario) if args.scenario else default_scenario()
    if args.max_iter < 0:
        from .errors import OptionsError

        raise OptionsError(f"--max-iter: expected a non-negative integer, got {args.max_iter}")
    from . import interrupt

    interrupt.SECOND_SIGINT_KILLS = True  # a second Ctrl-C ends the command at once
    progress = _Progress(sys.stderr, args.verbose)
    try:
        sol = solve(sc, method=args.method, objective=args.objective, init=args.init,
                    backend=args.backend, power_control=not args.no_power_control,
                    max_iter=args.max_iter, tol=args.tol, bcd_tol=args.bcd_tol, seed=args.seed,
                    time_limit=args.time_limit,
                    trajectory_model=args.trajectory_model, nlp_solver=args.nlp_solver,
                    full_polish={"auto": None, "on": True, "off": False}[args.full_polish],
                    ipopt_derivatives=args.ipopt_derivatives,
                    trajectory_bound=args.trajectory_bound,
                    joint_step={"auto": None, "on": True, "off": False}.get(args.joint_step, args.joint_step),
                    memory_limit=args.memory_limit, threads=args.threads, coarsen=args.coarsen,
                    handovers={None: None, "on": True, "off": False, "coarse": "coarse"}[args.handovers],
                    focus=args.focus,
                    callback=progress, **({} if args.power_steps is None else {"power_steps": args.power_steps}))
    finally:
        progress.close()
    print(sol.summary())
    if args.out:
        sol.save(args.out)
        print(f"saved      {args.out}")
    if args.plot:
        _save_figure(sol, args.plot, "--plot")
        print(f"figure     {args.plot}")
    if sol.status == "interrupted":
        print("uavcvx: interrupted; the best point so far was kept", file=sys.stderr)
        return 130
    return 0


def _save_figure(sol, path, option):
    from .errors import OptionsError
    from .plotting import plot_trajectories

    try:
        plot_trajectories(sol).savefig(path, dpi=110)
    except (OSError, ValueError) as exc:
        raise OptionsError(f"{option}: cannot write {path}: {str(exc).splitlines()[0]}") from None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
