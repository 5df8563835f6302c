"""The result of a solve: arrays, rates, history, timings; atomic save and checked load."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ResultFileError, ScenarioError
from .fileio import atomic_write_text
from .scenario import Scenario

__all__ = ["Solution", "atomic_write_text"]

FORMAT = "uavcvx-solution"
FORMAT_VERSION = 1


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else ("nan" if np.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def _float(v):
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return float(v)


@dataclass
class Solution:
    """A design and how it was obtained.

    Attributes
    ----------
    scenario : Scenario
    trajectory : ndarray (M, N, 2) [m], horizontal positions
    power : ndarray (M, N) [W]
    schedule : ndarray (M, K, N), entries in [0, 1]
    user_rates : ndarray (K,) [bps/Hz]
    objective : float, the value of ``objective_name`` at the design
    objective_name : str, a name of :data:`uavcvx.objectives.OBJECTIVES`
    method : str
    history : list of dict, record 0 being the initial point; each has ``objective``
    options : dict, every option the solve used (including ``seed`` and ``init``)
    solve_time : float [s], wall time of the whole solve
    altitude : ndarray (M, N) [m], always present: constant H when the altitude is fixed (it
        is filled in when not given); a 3-D position array given as ``trajectory`` is split
    """

    scenario: Scenario
    trajectory: np.ndarray
    power: np.ndarray
    schedule: np.ndarray
    user_rates: np.ndarray
    objective: float
    objective_name: str
    method: str
    history: list = field(default_factory=list)
    options: dict = field(default_factory=dict)
    solve_time: float = 0.0
    altitude: np.ndarray = None

    def __post_init__(self):
        q = np.asarray(self.trajectory, dtype=float)
        if q.ndim == 3 and q.shape[-1] == 3:
            self.trajectory, self.altitude = q[..., :2].copy(), q[..., 2].copy()
        if self.altitude is None:
            if self.scenario.variable_altitude:
                raise ScenarioError("altitude: a solution of a variable-altitude scenario needs its altitude (M, N)")
            self.altitude = np.full(q.shape[:2], float(self.scenario.altitude))
        self.altitude = np.asarray(self.altitude, dtype=float)

    @property
    def positions(self):
        """What the solvers and :func:`uavcvx.check` work with: the trajectory (M, N, 2) at a
        fixed altitude, the 3-D positions (M, N, 3) [m] (altitude last) at a variable one."""
        if self.scenario.variable_altitude:
            return np.concatenate([self.trajectory, self.altitude[..., None]], axis=-1)
        return self.trajectory

    @property
    def iterations(self) -> int:
        """Number of BCD iterations after the initial point."""
        return max(len(self.history) - 1, 0)

    @property
    def status(self) -> str:
        """How the run ended: "converged", "max_iter", "time_limit", "callback" or "interrupted"
        ("none" for a result without iterations, e.g. ``max_iter=0``)."""
        for rec in reversed(self.history):
            if rec.get("stopped"):
                return str(rec["stopped"])
        return "none"

    @property
    def records(self):
        """The history as typed :class:`~uavcvx.records.IterationRecord` s (record 0: the start)."""
        from .records import IterationRecord

        return [IterationRecord.from_dict(rec) for rec in self.history]

    @property
    def initial_objective(self) -> float:
        return float(self.history[0]["objective"]) if self.history else float("nan")

    @property
    def race(self) -> dict | None:
        """The start portfolio's race record (members, rungs, winner), or None when no portfolio
        raced. With coarse-to-fine (``coarsen``) the race is the coarse run's, kept in
        ``options["coarse"]``; otherwise it is ``options["portfolio"]``."""
        race = self.options.get("portfolio")
        coarse = self.options.get("coarse")
        if not isinstance(race, dict) and isinstance(coarse, dict) and coarse.get("applied"):
            race = coarse.get("portfolio")
        return race if isinstance(race, dict) else None

    def faults(self):
        """Every fault recorded during the solve (a list of dicts)."""
        out = []
        for rec in self.history:
            out.extend(rec.get("faults", []))
        return out

    def summary(self) -> str:
        """A short human-readable summary."""
        from .check import check

        rep = check(self.scenario, self)
        rates = ", ".join(f"{r:.4f}" for r in self.user_rates)
        init = self.options.get("init")
        coarse = self.options.get("coarse") if isinstance(self.options.get("coarse"), dict) else {}
        race = self.race
        if race is not None and race.get("winner"):
            same = race.get("duplicates") or {}
            init = (f"{init}, won by {race['winner']} of {len(race.get('members', [])) + len(same)} starts"
                    + (f" ({', '.join(f'{n} = {o}' for n, o in same.items())}: each start run once)" if same else ""))
        if coarse.get("applied"):
            init = (f"{init}; first on {coarse['n_slots']} slots: {coarse['objective']:.4f} in "
                    f"{coarse['iterations']} iterations, {coarse['time']:.1f} s")
        nlp = self.options.get("nlp_solver") if self.method in ("nonconvex", "hybrid") else None
        step = self.options.get("joint_step")
        joint = (", full schedule-trajectory-power step" if step == "full"
                 else ", joint trajectory-power step, then the full one" if step == "staged"
                 else ", joint trajectory-power step" if step else "")
        return "\n".join([
            f"method     {self.method} (init {init}, objective {self.objective_name}{joint}"
            + (f", NLP solver {nlp})" if nlp else ")"),
            f"scenario   {self.scenario!r}",
            *([f"altitude   {float(self.altitude.min()):.1f}-{float(self.altitude.max()):.1f} m "
               f"(mean {float(self.altitude.mean()):.1f}; channel {self.scenario.channel.name})"]
              if self.scenario.variable_altitude else []),
            f"objective  {self.objective:.6f} bps/Hz" + (" (sum of log rates)" if self.scenario.objective(self.objective_name).kind == "log" else ""),
            f"user rates {rates}",
            f"min / mean {float(np.min(self.user_rates)):.4f} / {float(np.mean(self.user_rates)):.4f} bps/Hz"
            f" (upper bound {self.scenario.upper_bound:.4f})",
            f"iterations {self.iterations}, time {self.solve_time:.2f} s, faults {len(self.faults())}",
            *self._scale_line(),
            *self._polish_line(),
            f"check      {rep}",
        ])

    def _scale_line(self):
        """The summary's line on the options the solve took by the network's size, if any."""
        names = self.options.get("scale_defaults") or []
        if not names:
            return []
        given = ", ".join(f"{n} {self.options.get(n)}" for n in names)
        return [f"by size    {given} (the large-network defaults at M K N = {self.scenario.n_links} links)"]

    def _polish_line(self):
        """The summary's line on the polish rounds (hybrid, the full polish), if any ran."""
        pol = [h for h in self.history if h.get("phase") == "polish"]
        if not pol:
            return []
        before = next((h["objective"] for h in reversed(self.history) if h.get("phase") != "polish"), None)
        kind = "full" if any(h.get("blocks", {}).get("joint", {}).get("block") == "full" for h in pol) else "joint"
        gain = ""
        if before is not None and np.isfinite(before) and abs(before) > 0:
            gain = f", {100.0 * (pol[-1]['objective'] - before) / abs(before):+.2f} % over the BCD's end"
        return [f"polish     {len(pol)} {kind} round(s){gain}"]

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict:
        return _jsonable({
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "scenario": self.scenario.to_dict(),
            "method": self.method,
            "objective_name": self.objective_name,
            "objective": self.objective,
            "user_rates": self.user_rates,
            "trajectory": self.trajectory,
            "altitude": self.altitude,
            "power": self.power,
            "schedule": self.schedule,
            "history": self.history,
            "options": self.options,
            "solve_time": self.solve_time,
        })

    def save(self, path) -> None:
        """Write the solution (with its scenario and options) as JSON, atomically."""
        atomic_write_text(path, json.dumps(self.to_dict(), separators=(",", ":")))

    @classmethod
    def load(cls, path) -> "Solution":
        """Read a file written by :meth:`save`; raises :class:`ResultFileError` if it is unusable."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ResultFileError(f"result file: {path} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ResultFileError(f"result file: cannot read {path}: {exc}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ResultFileError(f"result file: {path} is truncated or corrupted (invalid JSON: {exc.msg})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ResultFileError(f"result file: {path} is not a uavcvx solution file")
        if data.get("version") != FORMAT_VERSION:
            raise ResultFileError(f"result file: {path} has unsupported version {data.get('version')!r}")
        try:
            sc = Scenario.from_dict(data["scenario"], source=f"{path}: scenario")
            sol = cls(
                scenario=sc,
                trajectory=np.array(data["trajectory"], dtype=float),
                power=np.array(data["power"], dtype=float),
                schedule=np.array(data["schedule"], dtype=float),
                user_rates=np.array(data["user_rates"], dtype=float),
                objective=_float(data["objective"]),
                objective_name=str(data["objective_name"]),
                method=str(data["method"]),
                history=list(data.get("history", [])),
                options=dict(data.get("options", {})),
                solve_time=float(data.get("solve_time", 0.0)),
                altitude=None if data.get("altitude") is None else np.array(data["altitude"], dtype=float),
            )
        except ScenarioError as exc:
            raise ResultFileError(f"result file: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ResultFileError(f"result file: {path} is missing or has a malformed field ({exc})") from None
        m, k, n = sc.n_uavs, sc.n_users, sc.n_slots
        if (sol.trajectory.shape != (m, n, 2) or sol.altitude.shape != (m, n) or sol.power.shape != (m, n)
                or sol.schedule.shape != (m, k, n) or sol.user_rates.shape != (k,)):
            raise ResultFileError(f"result file: {path} has arrays whose shapes do not match its scenario")
        return sol
