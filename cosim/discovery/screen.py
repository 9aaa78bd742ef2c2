"""Screening the candidates on whitened residuals: fits, evidence and cross-validation.

The model near the fitted base is linear in the base parameters and follows each
candidate's measured response curve in its amplitude (finite amplitudes, so that
non-smooth effects such as friction or slack are seen):

    r(beta, phi) = r0 + J beta + c_k(phi),

with ``r0`` the whitened residual (model - data) / sigma of the fitted base model on
the training rows, ``J`` the whitened base Jacobian and ``c_k`` the candidate's
whitened response, interpolated between evaluated amplitudes. The base parameters
are profiled out (projection off ``J``), so only the part of an effect that re-tuning
cannot absorb counts. For each candidate:

* ``delta_chi2``: the drop of chi^2 at the best amplitude;
* ``log_bf``: log Bayes factor against the base model, the profile likelihood
  integrated over a uniform amplitude prior on [lower, upper] (an Occam factor that
  penalises a free amplitude);
* ``inclusion_probability``: the posterior probability of the candidate among
  {none, one candidate}, prior 1/2 on none and 1/2 shared by the candidates;
* ``cv_improvement``: the fraction by which leave-one-case-family-out prediction error
  falls when the candidate is added (refit on the other families).

Every statistic is vectorised over many residual vectors at once, so that the same
code scores the data and thousands of simulated no-effect datasets.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .library import Candidate

__all__ = ["Curve", "Screen", "Residuals", "CandidateScores", "AMPLITUDE_FRACTIONS", "CHI2_95"]

#: Fractions of each bound at which a candidate's response is evaluated.
AMPLITUDE_FRACTIONS = (0.1, 0.3, 0.6, 1.0)
_GRID = 161   # amplitudes of the profile over [lower, upper]
#: chi^2 rise of a 95 % profile-likelihood interval of one parameter
CHI2_95 = 3.841458820694124


@dataclass(frozen=True)
class Curve:
    """A candidate's whitened response on the training rows at evaluated amplitudes.

    ``amplitudes`` ascend and contain the null (response 0 there); ``responses[j]`` is the
    change of the whitened model values at ``amplitudes[j]``.
    """

    candidate: Candidate
    amplitudes: np.ndarray      # (A,)
    responses: np.ndarray       # (A, n)

    def at(self, phi: np.ndarray) -> np.ndarray:
        """Piecewise-linear response at amplitudes ``phi`` (G,) -> (G, n)."""
        phi = np.clip(np.asarray(phi, float), self.amplitudes[0], self.amplitudes[-1])
        j = np.clip(np.searchsorted(self.amplitudes, phi, side="right") - 1, 0, len(self.amplitudes) - 2)
        a0, a1 = self.amplitudes[j], self.amplitudes[j + 1]
        w = ((phi - a0) / (a1 - a0))[:, None]
        return (1.0 - w) * self.responses[j] + w * self.responses[j + 1]

    def grid(self) -> np.ndarray:
        """Amplitudes of the profile: a fine uniform grid over the range, the evaluated ones included."""
        lo, hi = self.amplitudes[0], self.amplitudes[-1]
        return np.union1d(np.linspace(lo, hi, _GRID), self.amplitudes)


def amplitudes_of(candidate: Candidate) -> tuple[float, ...]:
    """Amplitudes (null excluded) at which a candidate's response is evaluated."""
    out = {f * candidate.upper for f in AMPLITUDE_FRACTIONS if candidate.upper > candidate.null}
    out |= {f * candidate.lower for f in AMPLITUDE_FRACTIONS if candidate.lower < candidate.null}
    return tuple(sorted(out))


@dataclass(frozen=True)
class CandidateScores:
    """Scores of one candidate on each of R residual vectors (arrays of shape (R,))."""

    amplitude: np.ndarray
    delta_chi2: np.ndarray
    log_bf: np.ndarray
    cv_improvement: np.ndarray
    chi2: np.ndarray


@dataclass(frozen=True)
class Residuals:
    """Residual vectors with their parts that do not depend on the candidate (:meth:`Screen.prepare`):
    off the base Jacobian, their chi^2, and per fold the base's prediction error and the fold-out
    residuals."""

    R: np.ndarray                                   # (N, n)
    Rp: np.ndarray                                  # (N, n)
    chi2_0: np.ndarray                              # (N,)
    folds: tuple[tuple[np.ndarray, np.ndarray], ...]
    cv0: np.ndarray                                 # (N,) the base's cross-validated error


class Screen:
    """Projection off the base Jacobian and the case-family folds, shared by all candidates.

    ``J``: (n, p) whitened base Jacobian on the training rows; ``folds``: one integer
    label per row (case family) for the cross-validation.
    """

    def __init__(self, J: np.ndarray, folds: np.ndarray):
        self.n = J.shape[0]
        self.J = np.asarray(J, float).reshape(self.n, -1)
        self.Q = _orthonormal(self.J)
        self.folds = np.asarray(folds)
        self._cv = [self._fold(f) for f in np.unique(self.folds)]

    def perp(self, X: np.ndarray) -> np.ndarray:
        """Rows of X (.., n) with their component in the span of J removed."""
        return X - (X @ self.Q) @ self.Q.T

    def prepare(self, R: np.ndarray) -> "Residuals":
        """Residual vectors R (N, n) with what every candidate's score needs of them alone."""
        R = np.atleast_2d(np.asarray(R, float))
        Rp = self.perp(R)
        folds = []
        for F, T, M, QT in self._cv:
            e = R[:, F] - R[:, T] @ M.T                     # base prediction of the fold, (N, |F|)
            RT = R[:, T] - (R[:, T] @ QT) @ QT.T            # fold-out training residuals off J_T
            folds.append((e, RT))
        cv0 = sum(np.einsum("ij,ij->i", e, e) for e, _ in folds) if folds else np.zeros(len(R))
        return Residuals(R, Rp, np.einsum("ij,ij->i", Rp, Rp), tuple(folds), cv0)

    def score(self, curve: Curve, R: "np.ndarray | Residuals") -> CandidateScores:
        """Scores of ``curve``'s candidate on residual vectors R (N, n), or on them prepared once
        for many candidates (:meth:`prepare`)."""
        R = R if isinstance(R, Residuals) else self.prepare(R)
        phi = curve.grid()
        C = self.perp(curve.at(phi))                       # (G, n)
        Rp, chi2_0 = R.Rp, R.chi2_0
        gain = -2.0 * Rp @ C.T - np.einsum("ij,ij->i", C, C)[None, :]   # chi2_0 - chi2(phi), (N, G)
        best = np.argmax(gain, axis=1)
        delta = gain[np.arange(len(chi2_0)), best]
        width = curve.amplitudes[-1] - curve.amplitudes[0]
        weights = np.gradient(phi) / width                  # trapezoid-like quadrature of the uniform prior
        log_bf = _logsumexp(0.5 * gain + np.log(weights)[None, :])
        cv0, cvk = self.cross_validate(curve, R)
        with np.errstate(invalid="ignore", divide="ignore"):
            cv = np.where(cv0 > 0, (cv0 - cvk) / cv0, 0.0)
        return CandidateScores(phi[best], delta, log_bf, cv, chi2_0 - delta)

    def signature_z(self, curve: Curve, r: np.ndarray) -> float:
        """Where residual r (n,) lies along the candidate's response at its farthest evaluated
        amplitude (re-tuning projected out), in sigma: N(0, 1) on data without the effect, positive
        where the data lean towards it."""
        far = int(np.argmax(np.abs(curve.amplitudes - curve.candidate.null)))
        u = self.perp(curve.responses[far][None, :])[0]
        norm = float(np.linalg.norm(u))
        return float(-u @ self.perp(np.asarray(r, float)[None, :])[0] / norm) if norm > 0 else 0.0

    def base_shift(self, curve: Curve, r: np.ndarray, phi: float) -> np.ndarray:
        """The re-tuning of the base parameters (in x) that the profile at amplitude ``phi`` assumes
        on residual r (n,): the least-squares step along J that absorbs what it can of r + c(phi)."""
        return -np.linalg.lstsq(self.J, np.asarray(r, float) + curve.at(np.array([phi]))[0], rcond=None)[0]

    def profile_interval(self, curve: Curve, r: np.ndarray, level: float = CHI2_95) -> tuple[float, float]:
        """The amplitudes whose chi^2 on residual r (n,), base re-tuned (linearly), lies within
        ``level`` of the best: the profile-likelihood interval along the evaluated response (its
        hull; ends interpolated between profile amplitudes, clipped to the evaluated ones).
        It follows a non-smooth or saturating response, which a local Gauss-Newton interval
        does not."""
        phi = curve.grid()
        rp = self.perp(np.asarray(r, float)[None, :])
        chi2 = np.sum((rp + self.perp(curve.at(phi))) ** 2, axis=1)
        limit = chi2.min() + level
        inside = np.flatnonzero(chi2 <= limit)
        lo, hi = inside[0], inside[-1]

        def crossing(i: int, j: int) -> float:   # phi where chi2 reaches the limit between i (in) and j (out)
            return float(phi[i] + (phi[j] - phi[i]) * (limit - chi2[i]) / (chi2[j] - chi2[i]))
        return (crossing(lo, lo - 1) if lo > 0 else float(phi[0]),
                crossing(hi, hi + 1) if hi < len(phi) - 1 else float(phi[-1]))

    def cross_validate(self, curve: Curve, R: "np.ndarray | Residuals") -> tuple[np.ndarray, np.ndarray]:
        """Leave-one-fold-out prediction error (N,) of the base model and of base + candidate."""
        R = R if isinstance(R, Residuals) else self.prepare(R)
        phi = curve.grid()
        C = curve.at(phi)                                   # (G, n)
        cvk = np.zeros(len(R.R))
        for (F, T, M, QT), (e, RT) in zip(self._cv, R.folds):
            D = C[:, F] - C[:, T] @ M.T                     # what the candidate adds to it, (G, |F|)
            CT = C[:, T] - (C[:, T] @ QT) @ QT.T
            gain = -2.0 * RT @ CT.T - np.einsum("ij,ij->i", CT, CT)[None, :]
            best = np.argmax(gain, axis=1)
            pred = e + D[best]
            cvk += np.einsum("ij,ij->i", pred, pred)
        return R.cv0, cvk

    def _fold(self, label) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        F = np.flatnonzero(self.folds == label)
        T = np.flatnonzero(self.folds != label)
        JT = self.J[T]
        # prediction of the fold after re-tuning the base on the rest: r_F - J_F pinv(J_T) r_T
        M = self.J[F] @ np.linalg.pinv(JT) if JT.size else np.zeros((len(F), len(T)))
        return F, T, M, _orthonormal(JT)


def inclusion_probabilities(log_bf: np.ndarray, prior_none: float = 0.5) -> np.ndarray:
    """Posterior probability of each candidate (columns of log_bf (N, K)) among {none, one of K}."""
    log_bf = np.atleast_2d(log_bf)
    K = log_bf.shape[1]
    log_w = np.concatenate([np.full((len(log_bf), 1), np.log(prior_none)),
                            log_bf + np.log((1.0 - prior_none) / K)], axis=1)
    log_w -= log_w.max(axis=1, keepdims=True)
    w = np.exp(log_w)
    return (w / w.sum(axis=1, keepdims=True))[:, 1:]


def _orthonormal(J: np.ndarray) -> np.ndarray:
    """An orthonormal basis (n, r) of the column space of J (rank-revealing, tiny columns dropped)."""
    if J.size == 0:
        return np.zeros((J.shape[0], 0))
    U, s, _ = np.linalg.svd(J, full_matrices=False)
    keep = s > s[0] * 1e-10 if s.size and s[0] > 0 else np.zeros(0, bool)
    return U[:, keep]


def _logsumexp(X: np.ndarray) -> np.ndarray:
    m = X.max(axis=1)
    return m + np.log(np.exp(X - m[:, None]).sum(axis=1))
