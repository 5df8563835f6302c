"""The typed record of one BCD iteration: what the driver writes into ``Solution.history`` (as
:meth:`IterationRecord.to_dict`), passes to ``solve(callback=...)``, and what sweeps and
studies read back (:meth:`IterationRecord.from_dict`, ``Solution.records``)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

__all__ = ["IterationRecord"]


@dataclass(frozen=True)
class IterationRecord:
    """One BCD iteration (a record of ``Solution.history``, typed).

    Attributes
    ----------
    iteration : int, 1 for the first iteration after the start
    objective : float, the exact objective after the iteration [bps/Hz, or sum of logs for pf]
    lower_bound : float, the trajectory block's surrogate (lower-bound) value, NaN if none
    radius_q : float [m], radius_p : float [fraction of P_max], the trust radii after it
    time : float [s], since the solve began; iteration_time : float [s], of this iteration
    accepted : dict, block name -> whether its step was accepted
    faults : tuple of dict, the faults of this iteration and what was done about them
    start : str or None, the portfolio member this run started from, while starts race
    stopped : str or None, set on the last iteration: "converged", "max_iter", "time_limit",
        "callback" or "interrupted"
    phase : str, "bcd" (an iteration of the alternation), "polish" (a hybrid polish round) or,
        as the ``callback`` of ``solve(coarsen=...)`` sees them, "coarse" (an iteration of the
        coarse run)
    blocks : dict, block name -> that block's report (its attempts, each a BlockResult dict)
    trust_region_reset : bool, the trust regions were reset to their starting radii after it
    bound_switch : str or None, with a staged trajectory step: the stage the iterations after
        this one step with, when the stopping rule moved it on here instead of stopping the run
        (the bound "exp" of ``trajectory_bound="soc-exp"``, or "full", the full step of
        ``joint_step="staged"``)
    power_steps_switch : int or None, the power steps per iteration the iterations after this
        one take, when the stopping rule moved a run with deferred power steps
        (:attr:`uavcvx.bcd.BCDDriver.later_power_steps`) on to them here instead of stopping it
    focus_off : bool, with focused trajectory steps (``solve(focus=True)``, :mod:`uavcvx.focus`):
        the stopping rule turned them off here instead of stopping the run
    """

    iteration: int
    objective: float
    lower_bound: float = math.nan
    radius_q: float = math.nan
    radius_p: float = math.nan
    time: float = 0.0
    iteration_time: float = 0.0
    accepted: dict = field(default_factory=dict)
    faults: tuple = ()
    start: str | None = None
    stopped: str | None = None
    phase: str = "bcd"
    blocks: dict = field(default_factory=dict)
    trust_region_reset: bool = False
    bound_switch: str | None = None
    power_steps_switch: int | None = None
    focus_off: bool = False

    @classmethod
    def from_dict(cls, d):
        """From a history record (a dict as stored in ``Solution.history``)."""
        return cls(iteration=int(d["iteration"]), objective=float(d["objective"]),
                   lower_bound=float(d.get("lower_bound", math.nan)), radius_q=float(d.get("radius_q", math.nan)),
                   radius_p=float(d.get("radius_p", math.nan)), time=float(d.get("time", 0.0)),
                   iteration_time=float(d.get("iteration_time", 0.0)), accepted=dict(d.get("accepted") or {}),
                   faults=tuple(d.get("faults") or ()), start=d.get("start"), stopped=d.get("stopped"),
                   phase=str(d.get("phase") or "bcd"), blocks=dict(d.get("blocks") or {}),
                   trust_region_reset=bool(d.get("trust_region_reset", False)),
                   bound_switch=d.get("bound_switch"),
                   power_steps_switch=None if d.get("power_steps_switch") is None
                   else int(d["power_steps_switch"]), focus_off=bool(d.get("focus_off", False)))

    def attempts(self):
        """Every solver attempt of this iteration: ``(block name, attempt dict)`` pairs."""
        out = []
        for name, blk in self.blocks.items():
            if isinstance(blk, dict):
                out.extend((name, att) for att in (blk.get("attempts") or [blk]))
        return out

    def fallback_steps(self):
        """How many of this iteration's accepted steps came from a fallback backend."""
        return sum(1 for blk in self.blocks.values() if isinstance(blk, dict) and blk.get("fallback_used"))

    def to_dict(self):
        d = asdict(self)
        d["faults"] = list(self.faults)
        return d
