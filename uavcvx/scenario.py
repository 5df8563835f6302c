"""The problem instance: ground users, UAV fleet and physical limits, validated once."""
from __future__ import annotations

import json
import math
import numbers
import sys
from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .fileio import atomic_write_text
from .units import db_to_linear, dbm_to_watt

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Scenario", "as_rng"]

#: Fields a scenario TOML file may hold (``users`` and ``n_uavs`` and ``period`` are required).
TOML_FIELDS = (
    "users", "n_uavs", "period", "n_slots", "altitude", "v_max", "d_min", "p_max",
    "noise_dbm", "beta0_db", "weights", "channel", "v_climb",
)
_REQUIRED = ("users", "n_uavs", "period")


def as_rng(rng) -> np.random.Generator:
    """Turn ``rng`` (Generator, int seed or None) into a ``numpy.random.Generator``."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (numbers.Integral, np.integer)):
        return np.random.default_rng(rng)
    raise ScenarioError(f"rng: expected a numpy Generator, an int seed or None, got {rng!r}")


def _positive_finite(name, value, allow_zero=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name}: expected a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        kind = "a non-negative" if allow_zero else "a positive"
        raise ScenarioError(f"{name}: expected {kind} finite number, got {value!r}")
    return v


def _finite(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name}: expected a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v):
        raise ScenarioError(f"{name}: expected a finite number, got {value!r}")
    return v


def _count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ScenarioError(f"{name}: expected an integer, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ScenarioError(f"{name}: expected an integer >= {minimum}, got {value}")
    return value


def _channel(value, beta0):
    from .channels import Channel, FreeSpace, get_channel

    if value is None or (isinstance(value, str) and value == FreeSpace.name):
        return FreeSpace(beta0)
    if isinstance(value, str):
        value = {"name": value}
    if isinstance(value, dict):
        params = dict(value)
        name = params.pop("name", None)
        params.setdefault("beta0", beta0)
        value = get_channel(name, **params)
    if isinstance(value, Channel):
        with_beta0 = getattr(value, "with_beta0", None)
        return with_beta0(beta0) if with_beta0 is not None else value
    raise ScenarioError(f"channel: expected a name, a table or a uavcvx Channel, got {value!r}")


def _altitude(value):
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = list(np.ravel(np.asarray(value, dtype=object)))
        if len(vals) != 2:
            raise ScenarioError(f"altitude: expected a number or a range (h_min, h_max), got {value!r}")
        lo = _positive_finite("altitude", vals[0])
        hi = _positive_finite("altitude", vals[1])
        if not lo < hi:
            raise ScenarioError(f"altitude: the range needs h_min < h_max, got ({lo:g}, {hi:g})")
        return (lo, hi)
    return _positive_finite("altitude", value)


def _weights(value, k):
    if value is None:
        w = np.ones(k)
    else:
        try:
            w = np.array(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ScenarioError(f"weights: expected {k} positive numbers, got {value!r}") from None
        if w.shape != (k,):
            raise ScenarioError(f"weights: expected one weight per user ({k}), got {w.size}")
        bad = ~(np.isfinite(w) & (w > 0))
        if np.any(bad):
            raise ScenarioError(f"weights: every weight must be positive and finite, got {w[bad][0]!r} "
                                f"for user {int(np.flatnonzero(bad)[0])}")
    w.setflags(write=False)
    return w


@dataclass(frozen=True, eq=False)
class Scenario:
    """A multi-UAV downlink instance in SI units.

    Parameters
    ----------
    users : array_like, shape (K, 2) [m]
        Horizontal positions of the K ground users.
    n_uavs : int
        Number of UAVs M.
    period : float [s]
        Flight period T; each UAV flies a closed path, ``q_m[1] = q_m[N]``.
    n_slots : int, optional
        Number of slots N; defaults to ``round(2 * period)`` (slot length 0.5 s).
    altitude : float or (float, float) [m]
        A common fixed flight altitude H; or a range ``(h_min, h_max)``, which makes the
        altitude a variable of every UAV and slot (3-D flight).
    v_max : float [m/s]
        Speed limit; a UAV moves at most ``v_max * period / n_slots`` metres per slot.
    d_min : float [m]
        Minimum horizontal distance between any two UAVs in every slot.
    p_max : float [W]
        Transmit power limit per UAV.
    noise_dbm : float [dBm]
        Noise power sigma^2.
    beta0_db : float [dB]
        Channel power gain at 1 m (free-space, line of sight).
    weights : array_like, shape (K,), optional
        User priorities, positive and finite (default all ones); used by the weighted
        objectives ``weighted-min`` (maximise min_k R_k / w_k) and ``weighted-sum``.
    v_climb : float [m/s]
        Vertical speed limit (variable altitude only): ``|h_m[n+1] - h_m[n]| <= v_climb delta``.
    channel : str, dict or Channel, optional
        The channel model (:mod:`uavcvx.channels`): "free-space" (the default, [23]'s
        ``beta0 / (H^2 + d^2)`` with ``beta0`` from ``beta0_db``), "suburban", "urban",
        "dense-urban", "high-rise" (probabilistic line of sight), a table ``{"name": ...,
        parameters...}`` (as in TOML), or a :class:`~uavcvx.channels.Channel`. A channel
        without its own ``beta0`` takes the scenario's.

    Raises
    ------
    ScenarioError
        On any invalid field; the message names the field and the value.
    """

    users: np.ndarray
    n_uavs: int
    period: float
    n_slots: int | None = None
    altitude: float = 100.0
    v_max: float = 50.0
    d_min: float = 100.0
    p_max: float = 0.1
    noise_dbm: float = -110.0
    beta0_db: float = -60.0
    weights: np.ndarray | None = None
    channel: object = None
    v_climb: float = 5.0

    def __post_init__(self):
        set_ = object.__setattr__
        try:
            users = np.array(self.users, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f"users: expected a (K, 2) array of numbers, got {self.users!r}") from None
        if users.ndim == 1 and users.size == 2:
            users = users.reshape(1, 2)
        if users.ndim != 2 or users.shape[1] != 2:
            raise ScenarioError(f"users: expected shape (K, 2), got shape {users.shape}")
        if users.shape[0] == 0:
            raise ScenarioError("users: at least one user is needed, got 0")
        if not np.all(np.isfinite(users)):
            bad = users[~np.all(np.isfinite(users), axis=1)][0]
            raise ScenarioError(f"users: coordinates must be finite, got {bad.tolist()}")
        users.setflags(write=False)
        set_(self, "users", users)
        set_(self, "n_uavs", _count("n_uavs", self.n_uavs, 1))
        set_(self, "period", _positive_finite("period", self.period))
        n_slots = self.n_slots
        if n_slots is None:
            n_slots = max(int(round(2.0 * self.period)), 1)
        set_(self, "n_slots", _count("n_slots", n_slots, 3))
        set_(self, "altitude", _altitude(self.altitude))
        set_(self, "v_climb", _positive_finite("v_climb", self.v_climb))
        set_(self, "v_max", _positive_finite("v_max", self.v_max))
        set_(self, "d_min", _positive_finite("d_min", self.d_min, allow_zero=True))
        set_(self, "p_max", _positive_finite("p_max", self.p_max))
        set_(self, "noise_dbm", _finite("noise_dbm", self.noise_dbm))
        set_(self, "beta0_db", _finite("beta0_db", self.beta0_db))
        set_(self, "weights", _weights(self.weights, users.shape[0]))
        set_(self, "channel", _channel(self.channel, self.beta0))
        if self.snr_ref <= 0 or not math.isfinite(self.snr_ref):
            raise ScenarioError(
                f"p_max, beta0_db, noise_dbm: reference SNR p_max*beta0/noise must be finite and "
                f"positive, got {self.snr_ref!r}")
        if self.n_uavs > 1 and self.d_min > self.d_min_limit:
            raise ScenarioError(
                f"d_min: {self.d_min:g} m cannot be met by {self.n_uavs} UAVs that stay within "
                f"reach of the users (largest feasible here: {self.d_min_limit:.6g} m)")

    # ------------------------------------------------------------------ derived quantities
    @property
    def n_users(self) -> int:
        """Number of users K."""
        return int(self.users.shape[0])

    @property
    def n_links(self) -> int:
        """Number of UAV-user-slot links M K N (the size that the thresholds of the solvers'
        defaults are stated in)."""
        return self.n_uavs * self.n_users * self.n_slots

    @property
    def slot_length(self) -> float:
        """Slot length delta = T / N [s]."""
        return self.period / self.n_slots

    @property
    def variable_altitude(self) -> bool:
        """Is the altitude a variable (``altitude=(h_min, h_max)``)?"""
        return isinstance(self.altitude, tuple)

    @property
    def h_min(self) -> float:
        """Lowest altitude [m] (the fixed altitude H when it is fixed)."""
        return self.altitude[0] if self.variable_altitude else self.altitude

    @property
    def h_max(self) -> float:
        """Highest altitude [m] (the fixed altitude H when it is fixed)."""
        return self.altitude[1] if self.variable_altitude else self.altitude

    @property
    def max_climb(self) -> float:
        """Largest altitude change in one slot, v_climb * delta [m]."""
        return self.v_climb * self.slot_length

    @property
    def max_step(self) -> float:
        """Largest distance a UAV may fly in one slot, S_max = v_max * delta [m]."""
        return self.v_max * self.slot_length

    @property
    def noise(self) -> float:
        """Noise power sigma^2 [W]."""
        return float(dbm_to_watt(self.noise_dbm))

    @property
    def beta0(self) -> float:
        """Channel power gain at the reference distance of 1 m (linear)."""
        return float(db_to_linear(self.beta0_db))

    @property
    def snr_ref(self) -> float:
        """``p_max * beta0 / noise`` [m^2]: the SNR at 1 m, full power."""
        return self.p_max * self.beta0 / self.noise

    @property
    def centre(self) -> np.ndarray:
        """Mean user position [m], shape (2,)."""
        return self.users.mean(axis=0)

    @property
    def user_radius(self) -> float:
        """Largest distance from the mean user position to a user, r_u [m]."""
        return float(np.max(np.linalg.norm(self.users - self.centre, axis=1)))

    @property
    def reach_radius(self) -> float:
        """Radius of the disc (about :attr:`centre`) within which the UAVs are expected to fly [m].

        It is the user radius plus the distance a UAV covers in one period; a UAV further out
        can neither reach a user nor come back within the period.
        """
        return self.user_radius + self.v_max * self.period

    @property
    def d_min_limit(self) -> float:
        """Largest d_min that M UAVs can keep inside :attr:`reach_radius` (points on a circle)."""
        m = self.n_uavs
        if m <= 1:
            return math.inf
        return 2.0 * self.reach_radius * math.sin(math.pi / m) if m > 2 else 2.0 * self.reach_radius

    @property
    def hover_rate(self) -> float:
        """Rate of a UAV directly above its user, no interference: log2(1 + p_max g(H, 0) / sigma^2)
        (free space: log2(1 + p_max beta0 / (H^2 sigma^2))); for a variable altitude, at the best
        altitude of the range (found on a grid of 4001 altitudes)."""
        h = np.linspace(self.h_min, self.h_max, 4001) if self.variable_altitude else self.altitude
        return float(np.log2(1.0 + self.p_max * np.max(self.channel.gain(h, 0.0)) / self.noise))

    @property
    def upper_bound(self) -> float:
        """Upper bound on the max-min (and mean) rate, ``min(M, K)/K * hover_rate`` ([23] eq. (41))."""
        return min(self.n_uavs, self.n_users) / self.n_users * self.hover_rate

    def objective(self, name):
        """The :class:`~uavcvx.objectives.Objective` ``name`` with this scenario's user weights."""
        from .objectives import get_objective

        return get_objective(name, self.weights)

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def random(cls, n_users, n_uavs, period, side=2000.0, rng=None, **kwargs) -> "Scenario":
        """Users uniform in a ``side`` x ``side`` square [m]; other fields as in the constructor."""
        k = _count("n_users", n_users, 1)
        side = _positive_finite("side", side)
        gen = as_rng(rng)
        users = gen.uniform(0.0, side, size=(k, 2))
        return cls(users=users, n_uavs=n_uavs, period=period, **kwargs)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        data = self.to_dict()
        data.update(changes)
        if "period" in changes and "n_slots" not in changes:
            data["n_slots"] = None
        return Scenario(**data)

    def to_dict(self) -> dict:
        """Plain-Python dictionary of the fields (JSON/TOML ready)."""
        return {
            "users": self.users.tolist(),
            "n_uavs": self.n_uavs,
            "period": self.period,
            "n_slots": self.n_slots,
            "altitude": list(self.altitude) if self.variable_altitude else self.altitude,
            "v_max": self.v_max,
            "d_min": self.d_min,
            "p_max": self.p_max,
            "noise_dbm": self.noise_dbm,
            "beta0_db": self.beta0_db,
            **({} if np.all(self.weights == 1.0) else {"weights": self.weights.tolist()}),
            **({} if self._default_channel() else {"channel": self.channel.to_dict()}),
            **({} if self.v_climb == 5.0 else {"v_climb": self.v_climb}),
        }

    def _default_channel(self):
        from .channels import FreeSpace

        return self.channel == FreeSpace(self.beta0)

    @classmethod
    def from_dict(cls, data: dict, source: str = "scenario") -> "Scenario":
        """Build from a dictionary such as :meth:`to_dict` returns; unknown keys are errors."""
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: expected a table of scenario fields, got {type(data).__name__}")
        unknown = sorted(set(data) - set(TOML_FIELDS))
        if unknown:
            raise ScenarioError(f"{source}: unknown field {unknown[0]!r} (known: {', '.join(TOML_FIELDS)})")
        missing = [f for f in _REQUIRED if f not in data]
        if missing:
            raise ScenarioError(f"{source}: missing required field {missing[0]!r}")
        return cls(**data)

    @classmethod
    def from_toml(cls, path) -> "Scenario":
        """Read a scenario from a TOML file (fields at top level or under ``[scenario]``)."""
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ScenarioError(f"scenario file: {path} does not exist") from None
        except OSError as exc:
            raise ScenarioError(f"scenario file: cannot read {path}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"scenario file: {path} is not valid TOML ({exc})") from None
        if "scenario" in data and isinstance(data["scenario"], dict):
            data = data["scenario"]
        return cls.from_dict(data, source=str(path))

    def to_toml(self, path) -> None:
        """Write the scenario as a TOML file that :meth:`from_toml` reads back exactly."""
        atomic_write_text(path, self.to_toml_string())

    def to_toml_string(self) -> str:
        """The TOML text of :meth:`to_toml`."""
        lines = ["# uavcvx scenario (SI units: m, s, W)"]
        for key, value in self.to_dict().items():
            if key == "users":
                continue
            if isinstance(value, dict):  # an inline table
                items = ", ".join(f"{k} = {json.dumps(v) if isinstance(v, str) else repr(v)}" for k, v in value.items())
                lines.append(f"{key} = {{ {items} }}")
            else:
                lines.append(f"{key} = {value!r}")
        lines.append("users = [")
        for x, y in self.users.tolist():
            lines.append(f"  [{x!r}, {y!r}],")
        lines.append("]")
        return "\n".join(lines) + "\n"

    def __repr__(self):
        return (f"Scenario(K={self.n_users}, M={self.n_uavs}, T={self.period:g} s, N={self.n_slots}, "
                f"H={self._altitude_text()} m, v_max={self.v_max:g} m/s, d_min={self.d_min:g} m, "
                f"p_max={self.p_max:g} W)")

    def _altitude_text(self):
        return f"{self.h_min:g}-{self.h_max:g}" if self.variable_altitude else f"{self.altitude:g}"

    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash((self.users.tobytes(), self.n_uavs, self.period, self.n_slots, self.altitude, self.v_climb,
                     self.v_max, self.d_min, self.p_max, self.noise_dbm, self.beta0_db,
                     self.weights.tobytes(), self.channel))


def default_scenario() -> Scenario:
    """The built-in default: the seed paper's 3 UAVs and 6 users, T = 90 s, fixed seed.

    Users are drawn uniformly in a 2 km x 2 km square with seed 2018; d_min = 100 m as in [23].
    """
    return Scenario.random(6, 3, 90.0, side=2000.0, rng=2018)

