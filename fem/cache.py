"""Small per-process caches of values that depend on the mesh alone (patterns, orderings, skins).

A sweep or a discovery builds one FE model per case, with the same mesh; what depends only on
the mesh is computed once per process and kept for the last few meshes or postures.
"""
from __future__ import annotations

from typing import Any, Hashable

__all__ = ["Recent"]


class Recent:
    """A mapping of at most ``size`` entries; putting one more drops the oldest."""

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self._items: dict[Hashable, Any] = {}

    def get(self, key: Hashable) -> Any:
        return self._items.get(key)

    def put(self, key: Hashable, value: Any) -> Any:
        """Keep ``value`` under ``key``; return it."""
        self._items.pop(key, None)
        while len(self._items) >= self.size:
            self._items.pop(next(iter(self._items)))
        self._items[key] = value
        return value

    def clear(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)
