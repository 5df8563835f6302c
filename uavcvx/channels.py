"""Air-to-ground channel models: the power gain as a function of altitude and horizontal distance.

A :class:`Channel` gives the (linear) power gain ``g(h, u)`` of a link from a UAV at altitude
``h`` [m] to a user at squared horizontal distance ``u`` [m^2], with its first and second
derivatives. Every block asks the scenario's channel (``Scenario.channel``) for gains; none
assumes a formula. Arrays broadcast (any shape), in SI units.

:class:`FreeSpace` is [23]'s model, ``beta0 / (h^2 + u)``. Its [23] SCA bound uses the exact
form ``beta / (h^2 + u)``, which a channel declares through :attr:`Channel.inverse_square`.

To add a channel: subclass :class:`Channel`, implement :meth:`Channel.derivatives` (and
:meth:`Channel.gain` if it can be computed more cheaply), set ``name``, and decorate it with
:func:`register`. A channel with a feature too sharp for Newton steps may also return a smoother
neighbour from :meth:`Channel.smoothed`, on which the non-convex blocks then build their NLPs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .registry import Registry

__all__ = ["Channel", "FreeSpace", "ProbabilisticLoS", "Suburban", "Urban", "DenseUrban", "HighRise",
           "CHANNELS", "register", "get_channel", "GainDerivatives", "ELEVATION_FLOOR", "NLP_ELEVATION_FLOOR",
           "SMOOTH_MIN_SLOPE"]

#: name -> Channel subclass.
CHANNELS = Registry("channel")
#: Class decorator: make a subclass available as ``Scenario(channel=cls.name)``.
register = CHANNELS.register


@dataclass(frozen=True)
class GainDerivatives:
    """``g`` and its derivatives at ``(h, u)``; each has the broadcast shape of ``h`` and ``u``.

    Attributes
    ----------
    g : linear power gain; g_u [1/m^2], g_uu [1/m^4]; g_h [1/m], g_hh [1/m^2], g_hu [1/m^3]
    """

    g: np.ndarray
    g_u: np.ndarray
    g_uu: np.ndarray
    g_h: np.ndarray
    g_hh: np.ndarray
    g_hu: np.ndarray


class Channel:
    """A channel model; instances are immutable and compare by their parameters."""

    name = ""

    def gain(self, h, u):
        """Power gain ``g(h, u)`` (linear) at altitude ``h`` [m], squared distance ``u`` [m^2]."""
        return self.derivatives(h, u).g

    def derivatives(self, h, u) -> GainDerivatives:
        """``g`` with its first and second derivatives in ``u`` and ``h``."""
        raise NotImplementedError

    def derivatives_u(self, h, u):
        """``(g, g_u, g_uu)`` only (fixed altitude: the blocks' hot path)."""
        d = self.derivatives(h, u)
        return d.g, d.g_u, d.g_uu

    @property
    def inverse_square(self):
        """``beta`` if the gain is exactly ``beta / (h^2 + u)`` for all h, u (else None)."""
        return None

    def smoothed(self):
        """The channel whose gain the non-convex blocks' NLPs are built on (default: this one).

        A channel with a sharp feature (:class:`ProbabilisticLoS`' peak right above a user)
        returns a smoother neighbour of itself; every NLP step is still judged, and reported,
        with the scenario's own channel."""
        return self

    def to_dict(self):
        """JSON/TOML-ready description (``name`` plus parameters)."""
        raise NotImplementedError

    def __eq__(self, other):
        return isinstance(other, Channel) and self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash(tuple(sorted(self.to_dict().items())))


@register
class FreeSpace(Channel):
    """Free-space line of sight ([23]): ``g = beta0 / (h^2 + u)``.

    Parameters
    ----------
    beta0 : float, the power gain at the reference distance of 1 m (linear)
    """

    name = "free-space"

    def __init__(self, beta0):
        beta0 = float(beta0)
        if not (np.isfinite(beta0) and beta0 > 0):
            raise ScenarioError(f"beta0: expected a positive finite gain, got {beta0!r}")
        self.beta0 = beta0

    def gain(self, h, u):
        return self.beta0 / (np.square(h) + u)

    def derivatives(self, h, u):
        h = np.asarray(h, dtype=float)
        d = np.square(h) + u
        g = self.beta0 / d
        return GainDerivatives(g=g, g_u=-g / d, g_uu=2.0 * g / d**2, g_h=-2.0 * h * g / d,
                               g_hh=(8.0 * h**2 / d - 2.0) * g / d, g_hu=4.0 * h * g / d**2)

    def derivatives_u(self, h, u):
        d = np.square(h) + u
        g = self.beta0 / d
        return g, -g / d, 2.0 * g / d**2

    @property
    def inverse_square(self):
        return self.beta0

    def to_dict(self):
        return {"name": self.name, "beta0": self.beta0}

    def __repr__(self):
        return f"FreeSpace(beta0={self.beta0:g})"


#: Horizontal distance floor [m] in the elevation angle of :class:`ProbabilisticLoS`:
#: ``theta = atan(h / sqrt(u + ELEVATION_FLOOR^2))``. Without it the gain has a cusp right above
#: the user (theta's derivative in u is infinite at u = 0); with it the gain is twice
#: differentiable everywhere. It changes the gain by at most 6e-7, 4e-6 and 7e-5 (relative) in
#: the suburban, urban and dense-urban environments and 3.5e-3 in the high-rise one, where the
#: LoS probability still rises steeply near 90 degrees (worst case directly above the user at
#: 20 m; measured over h in [20, 1000] m and every distance, tested).
ELEVATION_FLOOR = 0.1

#: The elevation floor [m] of the channel the non-convex blocks' NLPs are built on
#: (:meth:`ProbabilisticLoS.smoothed`). With the 0.1 m floor the gain right above a user is a
#: peak 0.1 m wide, and max-min designs hover right on it (most served links within 0.1 m in
#: the high-rise environment); IPOPT's Newton steps cannot settle on a peak that narrow and ran
#: to their iteration caps there. On a 1 m floor they converge, and each step is still judged
#: with the scenario's own gain (solvers/README.md, "The non-convex polish under each channel").
NLP_ELEVATION_FLOOR = 1.0

#: The LoS probability's slope right above a user, ``dP/dtheta`` at 90 degrees [1/deg], from
#: which an environment's NLPs take the wider floor. The peak's sharpness is proportional to
#: it: 3e-16, 4e-6, 2.5e-4 and 1.0e-2 in the suburban, urban, dense-urban and high-rise
#: environments. Only the high-rise one made IPOPT run to its caps (207 capped calls in 36
#: solves, against 3 in the 108 of the other three, where the wider floor only moved the
#: non-convex answers both ways).
SMOOTH_MIN_SLOPE = 1e-3


def _finite_param(name, value, positive=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"channel {name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or (positive and v <= 0):
        raise ScenarioError(f"channel {name}: expected a {'positive ' if positive else ''}finite number, got {value!r}")
    return v


@register
class ProbabilisticLoS(Channel):
    """Probabilistic line of sight (Al-Hourani, Kandeepan and Lardner, IEEE WCL 2014): the
    expected gain over LoS and NLoS,

    .. math::
        g = \\frac{\\beta_0}{h^2 + u} \\big(P\\,10^{-\\eta_{LoS}/10} + (1 - P)\\,10^{-\\eta_{NLoS}/10}\\big),
        \\quad P = \\frac{1}{1 + a e^{-b (\\theta - a)}},
        \\quad \\theta = \\tfrac{180}{\\pi} \\arctan\\frac{h}{\\sqrt{u + r_0^2}}

    with the elevation angle theta in degrees and ``r_0`` the elevation floor (:data:`ELEVATION_FLOOR`
    unless given).

    Parameters
    ----------
    a, b : float, the environment's S-curve parameters (a > 0, b > 0)
    eta_los_db, eta_nlos_db : float [dB], mean excess losses over free space
    beta0 : float, the free-space gain at 1 m (linear); a scenario fills it from ``beta0_db``
        when it is not given
    elevation_floor : float [m], ``r_0`` (default :data:`ELEVATION_FLOOR`; it appears in
        :meth:`to_dict` only when it differs from the default)
    """

    name = "probabilistic-los"
    defaults = {}

    def __init__(self, a=None, b=None, eta_los_db=None, eta_nlos_db=None, beta0=None, elevation_floor=None):
        d = self.defaults
        vals = {"a": a, "b": b, "eta_los_db": eta_los_db, "eta_nlos_db": eta_nlos_db}
        for key, v in vals.items():
            if v is None:
                if key not in d:
                    raise ScenarioError(f"channel {key}: {self.name!r} needs a value for {key}")
                vals[key] = d[key]
        self.a = _finite_param("a", vals["a"], positive=True)
        self.b = _finite_param("b", vals["b"], positive=True)
        self.eta_los_db = _finite_param("eta_los_db", vals["eta_los_db"])
        self.eta_nlos_db = _finite_param("eta_nlos_db", vals["eta_nlos_db"])
        self.beta0 = None if beta0 is None else _finite_param("beta0", beta0, positive=True)
        self.elevation_floor = (ELEVATION_FLOOR if elevation_floor is None
                                else _finite_param("elevation_floor", elevation_floor, positive=True))
        self._los = 10.0 ** (-self.eta_los_db / 10.0)
        self._nlos = 10.0 ** (-self.eta_nlos_db / 10.0)

    def with_beta0(self, beta0):
        """The same environment with ``beta0`` set (when it was not given)."""
        return self if self.beta0 is not None else self._with(beta0=beta0)

    def _with(self, **changes):
        """The same environment with the parameters in ``changes`` replaced."""
        p = self.to_dict()
        p.pop("name")
        p.update(changes)
        return type(self)(**p)

    def peak_slope(self):
        """``dP/dtheta`` [1/deg] right above a user (theta = 90 degrees)."""
        p = 1.0 / (1.0 + self.a * np.exp(-self.b * (90.0 - self.a)))
        return float(self.b * p * (1.0 - p))

    def smoothed(self):
        """The same environment on an elevation floor of at least :data:`NLP_ELEVATION_FLOOR`
        where its peak right above a user is sharp (:meth:`peak_slope` at least
        :data:`SMOOTH_MIN_SLOPE`); otherwise this channel itself."""
        if self.elevation_floor >= NLP_ELEVATION_FLOOR or self.peak_slope() < SMOOTH_MIN_SLOPE:
            return self
        return self._with(elevation_floor=NLP_ELEVATION_FLOOR)

    def los_probability(self, h, u):
        """``P_LoS`` at altitude ``h`` [m] and squared horizontal distance ``u`` [m^2]."""
        theta = np.degrees(np.arctan2(h, np.sqrt(u + self.elevation_floor**2)))
        return 1.0 / (1.0 + self.a * np.exp(-self.b * (theta - self.a)))

    def gain(self, h, u):
        p = self.los_probability(h, u)
        return self.beta0 / (np.square(h) + u) * (self._nlos + (self._los - self._nlos) * p)

    def derivatives(self, h, u):
        h = np.asarray(h, dtype=float)
        u = np.asarray(u, dtype=float)
        c = 180.0 / np.pi
        s = np.sqrt(u + self.elevation_floor**2)
        t = h / s
        # theta = c atan(t), t = h / s, s = sqrt(u + r0^2)
        th_t = c / (1.0 + t**2)
        th_tt = -2.0 * c * t / (1.0 + t**2) ** 2
        t_h, t_u = 1.0 / s, -h / (2.0 * s**3)
        t_uu, t_hu = 3.0 * h / (4.0 * s**5), -1.0 / (2.0 * s**3)
        th_h, th_u = th_t * t_h, th_t * t_u
        th_hh = th_tt * t_h**2
        th_uu = th_tt * t_u**2 + th_t * t_uu
        th_hu = th_tt * t_h * t_u + th_t * t_hu
        theta = c * np.arctan(t)
        e = self.a * np.exp(-self.b * (theta - self.a))
        p = 1.0 / (1.0 + e)
        p1 = self.b * p * (1.0 - p)
        p2 = self.b * p1 * (1.0 - 2.0 * p)
        delta = self._los - self._nlos
        f = self._nlos + delta * p
        f_h, f_u = delta * p1 * th_h, delta * p1 * th_u
        f_hh = delta * (p2 * th_h**2 + p1 * th_hh)
        f_uu = delta * (p2 * th_u**2 + p1 * th_uu)
        f_hu = delta * (p2 * th_h * th_u + p1 * th_hu)
        dd = np.square(h) + u
        ell = self.beta0 / dd
        l_u, l_uu = -ell / dd, 2.0 * ell / dd**2
        l_h, l_hh, l_hu = -2.0 * h * ell / dd, (8.0 * h**2 / dd - 2.0) * ell / dd, 4.0 * h * ell / dd**2
        return GainDerivatives(g=ell * f, g_u=l_u * f + ell * f_u, g_uu=l_uu * f + 2 * l_u * f_u + ell * f_uu,
                               g_h=l_h * f + ell * f_h, g_hh=l_hh * f + 2 * l_h * f_h + ell * f_hh,
                               g_hu=l_hu * f + l_h * f_u + l_u * f_h + ell * f_hu)

    def to_dict(self):
        d = {"name": self.name, "a": self.a, "b": self.b, "eta_los_db": self.eta_los_db,
             "eta_nlos_db": self.eta_nlos_db}
        if self.beta0 is not None:
            d["beta0"] = self.beta0
        if self.elevation_floor != ELEVATION_FLOOR:
            d["elevation_floor"] = self.elevation_floor
        return d

    def __repr__(self):
        floor = "" if self.elevation_floor == ELEVATION_FLOOR else f", elevation_floor={self.elevation_floor:g}"
        return (f"{type(self).__name__}(a={self.a:g}, b={self.b:g}, eta_los_db={self.eta_los_db:g}, "
                f"eta_nlos_db={self.eta_nlos_db:g}{floor})")


def _environment(name, a, b, eta_los_db, eta_nlos_db, doc):
    cls = type(name.title().replace("-", ""), (ProbabilisticLoS,),
               {"name": name, "defaults": {"a": a, "b": b, "eta_los_db": eta_los_db, "eta_nlos_db": eta_nlos_db},
                "__doc__": doc})
    return register(cls)


#: The four environments of Al-Hourani et al. (2 GHz fits): a, b, eta_LoS, eta_NLoS [dB].
Suburban = _environment("suburban", 4.88, 0.43, 0.1, 21.0, "Suburban: a 4.88, b 0.43, 0.1 / 21 dB.")
Urban = _environment("urban", 9.61, 0.16, 1.0, 20.0, "Urban: a 9.61, b 0.16, 1.0 / 20 dB.")
DenseUrban = _environment("dense-urban", 12.08, 0.11, 1.6, 23.0, "Dense urban: a 12.08, b 0.11, 1.6 / 23 dB.")
HighRise = _environment("high-rise", 27.23, 0.08, 2.3, 34.0, "High-rise urban: a 27.23, b 0.08, 2.3 / 34 dB.")


def get_channel(name, **params):
    """The registered channel ``name`` built with ``params``; ScenarioError if unknown."""
    cls = CHANNELS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ScenarioError(f"channel: expected one of {', '.join(CHANNELS)}, got {name!r}")
    try:
        return cls(**params)
    except TypeError as exc:
        raise ScenarioError(f"channel: bad parameters for {name!r}: {exc}") from None
