"""Air-to-ground channel models: the power gain as a function of altitude and horizontal distance.

A :class:`Channel` gives the (linear) power gain ``g(h, u)`` of a link from a UAV at altitude
``h`` [m] to a user at squared horizontal distance ``u`` [m^2], with its first and second
derivatives. Every block asks the scenario's channel (``Scenario.channel``) for gains; none
assumes a formula. Arrays broadcast (any shape), in SI units.

:class:`FreeSpace` is [23]'s model, ``beta0 / (h^2 + u)``. Its [23] SCA bound uses the exact
form ``beta / (h^2 + u)``, which a channel declares through :attr:`Channel.inverse_square`.

To add a channel: subclass :class:`Channel`, implement :meth:`Channel.derivatives` (and
:meth:`Channel.gain` if it can be computed more cheaply), set ``name``, and decorate it with
:func:`register`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .registry import Registry

__all__ = ["Channel", "FreeSpace", "CHANNELS", "register", "get_channel", "GainDerivatives"]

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


def get_channel(name, **params):
    """The registered channel ``name`` built with ``params``; ScenarioError if unknown."""
    cls = CHANNELS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ScenarioError(f"channel: expected one of {', '.join(CHANNELS)}, got {name!r}")
    return cls(**params)
