"""A surrogate of the apparatus's joint moments over posture and tendon force.

In free movement the FE model is asked for joint moments at every coupling
iteration of every window, at postures and forces that change little from
one request to the next. :class:`SurrogateApparatus` answers a request from a
local linear fit (weighted least squares on the nearest true solves) when a
true solve lies within ``trust_radius`` (scaled distance: angles /
``angle_scale``, forces / ``force_scale``); otherwise it solves, keeps the
sample and answers exactly. :meth:`SurrogateApparatus.verify` checks an
accepted window's point with a true solve when it is farther than
``verify_radius`` from every sample, so every accepted window is either
near a true solve or checked; the errors seen at checks are reported.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .apparatus import Apparatus

__all__ = ["SurrogateApparatus", "SurrogateStats"]


@dataclass
class SurrogateStats:
    requests: int = 0
    true_solves: int = 0
    verifications: int = 0
    refreshes: int = 0
    verification_errors_Nm: list = field(default_factory=list)

    def report(self) -> dict:
        errs = self.verification_errors_Nm
        return {"requests": self.requests, "true_solves": self.true_solves,
                "fe_solves_saved": self.requests - self.true_solves,
                "verifications": self.verifications, "refreshes": self.refreshes,
                "max_verification_error_Nm": max(errs) if errs else None,
                "mean_verification_error_Nm": float(np.mean(errs)) if errs else None}


class SurrogateApparatus:
    """Wraps an :class:`~cosim.coupling.apparatus.Apparatus`; the same protocol."""

    #: slope shrinkage of the local fit, in scaled units (a sample one scaled unit away
    #: with weight 1 determines a slope as strongly as this penalty resists it, times 100)
    RIDGE = 1e-2

    def __init__(self, apparatus: Apparatus, joints: tuple[str, ...], tendons: tuple[str, ...], cfg):
        self.apparatus, self.joints, self.tendons, self.cfg = apparatus, tuple(joints), tuple(tendons), cfg
        self.inputs: list[np.ndarray] = []
        self.outputs: list[np.ndarray] = []
        self.stats = SurrogateStats()

    def _z(self, posture: Mapping[str, float], forces: Mapping[str, float]) -> np.ndarray:
        return np.concatenate([[posture.get(j, 0.0) / self.cfg.angle_scale for j in self.joints],
                               [forces.get(t, 0.0) / self.cfg.force_scale for t in self.tendons]])

    def _solve(self, posture, forces, z) -> np.ndarray:
        out = self.apparatus.joint_moments(posture, forces)
        y = np.array([out[j] for j in self.joints])
        self.inputs.append(z)
        self.outputs.append(y)
        self.stats.true_solves += 1
        return y

    def _nearest(self, z: np.ndarray) -> float:
        return float(np.min(np.linalg.norm(np.array(self.inputs) - z, axis=1))) if self.inputs else np.inf

    def _predict(self, z: np.ndarray) -> np.ndarray:
        """Weighted least-squares plane through the nearest samples, slopes shrunk (ridge).

        Weights fall off with the scaled distance beyond a tenth of the trust radius and
        are normalised; the ridge keeps slopes that the samples do not determine (few
        samples, or samples that differ in only some inputs) near zero instead of wild,
        so a prediction never leaves the range the samples span by much.
        """
        Z, Y = np.array(self.inputs), np.array(self.outputs)
        d = np.linalg.norm(Z - z, axis=1)
        k = min(len(Z), 2 * (Z.shape[1] + 1))
        near = np.argsort(d)[:k]
        h = 0.1 * self.cfg.trust_radius
        w = 1.0 / (d[near] ** 2 + h ** 2)
        w /= w.max()
        A = np.hstack([np.ones((k, 1)), Z[near] - z])
        sw = np.sqrt(w)[:, None]
        reg = np.diag([0.0] + [self.RIDGE] * Z.shape[1])
        coef = np.linalg.solve((A * sw).T @ (A * sw) + reg, (A * sw).T @ (Y[near] * sw))
        return coef[0]

    def joint_moments(self, posture: Mapping[str, float], tendon_forces: Mapping[str, float]) -> dict:
        self.stats.requests += 1
        z = self._z(posture, tendon_forces)
        if self._nearest(z) <= self.cfg.trust_radius and len(self.inputs) >= 2:
            y = self._predict(z)
        else:
            y = self._solve(posture, tendon_forces, z)
        return dict(zip(self.joints, map(float, y)))

    def verify(self, posture: Mapping[str, float], tendon_forces: Mapping[str, float]) -> bool:
        """True solve at an accepted point far from the samples; False if the surrogate was off."""
        z = self._z(posture, tendon_forces)
        if self._nearest(z) <= self.cfg.verify_radius:
            return True
        predicted = self._predict(z) if len(self.inputs) >= 2 else None
        self.stats.verifications += 1
        y = self._solve(posture, tendon_forces, z)
        if predicted is None:
            return True
        error = float(np.linalg.norm(y - predicted))
        self.stats.verification_errors_Nm.append(error)
        if error > self.cfg.tolerance:
            self.stats.refreshes += 1
            return False
        return True
