"""Acceleration of the fixed-point iteration x = H(x) within a coupling window.

Each method turns the current iterate ``x`` and its image ``x_tilde = H(x)``
into the next iterate (preCICE's terminology and algorithms):

* :class:`ConstantRelaxation`: ``x + omega (x_tilde - x)``.
* :class:`Aitken`: the relaxation factor adapts from the last two residuals
  (Irons-Tuck form); the first iteration of a window uses the initial factor.
  The estimate is clipped to +-``max_relaxation``: after a jump of the residual
  (a surrogate refresh in a free movement) the unclipped update swings between
  large factors of either sign and diverges.
* :class:`IQNILS`: interface quasi-Newton with inverse least squares
  (Degroote et al. 2009): a least-squares model of the inverse Jacobian from the
  differences of residuals and images, from this window and up to
  ``reuse_windows`` earlier ones; columns that are nearly linearly dependent are
  dropped (QR filter), the first iteration with no columns relaxes.

All work on scaled vectors (:class:`cosim.coupling.fields.Fields` divides each
exchanged quantity by its scale) so moments in N m and forces in N weigh alike.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.registry import Registry

__all__ = ["ConstantRelaxation", "Aitken", "IQNILS", "ACCELERATIONS", "make_acceleration"]

#: ``coupling.acceleration.type`` -> class with ``from_config(section)``.
ACCELERATIONS: Registry[type] = Registry("acceleration type")


@ACCELERATIONS.register("constant")
@dataclass
class ConstantRelaxation:
    relaxation: float = 0.5

    @classmethod
    def from_config(cls, cfg) -> ConstantRelaxation:
        return cls(cfg.relaxation)

    def start_window(self) -> None:
        pass

    def next(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        return x + self.relaxation * (x_tilde - x)

    def end_window(self) -> None:
        pass


@ACCELERATIONS.register("aitken")
@dataclass
class Aitken:
    initial_relaxation: float = 0.5
    max_relaxation: float = 1.0
    omega: float = field(default=0.0, init=False)
    _r_prev: np.ndarray | None = field(default=None, init=False, repr=False)

    @classmethod
    def from_config(cls, cfg) -> Aitken:
        return cls(cfg.relaxation, cfg.max_relaxation)

    def start_window(self) -> None:
        self._r_prev = None

    def next(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        r = x_tilde - x
        if self._r_prev is None:
            self.omega = min(self.initial_relaxation, self.max_relaxation)
        else:
            dr = r - self._r_prev
            denom = float(dr @ dr)
            if denom > 0.0:
                self.omega = -self.omega * float(self._r_prev @ dr) / denom
            self.omega = float(np.clip(self.omega, -self.max_relaxation, self.max_relaxation))
        self._r_prev = r
        return x + self.omega * r

    def end_window(self) -> None:
        self._r_prev = None


@ACCELERATIONS.register("iqn-ils")
@dataclass
class IQNILS:
    initial_relaxation: float = 0.5
    reuse_windows: int = 0
    filter_limit: float = 1e-2
    _v: list = field(default_factory=list, init=False, repr=False)   # this window's columns
    _w: list = field(default_factory=list, init=False, repr=False)
    _old: list = field(default_factory=list, init=False, repr=False)  # [(V, W)] of past windows
    _last: tuple | None = field(default=None, init=False, repr=False)

    @classmethod
    def from_config(cls, cfg) -> IQNILS:
        return cls(cfg.relaxation, cfg.reuse_windows, cfg.filter_limit)

    def start_window(self) -> None:
        self._v, self._w, self._last = [], [], None

    def _columns(self) -> tuple[np.ndarray, np.ndarray] | None:
        vs = self._v[::-1] + [c for V, _ in self._old for c in V]
        ws = self._w[::-1] + [c for _, W in self._old for c in W]
        if not vs:
            return None
        return np.array(vs).T, np.array(ws).T

    def next(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        r = x_tilde - x
        if self._last is not None:
            r_prev, xt_prev = self._last
            self._v.append(r - r_prev)
            self._w.append(x_tilde - xt_prev)
        self._last = (r, x_tilde)
        cols = self._columns()
        if cols is None:
            return x + self.initial_relaxation * r
        V, W = self._filtered(*cols)
        if V.shape[1] == 0:
            return x + self.initial_relaxation * r
        alpha, *_ = np.linalg.lstsq(V, -r, rcond=None)
        return x_tilde + W @ alpha

    def _filtered(self, V: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drop columns whose QR diagonal is tiny against the first (newest first)."""
        keep: list[int] = []
        for k in range(V.shape[1]):
            trial = keep + [k]
            R = np.linalg.qr(V[:, trial], mode="r")
            if abs(R[-1, -1]) > self.filter_limit * max(abs(R[0, 0]), 1e-300):
                keep = trial
        return V[:, keep], W[:, keep]

    def end_window(self) -> None:
        if self._v and self.reuse_windows > 0:
            self._old.insert(0, (self._v[::-1], self._w[::-1]))
            del self._old[self.reuse_windows:]
        self.start_window()


def make_acceleration(cfg) -> ConstantRelaxation | Aitken | IQNILS:
    """The acceleration object of a validated ``coupling.acceleration`` config section."""
    return ACCELERATIONS[cfg.type].from_config(cfg)
