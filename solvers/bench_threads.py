"""What the race's threads buy on two cores: Clarabel's setup against its solve, and the race.

    python -m solvers.bench_threads [--repeats 8] [--race-repeats 2]

The start portfolio advances its members in threads (``solve(threads=)``; default: the CPUs
available), which pays only where the work releases Python's global interpreter lock. This
prints, for the first trajectory program of the default solve (the built-in scenario; the
program is taken from a ``max_iter=1`` solve and re-solved here with the package's Clarabel
settings):

- Clarabel's setup (``clarabel.DefaultSolver(...)``: equilibration, the KKT matrix and its
  symbolic factorisation) ``--repeats`` times one after another, and the same in two threads;
- Clarabel's solve (``solver.solve()`` on solvers set up beforehand), likewise;
- the whole default solve with ``threads=1`` and ``threads=2``, alternating, ``--race-repeats``
  times each: the wall time and the CPU time of this process (``time.process_time``).

A speed-up near 1 in two threads means the step holds the lock (or the machine has one free
core); near 2, that it runs in parallel. Times are medians in seconds.
"""
from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import scipy.sparse as sp

import uavcvx
from uavcvx.blocks import trajectory_direct
from uavcvx.blocks.cone import clarabel_settings
from uavcvx.scenario import default_scenario


def first_trajectory_program():
    """``(c, A, b, cones)`` of the default solve's first trajectory program, and its settings'
    ``quick_first`` (the package solves trajectory programs without refinement first)."""
    taken = []
    real = trajectory_direct.solve_clarabel

    def spy(program, options=None, quick_first=False):
        if not taken:
            a, b, cones = program.assemble()
            taken.append((program.c, a, b, cones, quick_first))
        return real(program, options, quick_first=quick_first)

    trajectory_direct.solve_clarabel = spy
    try:
        uavcvx.solve(default_scenario(), init="hover_tour", max_iter=1)
    finally:
        trajectory_direct.solve_clarabel = real
    return taken[0]


def _settings(quick_first):
    """The package's Clarabel settings, without its time limit; refinement off for a program
    solved quick-first."""
    s = clarabel_settings({"time_limit": float("inf")})
    if quick_first:
        s.iterative_refinement_enable = False
    return s


def _both(job, repeats):
    """``repeats`` calls of ``job()`` one after another, then in two threads: the two walls."""
    t = time.perf_counter()
    for _ in range(repeats):
        job()
    one = time.perf_counter() - t
    with ThreadPoolExecutor(2) as pool:
        t = time.perf_counter()
        list(pool.map(lambda _: job(), range(repeats)))
        two = time.perf_counter() - t
    return one, two


def main(argv=None):
    import clarabel

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--race-repeats", type=int, default=2)
    args = ap.parse_args(argv)

    c, a, b, cones, quick = first_trajectory_program()
    n = a.shape[1]
    settings = _settings(quick)
    p = sp.csc_matrix((n, n))
    print(f"trajectory program: {a.shape[0]} rows, {n} columns, {a.nnz} nonzeros, {len(cones)} cones")

    def setup():
        return clarabel.DefaultSolver(p, c, a, b, cones, settings)

    one, two = _both(setup, args.repeats)
    print(f"setup x{args.repeats}: one thread {one:.3f} s, two threads {two:.3f} s, speed-up {one / two:.2f}")
    ready = [setup() for _ in range(2 * args.repeats)]
    it = iter(ready)
    one, two = _both(lambda: next(it).solve(), args.repeats)
    print(f"solve x{args.repeats}: one thread {one:.3f} s, two threads {two:.3f} s, speed-up {one / two:.2f}")

    if args.race_repeats < 1:
        return 0
    runs = {1: [], 2: []}
    for _ in range(args.race_repeats):
        for threads in (1, 2):
            w, cpu = time.perf_counter(), time.process_time()
            sol = uavcvx.solve(default_scenario(), threads=threads)
            runs[threads].append((time.perf_counter() - w, time.process_time() - cpu, sol.objective))
    for threads, rs in runs.items():
        wall = statistics.median(r[0] for r in rs)
        cpu = statistics.median(r[1] for r in rs)
        print(f"default solve, threads={threads}: wall {wall:.2f} s, CPU {cpu:.2f} s "
              f"(CPU / wall {cpu / wall:.2f}), objective {rs[0][2]:.4f}")
    w1 = statistics.median(r[0] for r in runs[1])
    w2 = statistics.median(r[0] for r in runs[2])
    print(f"race speed-up from the second thread: {w1 / w2:.2f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
