"""The exchanged data of a window as one vector: named fields with their own scales."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Fields"]


@dataclass(frozen=True)
class Fields:
    """Layout of the coupled vector: field name -> (labels, scale in SI units).

    ``scale`` makes the fields comparable for the acceleration (1 mN m of joint
    moment against 1 N of tendon force, say); convergence is measured per field in
    its own unit.
    """

    layout: tuple[tuple[str, tuple[str, ...], float], ...]

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, labels, _ in self.layout:
            out[name] = slice(start, start + len(labels))
            start += len(labels)
        return out

    @property
    def size(self) -> int:
        return sum(len(labels) for _, labels, _ in self.layout)

    def scale_vector(self) -> np.ndarray:
        return np.concatenate([np.full(len(labels), scale) for _, labels, scale in self.layout])

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """Scaled vector from {field: values in SI}."""
        return np.concatenate([np.asarray(values[n], float) for n, _, _ in self.layout]) / self.scale_vector()

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """{field: values in SI} from a scaled vector."""
        y = np.asarray(x, float) * self.scale_vector()
        return {n: y[s].copy() for n, s in self.slices().items()}

    def labelled(self, x: np.ndarray) -> dict[str, dict[str, float]]:
        """{field: {label: SI value}} for reports."""
        parts = self.unpack(x)
        return {n: {lab: float(v) for lab, v in zip(labels, parts[n])} for n, labels, _ in self.layout}
