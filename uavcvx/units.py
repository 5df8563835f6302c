"""Unit conversions: the one place where dB, dBm and internal scaled units are handled.

The public API speaks SI units (metres, watts, seconds).  The solvers work internally in

* lengths in kilometres (``LENGTH_SCALE`` metres per internal unit), and
* power normalised by ``p_max`` with the noise power normalised to one,

so that the reference SNR ``p_max * beta0 / (noise * LENGTH_SCALE**2)`` is of order ten for the
default parameters instead of ``1e7`` m^2 (the README's "Internal units").
"""
from __future__ import annotations

import numpy as np

LENGTH_SCALE = 1000.0  #: metres per internal length unit (km)
LOG2E = 1.0 / np.log(2.0)  #: log2(e), converts natural logs to bits


def db_to_linear(db):
    """Power ratio in dB -> linear ratio."""
    return 10.0 ** (np.asarray(db, dtype=float) / 10.0)


def linear_to_db(x):
    """Linear power ratio -> dB."""
    return 10.0 * np.log10(np.asarray(x, dtype=float))


def dbm_to_watt(dbm):
    """Power in dBm -> watts."""
    return 10.0 ** ((np.asarray(dbm, dtype=float) - 30.0) / 10.0)


def watt_to_dbm(w):
    """Power in watts -> dBm."""
    return 10.0 * np.log10(np.asarray(w, dtype=float)) + 30.0


def from_internal_length(x):
    """Internal length units (km) -> metres."""
    return np.asarray(x, dtype=float) * LENGTH_SCALE
