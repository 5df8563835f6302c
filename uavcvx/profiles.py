"""Backend settings ("solver profiles").

The editable copy lives in ``solvers/profiles.toml`` of a source checkout; it is read when
present (or from the file named by ``$UAVCVX_PROFILES``). :data:`DEFAULT_PROFILES` holds the
same values for an installed package.
"""
from __future__ import annotations

import copy
import os
import time
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import OptionsError

__all__ = ["DEFAULT_PROFILES", "TIME_LIMIT_KEYS", "profile", "profiles_path", "check_settings",
           "less_time_spent"]

DEFAULT_PROFILES = {
    "clarabel": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 100,
                 "time_limit": 120.0},
    "scs": {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 20000, "time_limit_secs": 30.0},
    "highs": {"time_limit": 120.0},
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000, "polishing": True,
             "time_limit": 60.0},
    "clarabel_relaxed": {"tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-5, "max_iter": 400},
    "scs_relaxed": {"eps_abs": 1e-5, "eps_rel": 1e-5},
    "osqp_relaxed": {"eps_abs": 1e-5, "eps_rel": 1e-5, "max_iter": 40000},
    "trust_constr": {"gtol": 1e-7, "xtol": 1e-10, "barrier_tol": 1e-8, "maxiter": 200,
                     "initial_barrier_parameter": 1e-4, "initial_barrier_tolerance": 1e-4},
    "ipopt": {"tol": 1e-7, "acceptable_tol": 1e-5, "max_iter": 300, "mu_init": 1e-4,
              "bound_push": 1e-8, "bound_frac": 1e-8, "max_wall_time": 120.0, "mumps_mem_percent": 100},
    # the full polish (schedule, trajectory and power in one NLP): over [ipopt], a higher cap
    "ipopt_full": {"max_iter": 3000},
}

#: Tables that override another: the settings they may hold are their base's.
_BASES = {"ipopt_full": "ipopt"}

#: The setting that bounds each backend's time [s]; the BCD driver lowers it to what is left of
#: ``solve(time_limit=...)``. IPOPT's ``max_wall_time`` is fixed when its model is compiled, so
#: a lower one is applied per call through its iteration callback (:mod:`uavcvx.blocks.ipopt`);
#: trust-constr's "time_limit" is this package's own, checked in trust-constr's callback.
TIME_LIMIT_KEYS = {"clarabel": "time_limit", "osqp": "time_limit", "scs": "time_limit_secs",
                   "highs": "time_limit", "ipopt": "max_wall_time", "trust-constr": "time_limit"}

_cache: dict | None = None


def profiles_path() -> Path | None:
    """The profiles file in use, or None when the built-in defaults are used."""
    env = os.environ.get("UAVCVX_PROFILES")
    if env:
        return Path(env)
    p = Path(__file__).resolve().parent.parent / "solvers" / "profiles.toml"
    return p if p.is_file() else None


def _known(table):
    """The settings a table may hold: its built-in keys (a ``*_relaxed`` table or one in
    :data:`_BASES`: its base's too)."""
    keys = dict(DEFAULT_PROFILES.get(table, {}))
    base = _BASES.get(table, table[: -len("_relaxed")] if table.endswith("_relaxed") else None)
    if base is not None:
        keys = {**DEFAULT_PROFILES.get(base, {}), **keys}
    return keys


def check_settings(table, settings, source="options"):
    """Validate backend settings against the built-in profile of ``table``; returns them.

    An unknown table, an unknown key, or a value of the wrong type (a float setting takes an
    int or a float, an int setting an int, a bool setting a bool) raises :class:`OptionsError`
    naming ``source``, the table and the key.
    """
    name = table.replace("-", "_")
    if name not in DEFAULT_PROFILES:
        raise OptionsError(f"{source}: unknown solver profile [{table}]; expected one of "
                           f"{', '.join(sorted(DEFAULT_PROFILES))}")
    if not isinstance(settings, dict):
        raise OptionsError(f"{source}: [{table}] must be a table of settings, got {type(settings).__name__}")
    known = _known(name)
    for key, val in settings.items():
        if key not in known:
            raise OptionsError(f"{source}: [{table}] has unknown setting {key!r}; known: {', '.join(sorted(known))}")
        ref = known[key]
        if isinstance(ref, bool):
            ok = isinstance(val, bool)
        elif isinstance(ref, int):
            ok = isinstance(val, int) and not isinstance(val, bool)
        else:
            ok = isinstance(val, (int, float)) and not isinstance(val, bool)
        if not ok:
            raise OptionsError(f"{source}: [{table}] {key} must be a {type(ref).__name__}, got {val!r}")
    return settings


def _load() -> dict:
    global _cache
    if _cache is None:
        data = copy.deepcopy(DEFAULT_PROFILES)
        path = profiles_path()
        if path is not None:
            try:
                with open(path, "rb") as fh:
                    tables = tomllib.load(fh)
            except (OSError, tomllib.TOMLDecodeError) as exc:
                raise OptionsError(f"solver profiles {path}: cannot be read ({exc})") from None
            for name, table in tables.items():
                check_settings(name, table, f"solver profiles {path}")
                data[name.replace("-", "_")].update(table)
        _cache = data
    return _cache


def profile(backend: str) -> dict:
    """A copy of the settings for ``backend`` ("clarabel", "scs", "highs", "osqp", "trust_constr")."""
    return dict(_load().get(backend.replace("-", "_"), {}))


def less_time_spent(options, since):
    """``options`` with any time limit in it (a :data:`TIME_LIMIT_KEYS` value) lowered by the
    seconds since ``since`` (a ``time.perf_counter()`` value): a block given what is left of
    the solve's time limit spends part of it building its program before the solver starts."""
    if not options or since is None:
        return options
    keys = set(TIME_LIMIT_KEYS.values()) & set(options)
    if not keys:
        return options
    spent = time.perf_counter() - since
    return {**options, **{k: max(float(options[k]) - spent, 1e-3) for k in keys}}
