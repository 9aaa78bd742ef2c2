"""Newton's method on a potential, the nonlinear solver of the FE apparatus.

:func:`minimize` takes a callable ``x -> (energy, residual, tangent)`` of a
total potential (hyperelastic solid, penalty contact, tension-only springs,
dead loads; all dofs free) and returns a :class:`NewtonReport`. The energy
is the merit function of the line search, and a Levenberg shift of the
tangent keeps every step a descent direction where parts of the apparatus
are slack or sliding. An optional retraction maps each straight step back
onto a constraint surface (the bones, :func:`fem.solve._retraction`).

A solve stops early, with ``converged=False`` and a message saying why, when
the residual stalls (not halved over ``stall_iterations``), when
no descent step is found, or when the residual is not finite. Each iteration
is logged at DEBUG level (residual, its limit, increment, step, shift,
energy). :mod:`fem.solve` ramps postures and loads with it; the linear
solves are in :mod:`fem.linear`.

A trust-region variant (Levenberg-Marquardt steps accepted on the ratio of
actual to predicted energy decrease, Nielsen's and the classic shift
updates) was measured against this line search on the strain postures and
not kept: 22-70 Newton iterations per posture against 29-63, and no
convergence in 150 iterations on the 150 deg band without the retraction
(figures in docs/validation.md).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp

from .linear import LinearSolver, factorise

__all__ = ["NewtonReport", "minimize"]

logger = logging.getLogger(__name__)

EnergyResidualTangent = Callable[[np.ndarray], tuple]


@dataclass
class NewtonReport:
    """Outcome of one Newton solve.

    Attributes
    ----------
    x
        Final iterate (the converged solution if ``converged``).
    converged
        Whether the residual criterion was met.
    iterations
        Number of accepted Newton steps.
    residual_norms
        Residual norm at the start and after every iteration.
    message
        One sentence on the outcome ("converged in 4 iterations", or why not).
    increment_norms, step_lengths
        Norm of each accepted increment (line-search factor included) and the
        line-search factor used.
    energy
        Energy returned by the callable at ``x``.
    factorisations
        Linear solves performed (one per iteration, plus one per raised shift).
    rejected
        Directions abandoned after ``max_backtracks`` line-search trials (the shift was raised).
    stalled
        True when the solve stopped because the residual stalled.
    """

    x: np.ndarray
    converged: bool
    iterations: int
    residual_norms: list = field(default_factory=list)
    message: str = ""
    increment_norms: list = field(default_factory=list)
    step_lengths: list = field(default_factory=list)
    energy: float = float("nan")
    factorisations: int = 0
    rejected: int = 0
    stalled: bool = False


def _record(report: NewtonReport, it: int, rnorm: float, increment: float, alpha: float, energy: float,
            atol: float, shift: float) -> None:
    """Add iteration ``it`` to ``report`` and log it in one line."""
    report.iterations = it
    report.residual_norms.append(rnorm)
    report.increment_norms.append(increment)
    report.step_lengths.append(alpha)
    report.energy = energy
    logger.debug("minimize it %d: |r| %.3e (limit %.3e), |dx| %.3e, step %.3g, shift %.1e, energy %.9e",
                 it, rnorm, atol, increment, alpha, shift, energy)


def _stalled(norms: list, window: int) -> bool:
    """The residual has not been halved over the last ``window`` iterations.

    Converging solves on the apparatus halve it within a few iterations, even in the long
    energy descents at the end of the posture ramp, where it swings by factors of 2 to 5
    from one iteration to the next (no strain posture of configs/validate_strain.yaml
    trips the rule at 30); a crawl slower than that would need hundreds of iterations
    to reach the tolerance.
    """
    if window <= 0 or len(norms) <= window:
        return False
    return min(norms[-window:]) > 0.5 * min(norms[:-window])


def _solve(A, b: np.ndarray, linear_solver: Optional[LinearSolver]) -> np.ndarray:
    """``A^-1 b`` (NaN where the matrix is singular)."""
    if linear_solver is not None:
        dx = linear_solver.solve(A, b)
    else:
        lu = factorise(A)
        dx = lu.solve(b) if lu is not None else None
    return np.full(b.size, np.nan) if dx is None else dx


def _finish(report: NewtonReport, x, e0, rnorm, atol, max_iter) -> NewtonReport:
    report.x, report.energy = x, e0
    report.converged = bool(np.isfinite(rnorm) and rnorm <= atol)
    if report.converged:
        report.message = f"converged in {report.iterations} iterations, |r| {rnorm:.3e}"
    elif not report.message:
        report.message = (f"no convergence in {max_iter} iterations (max iterations), "
                          f"|r| {rnorm:.3e} > {atol:.3e}")
    return report


def _stall_message(report: NewtonReport, window: int, rnorm: float, atol: float) -> str:
    best = min(report.residual_norms[:-window])
    return (f"residual stalled: not halved in {window} iterations (best {best:.3e} before, "
            f"{min(report.residual_norms[-window:]):.3e} since, |r| {rnorm:.3e} > {atol:.3e}) at "
            f"iteration {report.iterations}")


def minimize(energy_residual_tangent: EnergyResidualTangent, x0: np.ndarray, *, atol: float,
             max_iter: int = 50, max_backtracks: int = 12,
             energy: Optional[Callable[[np.ndarray], float]] = None,
             max_step: float = np.inf, damp_short_steps: bool = False, initial_shift: float = 0.0,
             damping: float = 1e-6, linear_solver: Optional[LinearSolver] = None,
             stall_iterations: int = 0,
             retract: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None) -> NewtonReport:
    """Newton's method on a potential: descent directions, energy line search, adaptive shift.

    Each step solves ``(K + s d I) dx = -r`` (d: mean |diag K|); the shift s
    starts at ``initial_shift`` and grows tenfold whenever dx is not a descent
    direction, the solve fails, or no Armijo step on the energy is found, and
    shrinks again after full steps. So slack or sliding parts with a singular
    or indefinite tangent are crossed as by a trust-region method, and the
    final iterations are pure Newton (quadratic).

    Line search: backtracking with safeguarded quadratic interpolation of the
    energy along the step (the next trial is the minimiser of the parabola
    through E(0), E'(0) and E(alpha), kept within [0.1, 0.5] alpha), so a step
    that overshoots a contact or a slack spring is cut to about the right
    length at once. Where the predicted energy decrease is below round-off
    the residual norm is the merit instead.

    Parameters
    ----------
    energy_residual_tangent
        ``x -> (energy, residual, tangent)``: a float, an array ``(n,)`` (the
        gradient of the energy) and a sparse symmetric ``(n, n)`` matrix.
    x0
        Initial guess, shape ``(n,)``; not modified.
    atol
        Converged when the Euclidean norm of the residual is at most ``atol``.
    max_iter
        Maximum number of Newton steps.
    max_backtracks
        Line-search trials per direction before the shift is raised.
    energy
        Optional ``x -> float``, the same value as the first output of
        ``energy_residual_tangent``: evaluates line-search trials without the
        residual and tangent (those are then evaluated once, at the accepted point).
        An unshifted full step that follows a full step (or starts the solve), nearly
        always accepted, is evaluated whole instead (its residual and tangent are the
        next iteration's).
    max_step
        Largest component of a step (the step is scaled down to it).
    damp_short_steps
        Keep (or raise to ``damping``) the shift after a full step that the
        quadratic model predicted badly, and after a step cut below a quarter.
    initial_shift
        Shift of the first iteration (a fraction of the mean tangent diagonal).
    damping
        Shift kept by ``damp_short_steps``.
    linear_solver
        Solver reused across the iterations (and across calls); by default
        each tangent is factorised by :func:`fem.linear.factorise`.
    stall_iterations
        Stop (not converged, ``stalled``) when the residual norm has not fallen below
        half its best earlier value in this many iterations; 0: never.
    retract
        Optional ``(x, step) -> x'``: the point a step leads to (default ``x + step``),
        e.g. the step with its contact nodes moved back onto the surfaces they slide on.
        Trial points and accepted points are both retracted.

    Returns
    -------
    NewtonReport
        Never raises on non-convergence; see ``converged`` and ``message``.
    """
    return _line_search(energy_residual_tangent, x0, atol=atol, max_iter=max_iter, max_backtracks=max_backtracks,
                        energy=energy, max_step=max_step, damp_short_steps=damp_short_steps,
                        initial_shift=initial_shift, damping=damping, linear_solver=linear_solver,
                        stall_iterations=stall_iterations, retract=retract or _no_retraction)


def _no_retraction(x: np.ndarray, step: np.ndarray) -> np.ndarray:
    return x + step


def _line_search(energy_residual_tangent, x0, *, atol, max_iter, max_backtracks, energy, max_step,
                 damp_short_steps, initial_shift, damping, linear_solver, stall_iterations,
                 retract) -> NewtonReport:
    """The Newton iterations of :func:`minimize`."""
    x = np.array(x0, dtype=float, copy=True)
    e0, r, K = energy_residual_tangent(x)
    rnorm = float(np.linalg.norm(r))
    report = NewtonReport(x=x, converged=False, iterations=0, residual_norms=[rnorm], energy=e0)
    scale = float(np.mean(np.abs(K.diagonal()))) or 1.0
    shift = float(initial_shift)
    trial_energy = energy if energy is not None else (lambda z: energy_residual_tangent(z)[0])
    last_alpha = 1.0
    for it in range(1, int(max_iter) + 1):
        if not np.isfinite(rnorm):
            report.message = f"non-finite residual at iteration {it - 1}"
            break
        if rnorm <= atol:
            break
        if _stalled(report.residual_norms, stall_iterations):
            report.stalled = True
            report.message = _stall_message(report, stall_iterations, rnorm, atol)
            break
        accepted = False
        while shift <= 1e6:
            if shift > 0:  # on the diagonal in place: the sparsity pattern stays that of K
                A = sp.csr_matrix(K, copy=True)
                A.setdiag(A.diagonal() + shift * scale)
            else:
                A = K
            dx = _solve(A, -r, linear_solver)
            report.factorisations += 1
            slope = float(r @ dx)
            if not np.all(np.isfinite(dx)) or slope >= 0:
                shift = max(1e-8, 10 * shift)
                continue
            alpha = min(1.0, max_step / max(float(np.max(np.abs(dx))), 1e-300))
            alpha0, full = alpha, None
            # an unshifted full step after a full step (or first) is nearly always accepted: its
            # trial is evaluated with the residual and tangent, which the next iteration needs
            eager = energy is not None and shift == 0.0 and last_alpha == 1.0
            # Below round-off the energy cannot rank the trials (its predicted decrease
            # -slope is under ~1e-11 |E|): then the merit is the residual norm.
            blind = abs(slope) <= 1e-11 * abs(e0)
            for _ in range(max_backtracks):
                if alpha < 1e-4 * alpha0:  # as short as 12 halvings: give up this direction
                    break
                if blind:
                    full = energy_residual_tangent(retract(x, alpha * dx))
                    r_t = float(np.linalg.norm(full[1]))
                    if np.isfinite(r_t) and r_t <= (1.0 - 1e-4 * alpha) * rnorm:
                        accepted = True
                        break
                    alpha *= 0.5
                    continue
                if eager and alpha == alpha0:  # a pure Newton step is usually taken: evaluate it whole
                    full = energy_residual_tangent(retract(x, alpha * dx))
                    e_t = full[0]
                else:
                    e_t = trial_energy(retract(x, alpha * dx))
                if np.isfinite(e_t) and e_t <= e0 + 1e-4 * alpha * slope:
                    accepted = True
                    break
                full = None
                if np.isfinite(e_t):  # minimiser of the parabola through E(0), E'(0), E(alpha)
                    curv = e_t - e0 - slope * alpha
                    a_new = -slope * alpha * alpha / (2.0 * curv) if curv > 0 else 0.5 * alpha
                    alpha = float(np.clip(a_new, 0.1 * alpha, 0.5 * alpha))
                else:
                    alpha *= 0.25
            if accepted:
                break
            report.rejected += 1
            shift = max(1e-8, 10 * shift)
        if not accepted:
            report.message = f"no descent step found at iteration {it} (shift {shift:.1e})"
            break
        x, last_alpha = retract(x, alpha * dx), alpha
        if full is not None and blind:  # the energy-blind search evaluated the accepted point already
            e_full, r, K = full
            e0 = e_full
            rnorm = float(np.linalg.norm(r))
            if alpha == 1.0:
                shift = 0.0 if shift < 1e-7 else shift / 10
        else:
            e_prev = e0
            if damp_short_steps and alpha == 1.0:  # decrease predicted by the quadratic model of Pi
                predicted = -(slope + 0.5 * float(dx @ (K @ dx)))
            e_full, r, K = full if full is not None else energy_residual_tangent(x)
            e0 = e_full if np.isfinite(e_full) else e_t
            rnorm = float(np.linalg.norm(r))
            if damp_short_steps and alpha == 1.0 and predicted > 0 and (e_prev - e0) < 0.25 * predicted:
                # a full step the model predicts badly (a contact or a slack part switched): keep
                # damping instead of dropping to pure Newton, trust-region style
                shift = max(damping, shift)
            elif alpha == 1.0:
                shift = 0.0 if shift < 1e-7 else shift / 10
            elif damp_short_steps and alpha < 0.25 * alpha0:
                shift = max(damping, 10 * shift)
        _record(report, it, rnorm, float(alpha * np.linalg.norm(dx)), alpha, e0, atol, shift)
    return _finish(report, x, e0, rnorm, atol, max_iter)
