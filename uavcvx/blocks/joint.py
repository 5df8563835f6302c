"""The joint SCA step: trajectory and (log-)power together, for fixed schedule.

[23]'s BCD moves the trajectory with the power fixed, then the power with the trajectory fixed.
Near a BCD fixed point the two are strongly coupled: each trajectory step gains little, and the
power step after it gains several times more, so the run creeps. :class:`SCAJointBlock` takes
both in one convex step, in the log-power ``rho = log(p / p_max)``:

* the all-UAV log ``log(1 + sum_j exp(rho_j + log g - log(H^2 + u_j)))`` is convex in
  ``(rho, u)`` jointly (a log-sum-exp of convex arguments), so its tangent in both is a global
  lower bound: [23]'s tangent in ``u`` plus ``sum_j s^r_j / (1 + sum_i s^r_i) (rho_j - rho^r_j)``
  (``s^r_j`` the SNR terms at the expansion point);
* the interference log is [23]'s exponential-cone bound with ``log p_j`` a variable:
  ``z_j >= rho_j + log g - log(H^2 + S_j)``, still one exponential cone per needed link;
* ``rho`` in the box ``[max(rho^r - Delta_rho, log POWER_FLOOR), min(rho^r + Delta_rho, 0)]``.

The bound equals the rates at the expansion point ``(Q^r, P^r)`` with their gradient there and
lies below them elsewhere (:func:`~.trajectory.trajectory_lower_bound` with ``ref_power``;
tested), so the BCD stays monotone as before. Powers below :data:`POWER_FLOOR` (a silent UAV)
are expanded at the floor, and the step keeps them at or above it; the power block that follows
in each BCD iteration ([23]'s, exact in ``p``) can set them to zero again.

The program is [23]'s exponential-cone trajectory program with the M N ``rho`` columns added
(:func:`~.trajectory_direct.build`); only the "exp" bound, the direct assembly and Clarabel.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..derivatives import RateModel
from ..errors import OptionsError
from ..units import LENGTH_SCALE, LOG2E
from .base import BlockResult
from .trajectory import ASSEMBLERS, SCATrajectoryBlock, check_moving
from .trajectory_model import POWER_FLOOR, model_data

__all__ = ["SCAJointBlock", "JointPowerData", "joint_power_data", "RHO_RADIUS", "start_radius"]

#: The log-power trust radius at the trajectory's starting trust radius (:func:`start_radius`):
#: the power may change by a factor of up to e per step. It scales with the trajectory's radius
#: (shrinking with it on the retry ladder), at most this.
RHO_RADIUS = 1.0


def start_radius(scenario):
    """The BCD's starting trajectory trust radius [m] (:class:`uavcvx.bcd.BCDDriver`)."""
    return max(0.2 * scenario.user_radius, 10 * scenario.max_step, scenario.h_max)


@dataclass(frozen=True)
class JointPowerData:
    """The log-power variable of one joint step (internal units, ``(j, n) -> j N + n``).

    grho : ndarray (K, M N), the tangent's weight of ``rho_jn`` in each user's rate bound [bps/Hz]
    rho_r : ndarray (M N,), the expansion point ``log max(p^r / p_max, POWER_FLOOR)``
    lo, hi : ndarray (M N,), the box of ``rho`` (bounds and trust region)
    """

    grho: np.ndarray
    rho_r: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def joint_power_data(iu, qr, p, a, rho_radius):
    """The :class:`JointPowerData` about ``(qr, p)``.

    Parameters
    ----------
    iu : Internal; qr : ndarray (M, N, 2 or 3) [internal]; p : ndarray (M, N) [normalised power]
    a : ndarray (M, K, N), the schedule; rho_radius : float, the log-power trust radius
    """
    pf = np.maximum(p, POWER_FLOOR)
    ref = RateModel(iu, qr, pf, a)
    m, k, n = ref.s.shape
    big = ref.s.sum(axis=0)                                           # (K, N)
    g = LOG2E * ref.s * ref.a[None] / n / (1.0 + big)[None]          # (M, K, N)
    grho = np.transpose(g, (1, 0, 2)).reshape(k, m * n)
    rho_r = np.log(pf).ravel()
    lo = np.maximum(rho_r - rho_radius, np.log(POWER_FLOOR))
    hi = np.minimum(rho_r + rho_radius, 0.0)
    return JointPowerData(grho=grho, rho_r=rho_r, lo=np.minimum(lo, hi), hi=hi)


class SCAJointBlock(SCATrajectoryBlock):
    """The joint SCA step of trajectory and power (module docstring), solved by Clarabel.

    ``solve`` returns ``((trajectory (M, N, 2 or 3) [m], power (M, N) [W]), BlockResult)``; the
    BCD driver takes both (:attr:`moves_power`). The radius passed is the trajectory's trust
    radius [m]; the log-power's is ``RHO_RADIUS * min(1, radius / start_radius(scenario))``.

    Parameters
    ----------
    scenario : Scenario (an inverse-square channel, M > 1)
    objective : str or Objective
    """

    #: the driver takes the value as ``(trajectory, power)``
    moves_power = True

    def __init__(self, scenario, objective="min"):
        super().__init__(scenario, objective, model="direct", bound="exp")
        if scenario.n_uavs < 2:
            raise OptionsError("the joint trajectory-power step needs M > 1 (one UAV flies at full power)")
        self.radius0 = start_radius(scenario)

    def rho_radius(self, radius):
        """The log-power trust radius for a trajectory trust radius ``radius`` [m]."""
        return RHO_RADIUS * min(1.0, float(radius) / self.radius0)

    def _run(self, data, backend, options, t0):
        """Assemble and solve the program of ``data`` directly, timed from ``t0``:
        ``(x or None, Attempt, extras, build time [s], solve time [s])``."""
        x, att, extras, t_asm = ASSEMBLERS["direct"].solve(data, backend, options, started=t0)
        build = time.perf_counter() - t0 - att.wall_time + t_asm
        return x, att, extras, build, att.solve_time - t_asm

    def solve(self, trajectory, power, schedule, radius, backend="clarabel", options=None, moving=None):
        """One joint step about ``(trajectory, power)``.

        Parameters
        ----------
        trajectory : ndarray (M, N, 2) [m] (or positions (M, N, 3)), the expansion point
        power : ndarray (M, N) [W], the expansion point
        schedule : ndarray (M, K, N)
        radius : float [m], the trajectory's trust radius
        backend : "clarabel"
        moving : ndarray (M, N) bool, optional: the UAV-slots whose position and power the
            step may move, the others held (:func:`~.trajectory.check_moving`). Default: all.
        """
        if backend != "clarabel":
            raise OptionsError(f"backend: the joint SCA step takes clarabel, got {backend!r}")
        t0 = time.perf_counter()
        sc, iu = self.scenario, self.iu
        p = np.asarray(power, dtype=float) / sc.p_max
        a = np.asarray(schedule, dtype=float)
        qr = iu.q_in(trajectory)
        joint = joint_power_data(iu, qr, p, a, self.rho_radius(radius))
        moving = check_moving(sc, moving)
        data = model_data(iu, self.layout, self.objective, qr, p, a, float(radius) / LENGTH_SCALE, bound="exp",
                          moving=moving)
        data = dataclasses.replace(data, joint=joint)
        x, att, extras, build, solve_time = self._run(data, backend, options, t0)
        if x is None:
            return None, BlockResult(self.block, backend, att.status, False, build_time=build,
                                     solve_time=solve_time, extras=extras)
        mn = sc.n_uavs * sc.n_slots
        new_p = np.clip(np.exp(x[-mn:]).reshape(sc.n_uavs, sc.n_slots), 0.0, 1.0) * sc.p_max
        if moving is not None:
            new_p[~moving] = np.asarray(power, dtype=float)[~moving]
        q_m, res = self._step(x[:-mn], trajectory, new_p, a, backend, att, build, solve_time,
                              dict(extras, joint=True), ref_power=power, moving=moving)
        return (q_m, new_p), res

