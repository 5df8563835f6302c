"""The exception family raised for errors a user can cause."""
from __future__ import annotations


class UavcvxError(Exception):
    """Base class of every error uavcvx raises on purpose."""


class ScenarioError(UavcvxError, ValueError):
    """A scenario field (or a TOML file describing one) is invalid.

    The message names the field and the offending value.
    """


class OptionsError(UavcvxError, ValueError):
    """An option of :func:`uavcvx.solve` (method, objective, init, backend, ...) is invalid."""


class ResultFileError(UavcvxError, ValueError):
    """A saved result file is missing, unreadable, truncated or corrupted."""
