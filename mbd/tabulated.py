"""Fast evaluation of a smooth curve by cubic Hermite interpolation of exact samples.

The Bezier curves of :mod:`mbd.curves` solve for their parameter by Newton
iterations, which dominates the cost of a muscle right-hand side. Sampling
value and slope exactly on a fine grid and interpolating with cubic Hermite
polynomials keeps the error below 1e-9 (checked in the tests) at a fraction of
the cost; outside the domain the curve is linear, as the original is.
"""
from __future__ import annotations

import numpy as np

__all__ = ["Tabulated"]


class Tabulated:
    """Cubic Hermite table of ``curve`` on its domain; same ``__call__``/``derivative`` API."""

    def __init__(self, curve, n: int = 8001):
        lo, hi = curve.domain
        self.curve = curve
        self.x = np.linspace(lo, hi, n)
        self.h = self.x[1] - self.x[0]
        self.y = np.asarray(curve.value(self.x), dtype=float)
        self.dy = np.asarray(curve.derivative(self.x), dtype=float)
        self.lo, self.hi = lo, hi

    def _locate(self, x: np.ndarray):
        xc = np.clip(x, self.lo, self.hi)
        i = np.minimum(((xc - self.lo) / self.h).astype(int), len(self.x) - 2)
        s = (xc - self.x[i]) / self.h
        return xc, i, s

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        xc, i, s = self._locate(x)
        s2, s3 = s * s, s * s * s
        y = ((2 * s3 - 3 * s2 + 1) * self.y[i] + (s3 - 2 * s2 + s) * self.h * self.dy[i]
             + (-2 * s3 + 3 * s2) * self.y[i + 1] + (s3 - s2) * self.h * self.dy[i + 1])
        # linear extrapolation with the end slopes outside the domain
        y = np.where(x < self.lo, self.y[0] + self.dy[0] * (x - self.lo), y)
        y = np.where(x > self.hi, self.y[-1] + self.dy[-1] * (x - self.hi), y)
        return y

    value = __call__

    def derivative(self, x):
        x = np.asarray(x, dtype=float)
        xc, i, s = self._locate(x)
        s2 = s * s
        d = ((6 * s2 - 6 * s) * self.y[i] + (3 * s2 - 4 * s + 1) * self.h * self.dy[i]
             + (-6 * s2 + 6 * s) * self.y[i + 1] + (3 * s2 - 2 * s) * self.h * self.dy[i + 1]) / self.h
        d = np.where(x < self.lo, self.dy[0], d)
        return np.where(x > self.hi, self.dy[-1], d)

    def __getattr__(self, name):  # parameters of the wrapped curve (e.g. min_norm_active_fiber_length)
        return getattr(self.curve, name)
