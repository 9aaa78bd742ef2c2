"""Convergence measures of a coupling window (absolute or relative, per exchanged field).

A measure compares the residual ``H(x) - x`` of one field, in SI units, with
its limit: ``absolute``: ||r|| <= limit; ``relative``: ||r|| <= limit ||H(x)||
(with a floor so that a field that is exactly zero counts as converged). A
window has converged when every measure is met, after at least
``min_iterations`` iterations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Measure", "measures_from_config"]


@dataclass(frozen=True)
class Measure:
    field: str
    kind: str            # "absolute" | "relative"
    limit: float
    floor: float = 1e-12

    @property
    def name(self) -> str:
        return f"{self.kind}_{self.field}"

    def value(self, residual: np.ndarray, image: np.ndarray) -> float:
        norm = float(np.linalg.norm(residual))
        if self.kind == "absolute":
            return norm
        return norm / max(float(np.linalg.norm(image)), self.floor)

    def met(self, residual: np.ndarray, image: np.ndarray) -> bool:
        if self.kind == "relative" and np.linalg.norm(image) <= self.floor:
            return bool(np.linalg.norm(residual) <= self.floor)
        return self.value(residual, image) <= self.limit


def measures_from_config(cfg) -> tuple[Measure, ...]:
    """Measures of a validated ``coupling.convergence`` section (limits in SI)."""
    out = []
    for fld in ("joint_moments", "tendon_forces"):
        section = getattr(cfg, fld)
        if section.absolute is not None:
            out.append(Measure(fld, "absolute", section.absolute))
        if section.relative is not None:
            out.append(Measure(fld, "relative", section.relative))
    return tuple(out)
