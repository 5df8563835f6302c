"""Resumable sweeps: a list of cases, one tidy CSV row per case, a JSON sidecar.

A :class:`Case` is a scenario (its fields as a dict), a method and its options, plus free-form
``tags`` (layout index, study-specific labels) that become columns. :func:`run_sweep` runs the
cases that are not yet in the CSV, in local worker processes or on a Dask ``distributed``
cluster, and appends each row as soon as its case finishes:

* one process (the caller) writes the file, one complete line per ``write`` followed by
  ``flush`` and ``fsync``, so a kill at any moment leaves whole rows plus at most one partial
  last line;
* on start the file is read back, a partial last line is cut off, and only cases whose
  ``case_id`` has no row are run, so a rerun completes a killed sweep without losing or
  duplicating rows;
* the sidecar ``<csv>.json`` records the package and solver versions, the git commit and the
  full configuration (every case), plus ``runs``: one entry per run of the sweep on this file
  (commit, start, last update, rows before and after), kept across resumes, so a CSV filled
  by several runs says which code wrote how many of its rows.

``case_id`` is a hash of everything that defines a case, so editing a sweep (more layouts,
another period) reuses the rows already computed for unchanged cases.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .errors import OptionsError
from .solution import atomic_write_text

__all__ = ["Case", "run_case", "run_sweep", "read_rows", "CORE_FIELDS", "versions", "checkout_commit"]

#: Columns every row has, in this order; tag columns follow, then ``history`` (the objective
#: after each record of ``Solution.history``, "v;v;...") and ``history_time`` (each record's time
#: since the solve began [s]).
CORE_FIELDS = [
    "case_id", "method", "objective_name", "init", "backend", "power_control", "max_iter", "seed",
    "n_uavs", "n_users", "period", "n_slots",
    "objective", "initial_objective", "upper_bound", "rate_min", "rate_mean", "rate_max",
    "jain_index", "iterations", "time_s", "feasible", "check_message", "n_faults",
    "fallback_steps", "statuses", "error",
]


@dataclass(frozen=True)
class Case:
    """One solve of a sweep.

    ``scenario`` holds :meth:`Scenario.to_dict` fields; ``options`` holds extra keyword
    arguments of :func:`uavcvx.solve` (``tol``, ``time_limit``, ``polish_rounds``); ``tags`` are
    extra CSV columns (they are part of the case's identity).
    """

    scenario: dict
    method: str = "sca"
    objective: str = "min"
    init: str | None = None
    backend: str = "clarabel"
    power_control: bool = True
    max_iter: int = 60
    seed: int = 0
    options: dict = field(default_factory=dict)
    tags: dict = field(default_factory=dict)

    @property
    def case_id(self) -> str:
        """A hash of every field. ``options["joint_step"] = False`` is left out of it: the rows
        made before the joint trajectory-power step existed ran without it, so a case that
        turns it off keeps their identity (and their rows)."""
        d = asdict(self)
        if d["options"].get("joint_step") is False:
            d["options"] = {k: v for k, v in d["options"].items() if k != "joint_step"}
        blob = json.dumps(d, sort_keys=True, default=float)
        return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _statuses(records):
    """Compact ``block:backend:status=count`` summary of every solver attempt in typed records."""
    counts = {}
    for rec in records:
        for name, att in rec.attempts():
            st = att.get("status")
            if st:
                key = f"{name}:{att.get('backend', '')}:{st}"
                counts[key] = counts.get(key, 0) + 1
    return ";".join(f"{k}={v}" for k, v in sorted(counts.items()))


def run_case(case: Case, solutions_dir=None) -> dict:
    """Solve one case and return its CSV row (a dict of strings and numbers).

    Never raises for a solver problem: an exception is recorded in the ``error`` column (with
    ``feasible`` False) so that one bad case cannot stop a sweep.
    """
    from . import check, solve  # local: workers import lazily
    from .scenario import Scenario

    sc = Scenario.from_dict(dict(case.scenario), source=f"case {case.case_id}")
    row = {"case_id": case.case_id, "method": case.method, "objective_name": case.objective,
           "init": case.init or "", "backend": case.backend, "power_control": case.power_control,
           "max_iter": case.max_iter, "seed": case.seed, "n_uavs": sc.n_uavs, "n_users": sc.n_users,
           "period": sc.period, "n_slots": sc.n_slots, "upper_bound": sc.upper_bound}
    row.update(case.tags)
    t0 = time.perf_counter()
    try:
        sol = solve(sc, case.method, case.objective, case.init, backend=case.backend,
                    power_control=case.power_control, max_iter=case.max_iter, seed=case.seed,
                    **case.options)
    except Exception as exc:  # recorded, not raised: see docstring
        row.update(time_s=time.perf_counter() - t0, feasible=False,
                   error=f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500])
        return row
    elapsed = time.perf_counter() - t0
    rep = check(sc, sol)
    records = sol.records
    r = np.asarray(sol.user_rates, dtype=float)
    jain = float(r.sum() ** 2 / (len(r) * np.sum(r ** 2))) if np.any(r > 0) else 0.0
    row.update(objective=sol.objective, initial_objective=sol.initial_objective,
               rate_min=float(r.min()), rate_mean=float(r.mean()), rate_max=float(r.max()),
               jain_index=jain, iterations=sol.iterations, time_s=elapsed, feasible=rep.ok,
               check_message=rep.message, n_faults=len(sol.faults()),
               fallback_steps=sum(rec.fallback_steps() for rec in records), statuses=_statuses(records),
               error="", history=";".join(f"{rec.objective:.6g}" for rec in records),
               history_time=";".join(f"{rec.time:.4g}" for rec in records))
    if sol.race is not None:  # the coarse run's race too (coarse-to-fine)
        row["start_winner"] = sol.race.get("winner", "")
    if sc.variable_altitude:
        row.update(_altitude_columns(sc, sol))
    if solutions_dir is not None:
        Path(solutions_dir).mkdir(parents=True, exist_ok=True)
        sol.save(Path(solutions_dir) / f"{case.case_id}.json")
    return row


# ---------------------------------------------------------------------- the CSV file

def _races(case):
    """Does this case start from the raced portfolio (by name, or as the sca/hybrid default)?"""
    return case.init == "portfolio" or (case.init is None and case.method in ("sca", "hybrid"))


#: Columns a row may have or not; a CSV written without them is resumed with its own columns.
ALTITUDE_FIELDS = ("altitude_mean", "altitude_min", "altitude_max", "elevation_mean", "altitude_profile")
OPTIONAL_FIELDS = ("start_winner",) + ALTITUDE_FIELDS + ("history_time",)


def _altitude_columns(sc, sol):
    """Altitude statistics of a variable-altitude design [m]; ``elevation_mean`` is the mean
    elevation angle [deg] of the served links weighted by the schedule; ``altitude_profile`` UAV
    1's altitude at 30 evenly spaced slots ("h;h;...")."""
    h = np.asarray(sol.altitude, dtype=float)
    d = np.sqrt(np.sum((sol.trajectory[:, None, :, :] - sc.users[None, :, None, :]) ** 2, axis=-1))  # (M, K, N)
    theta = np.degrees(np.arctan2(h[:, None, :], d))
    a = np.asarray(sol.schedule, dtype=float)
    elev = float(np.sum(a * theta) / np.sum(a)) if np.sum(a) > 0 else float("nan")
    idx = np.linspace(0, sc.n_slots - 1, 30).round().astype(int)
    return {"altitude_mean": float(h.mean()), "altitude_min": float(h.min()), "altitude_max": float(h.max()),
            "elevation_mean": elev, "altitude_profile": ";".join(f"{v:.1f}" for v in h[0, idx])}


def _same_but_optional(header, fields):
    """Do two column lists differ only in :data:`OPTIONAL_FIELDS`?"""
    strip = lambda cols: [c for c in cols if c not in OPTIONAL_FIELDS]  # noqa: E731
    return strip(header) == strip(fields)


def _fields(cases):
    tags = []
    for c in cases:
        for k in c.tags:
            if k not in tags and k not in CORE_FIELDS:
                tags.append(k)
    # the portfolio's winning start, only in sweeps that race (older CSVs keep their columns)
    extra = ["start_winner"] if any(_races(c) for c in cases) else []
    if any(isinstance(c.scenario.get("altitude"), (list, tuple)) for c in cases):
        extra += list(ALTITUDE_FIELDS)
    return CORE_FIELDS + extra + tags + ["history", "history_time"]


def _repair(path):
    """Cut a partial last line (a write interrupted by a kill) off the CSV at ``path``."""
    with open(path, "rb+") as fh:
        data = fh.read()
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            return len(data) - cut
    return 0


def read_rows(path):
    """The complete rows of a sweep CSV (a partial last line is ignored), first row per case."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    seen, rows = set(), []
    for row in csv.DictReader(io.StringIO(text)):
        if row.get("case_id") and row["case_id"] not in seen:
            seen.add(row["case_id"])
            rows.append(row)
    return rows


def _format(value):
    if isinstance(value, float):
        return repr(value) if np.isfinite(value) else str(value)
    return value


class _Writer:
    def __init__(self, path, fields):
        self.path = Path(path)
        self.fields = fields
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists() and self.path.stat().st_size > 0:
            _repair(self.path)
            with open(self.path, newline="") as fh:
                header = next(csv.reader(fh), None)
            if header is None:
                self.path.write_text("")
            elif header != fields and _same_but_optional(header, fields):
                self.fields = header  # a CSV from before an optional column existed: keep its columns
            elif header != fields:
                raise OptionsError(
                    f"{self.path}: its columns differ from this sweep's (a different sweep wrote it); "
                    "use another --out or remove the file")
        self.fh = open(self.path, "a", newline="")
        if self.path.stat().st_size == 0:
            self._write_line(fields)

    def _write_line(self, values):
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        self.fh.write(buf.getvalue())  # one complete line per write
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def write(self, row):
        self._write_line([_format(row.get(f, "")) for f in self.fields])

    def close(self):
        self.fh.close()


# ---------------------------------------------------------------------- metadata

#: The distributions whose versions :func:`versions` reports, by the key it reports them under.
VERSIONED = {"uavcvx": "uavcvx", "numpy": "numpy", "scipy": "scipy", "cvxpy": "cvxpy", "clarabel": "clarabel",
             "osqp": "osqp", "highspy": "highspy", "scs": "scs", "sklearn": "scikit-learn", "casadi": "casadi",
             "distributed": "distributed"}


def versions():
    """The Python version, the platform and the installed versions of the package and its
    solvers (:data:`VERSIONED`; None for one not installed), as a sweep's sidecar and the
    benchmarks' sidecars record them. Read from the installed distributions' metadata, so
    nothing is imported."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for key, dist in VERSIONED.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    return out


def checkout_commit(path=None, short=False, mark="+dirty", missing=None):
    """The commit of the git checkout at ``path`` (default: the one this package is imported
    from), with ``mark`` appended when tracked files differ from it; ``missing`` outside a
    checkout (or without git).

    Parameters
    ----------
    path : str or Path, optional
    short : bool
        The abbreviated hash instead of the full one.
    mark : str
        Appended when the working tree has changes to tracked files (sweeps' sidecars "+dirty",
        the benchmarks' "+changes", :func:`solvers._csv.checkout_commit`).
    """
    root = Path(__file__).resolve().parent.parent if path is None else Path(path)
    try:
        res = subprocess.run(["git", "rev-parse"] + (["--short"] if short else []) + ["HEAD"], cwd=root,
                             capture_output=True, text=True, timeout=10)
        if res.returncode == 0 and res.stdout.strip():
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            return res.stdout.strip() + (mark if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return missing


def _previous_runs(path):
    """The ``runs`` of an existing sidecar (an older sidecar without them gives one entry from
    its single commit and times); [] when there is none or it cannot be read."""
    try:
        meta = json.loads(Path(str(path) + ".json").read_text())
    except (OSError, ValueError):
        return []
    if isinstance(meta.get("runs"), list):
        return meta["runs"]
    if meta.get("started"):
        return [{"git_commit": meta.get("git_commit"), "started": meta.get("started"),
                 "updated": meta.get("updated"), "rows_before": None,
                 "rows_after": meta.get("n_done")}]
    return []


def _write_sidecar(path, cases, config, done, run, runs):
    """Write the sidecar; ``run`` is this run's entry (updated in place), ``runs`` the earlier
    ones."""
    now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    run["updated"], run["rows_after"] = now, done
    meta = {"csv": Path(path).name, "versions": versions(), "git_commit": run["git_commit"],
            "started": run["started"], "updated": now,
            "config": config, "n_cases": len(cases), "n_done": done,
            "runs": runs + [run],
            "cases": [dict(asdict(c), case_id=c.case_id) for c in cases]}
    atomic_write_text(str(path) + ".json", json.dumps(meta, indent=1, default=float))


# ---------------------------------------------------------------------- progress

class _Progress:
    """The sweep's progress line on ``stream`` (None: silent): cases done, running and left, the
    time since the start and, once a case of this run has finished, an estimate of the time
    still to go (this run's cases per second so far). A ticker thread redraws it every
    ``period`` seconds (1 s on a terminal, 30 s into a file or pipe), so the clock moves while
    long cases run."""

    def __init__(self, total, done, stream, period=None):
        self.total, self.done, self.stream = total, done, stream
        self.done0 = done
        self.running = 0
        self.t0 = time.perf_counter()
        self.enabled = stream is not None
        if period is None:
            try:
                tty = self.enabled and stream.isatty()
            except (AttributeError, ValueError):  # no isatty, or a closed stream
                tty = False
            period = 1.0 if tty else 30.0
        self.period = period
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker = None
        if self.enabled:
            self._ticker = threading.Thread(target=self._tick, name="sweep-progress", daemon=True)
            self._ticker.start()

    def _tick(self):
        while not self._stop.wait(self.period):
            self.show()

    def line(self):
        """The progress line's text (no carriage return)."""
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(width * frac))
        left = self.total - self.done - self.running
        el = time.perf_counter() - self.t0
        text = (f"[{bar:<{width}}] {self.done}/{self.total} done, {self.running} running, "
                f"{left} left, {el:.0f} s")
        finished = self.done - self.done0
        if finished > 0 and self.done < self.total:
            text += f", about {el / finished * (self.total - self.done):.0f} s to go"
        return text

    def show(self, running=None):
        if not self.enabled:
            return
        with self._lock:
            if running is not None:
                self.running = running
            self.stream.write("\r" + self.line())
            self.stream.flush()

    def finish(self):
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self.enabled:
            with self._lock:
                self.stream.write("\n")
                self.stream.flush()


# ---------------------------------------------------------------------- executors

def _local_pool(workers):
    import multiprocessing as mp
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))


def run_sweep(cases, out, *, workers=None, scheduler=None, config=None, progress=True,
              solutions_dir=None):
    """Run the cases of a sweep that ``out`` does not hold yet; returns all rows (dicts).

    Parameters
    ----------
    cases : list of Case (their ``case_id`` must be distinct)
    out : path of the CSV (created, or appended to); the sidecar is ``out + ".json"``
    workers : int, local worker processes (default: the number of CPUs; 0 runs in this process)
    scheduler : str, optional: address of a Dask ``distributed`` scheduler to run on instead
    config : dict, recorded in the sidecar (the study's settings)
    progress : bool, a progress bar on stderr
    solutions_dir : optional directory to save each case's Solution as ``<case_id>.json``

    Only one sweep at a time may write ``out``: a second one is refused with OptionsError while
    the first runs (the lock file ``out + ".lock"``; one left by a crashed sweep is taken over).
    """
    cases = list(cases)
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        raise OptionsError("a sweep's cases must be distinct (two cases have the same parameters)")
    lock = _acquire_lock(out)
    try:
        return _run_sweep_locked(cases, ids, out, workers, scheduler, config, progress, solutions_dir)
    finally:
        _release_lock(lock)


def _lock_path(out):
    return Path(str(out) + ".lock")


def _pid_alive(pid):
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError, OSError):
        return False
    return True


def _acquire_lock(out):
    """Take ``out + ".lock"`` (pid, host, start time), or refuse if a live sweep holds it.

    A lock left by a sweep that crashed (its process is gone, or the file is unreadable) is
    taken over, so a crash never leaves a CSV stuck.
    """
    path = _lock_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    me = {"pid": os.getpid(), "host": platform.node(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                other = json.loads(path.read_text())
            except (OSError, ValueError):
                other = {}
            if (isinstance(other, dict) and other.get("host") == me["host"] and other.get("pid") != me["pid"]
                    and _pid_alive(other.get("pid", -1))):
                raise OptionsError(
                    f"{out}: another sweep (pid {other['pid']}, started {other.get('started', '?')}) is writing "
                    f"this file; wait for it to finish or stop it (its lock: {path})") from None
            try:  # stale: the sweep that held it is gone
                path.unlink()
            except FileNotFoundError:
                pass
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        return path
    raise OptionsError(f"{out}: cannot take the sweep lock {path}")  # pragma: no cover - a race lost 3 times


def _release_lock(path):
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _run_sweep_locked(cases, ids, out, workers, scheduler, config, progress, solutions_dir):
    runs = _previous_runs(out)
    writer = _Writer(out, _fields(cases))
    rows0 = read_rows(out)
    have = {r["case_id"] for r in rows0}
    todo = [c for c in cases if c.case_id not in have]
    done = len(cases) - len(todo)
    # the code the sweep's workers run (read once, at the start)
    run = {"git_commit": checkout_commit(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           "updated": None, "rows_before": len(rows0), "rows_after": None}
    _write_sidecar(out, cases, config or {}, len(rows0), run, runs)
    bar = _Progress(len(cases), done, sys.stderr if progress else None)
    sdir = str(solutions_dir) if solutions_dir is not None else None
    old_term = _exit_on_sigterm()
    try:
        if scheduler is not None:
            _run_dask(todo, scheduler, writer, bar, sdir)
        elif workers == 0 or len(todo) <= 1 and workers is None:
            for c in todo:
                bar.show(1)
                writer.write(run_case(c, sdir))
                bar.done += 1
        else:
            _run_local(todo, workers or os.cpu_count() or 1, writer, bar, sdir)
        bar.show(0)
    finally:
        bar.finish()
        writer.close()
        _write_sidecar(out, cases, config or {}, len(read_rows(out)), run, runs)
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    wanted = set(ids)
    return [r for r in read_rows(out) if r["case_id"] in wanted]


def _exit_on_sigterm():
    """Make SIGTERM (``kill``, a batch system's stop) raise SystemExit while a sweep runs, so
    the CSV is closed and the sidecar's ``n_done`` updated on the way out (SIGKILL cannot be
    caught: after one, the CSV's rows are the record). Returns the previous handler, or None
    when not on the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    return signal.signal(signal.SIGTERM, stop)


def _run_local(todo, workers, writer, bar, sdir):
    pending = list(reversed(todo))
    pool = _local_pool(workers)
    try:
        running = {}
        while pending or running:
            while pending and len(running) < workers:
                c = pending.pop()
                running[pool.submit(run_case, c, sdir)] = c
            bar.show(len(running))
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                running.pop(fut)
                writer.write(fut.result())
                bar.done += 1
    except BaseException:
        # stopped (SIGTERM, Ctrl-C, an error): do not wait for the cases still running, whose
        # rows would be dropped anyway; they are run again on resume
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _run_dask(todo, address, writer, bar, sdir):
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        raise OptionsError("--scheduler needs the 'distributed' package: pip install 'uavcvx[dask]'") from exc
    with Client(address, timeout=30) as client:
        slots = max(sum(client.nthreads().values()), 1)
        futures = [client.submit(run_case, c, sdir, pure=False) for c in todo]
        left = len(futures)
        bar.show(min(left, slots))
        for fut in as_completed(futures):
            writer.write(fut.result())
            bar.done += 1
            left -= 1
            bar.show(min(left, slots))
