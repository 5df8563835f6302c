"""Name -> class registries (objectives, channels): one class per concept, found by its name."""
from __future__ import annotations

__all__ = ["Registry"]


class Registry(dict):
    """A dict ``name -> class`` whose :meth:`register` is a class decorator.

    Parameters
    ----------
    kind : str, what is registered ("objective", "channel"), for messages
    """

    def __init__(self, kind):
        super().__init__()
        self.kind = kind

    def register(self, cls):
        """Class decorator: make ``cls`` available by ``cls.name`` (unique, non-empty)."""
        if not cls.name or cls.name in self:
            raise ValueError(f"{self.kind} name {cls.name!r} is empty or taken")
        self[cls.name] = cls
        return cls
