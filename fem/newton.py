"""Newton–Raphson with backtracking line search, and load stepping with step cuts.

The solver is generic: it sees a callable ``x -> (energy, residual, tangent)``
and the prescribed (Dirichlet) dofs. Each iteration is assemble, condense,
solve, update (as in scikit-fem's ex43): the increment ``dx`` solves

    K_II dx_I = -r_I - K_ID dx_D,    dx_D = fixed_values - x_D,

so the first iteration also carries the prescribed-displacement jump into
the interior linearly. The merit function of the line search is the norm of
the free part of the residual; a step that still has to close a Dirichlet
gap is taken whole (there the free residual at the old point is not a fair
reference).

Convergence: ``|r_I| <= atol + tol * r_ref`` and the prescribed values met,
with ``r_ref`` the free residual norm at ``x0`` (the load increment of a
load step) or, if larger, right after a step that closed a prescribed-value
gap (the out-of-balance force of a prescribed displacement).

Non-convergence never raises: the report says why (maximum iterations,
non-finite residual, singular tangent). If no backtracking step satisfies
the Armijo test, the trial with the smallest residual is taken and the
iteration goes on; the step length is in the log and the report.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field
from typing import Callable, Optional, Union

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from skfem import condense

__all__ = ["LoadSteppingReport", "NewtonReport", "OrderedSolver", "newton", "minimize", "solve_load_steps"]

logger = logging.getLogger(__name__)

ResidualAndTangent = Callable[[np.ndarray], tuple]


@dataclass
class NewtonReport:
    """Outcome of one Newton solve.

    Attributes
    ----------
    x
        Final iterate (the converged solution if ``converged``).
    converged
        Whether the residual and prescribed-value criteria were met.
    iterations
        Number of linear solves performed.
    residual_norms
        Free-dof residual norm at the start and after every iteration.
    message
        One sentence on the outcome ("converged in 4 iterations", or why not).
    increment_norms, step_lengths
        Norm of each full Newton increment and the line-search factor used.
    energy
        Energy returned by the callable at ``x``.
    """

    x: np.ndarray
    converged: bool
    iterations: int
    residual_norms: list = field(default_factory=list)
    message: str = ""
    increment_norms: list = field(default_factory=list)
    step_lengths: list = field(default_factory=list)
    energy: float = float("nan")


def _solve_increment(K, r, x, fixed_dofs, fixed_values):
    """Condensed Newton increment; ``None`` if the tangent is singular or the solve fails."""
    n = x.size
    dx_d = np.zeros(n)
    if fixed_dofs.size:
        dx_d[fixed_dofs] = fixed_values - x[fixed_dofs]
        A, b, dxf, free = condense(K, -r, x=dx_d, D=fixed_dofs)
    else:
        A, b, dxf, free = sp.csr_matrix(K), -r, dx_d, np.arange(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error", spl.MatrixRankWarning)
        try:
            sol = spl.spsolve(A, b)
        except (spl.MatrixRankWarning, RuntimeError):
            return None
    if not np.all(np.isfinite(sol)):
        return None
    dx = dxf.copy()
    dx[free] = sol
    return dx


def _normalize_fixed(fixed_dofs, fixed_values, x):
    """Flat unique dof indices and matching values (``None`` keeps ``x``'s values)."""
    if fixed_dofs is None:
        fixed_dofs = np.zeros(0, dtype=np.int64)
    elif hasattr(fixed_dofs, "flatten") and not isinstance(fixed_dofs, np.ndarray):
        fixed_dofs = fixed_dofs.flatten()  # skfem DofsView
    fixed_dofs = np.asarray(fixed_dofs, dtype=np.int64).ravel()
    if fixed_dofs.size and (fixed_dofs.min() < 0 or fixed_dofs.max() >= x.size):
        raise ValueError(f"fixed_dofs must lie in [0, {x.size}); got range [{fixed_dofs.min()}, {fixed_dofs.max()}].")
    if fixed_values is None:
        values = x[fixed_dofs].copy()
    else:
        values = np.asarray(fixed_values, dtype=float)
        if values.ndim and values.shape != fixed_dofs.shape:
            raise ValueError(
                f"fixed_values must be a scalar or match fixed_dofs {fixed_dofs.shape}; got shape {values.shape}."
            )
        values = np.broadcast_to(values, fixed_dofs.shape).copy()
    dofs, first = np.unique(fixed_dofs, return_index=True)
    return dofs, values[first]


def newton(
    residual_and_tangent: ResidualAndTangent,
    x0: np.ndarray,
    *,
    fixed_dofs: Optional[np.ndarray] = None,
    fixed_values: Union[np.ndarray, float, None] = None,
    tol: float = 1e-8,
    atol: float = 0.0,
    max_iter: int = 25,
    line_search: bool = True,
    max_backtracks: int = 8,
) -> NewtonReport:
    """Solve ``residual(x) = 0`` on the free dofs with Newton's method.

    Parameters
    ----------
    residual_and_tangent
        ``x -> (energy, residual, tangent)``: a float, an array of shape
        ``(n,)`` and a sparse ``(n, n)`` matrix (e.g. from
        :func:`fem.forms.assemble_svk` plus the external load).
    x0
        Initial guess, shape ``(n,)``; not modified.
    fixed_dofs
        Indices of prescribed dofs (may be empty or ``None``).
    fixed_values
        Values of the prescribed dofs, an array like ``fixed_dofs`` or a
        scalar; defaults to the values in ``x0``.
    tol, atol
        Relative and absolute tolerance on the Euclidean norm of the free
        residual (units of the residual, N for the SVK solid).
    max_iter
        Maximum number of linear solves.
    line_search
        Halve the step (at most ``max_backtracks`` times) until the free
        residual norm decreases by the Armijo factor ``1 - 1e-4 α``.
    max_backtracks
        Halvings tried before accepting the best trial step.

    Returns
    -------
    NewtonReport
        Never raises on non-convergence; see ``converged`` and ``message``.

    Raises
    ------
    ValueError
        If ``tol``, ``atol`` or ``max_iter`` is out of range, or the fixed
        arrays do not match.
    """
    if not tol >= 0 or not atol >= 0 or (tol == 0 and atol == 0):
        raise ValueError(f"Tolerances must be non-negative and not both zero; got tol={tol!r}, atol={atol!r}.")
    if int(max_iter) < 0:
        raise ValueError(f"max_iter must be non-negative; got {max_iter!r}.")
    x = np.array(x0, dtype=float, copy=True)
    fixed_dofs, fixed_values = _normalize_fixed(fixed_dofs, fixed_values, x)
    free = np.ones(x.size, dtype=bool)
    free[fixed_dofs] = False
    gap_tol = 1e-12 * max(1.0, float(np.max(np.abs(fixed_values), initial=0.0)))

    def evaluate(xk):
        energy, r, K = residual_and_tangent(xk)
        r = np.asarray(r, dtype=float)
        return float(energy), r, K, float(np.linalg.norm(r[free]))

    report = NewtonReport(x=x, converged=False, iterations=0)
    energy, r, K, rnorm = evaluate(x)
    report.residual_norms.append(rnorm)
    report.energy = energy
    r_ref = rnorm

    def done():
        gap = float(np.max(np.abs(x[fixed_dofs] - fixed_values), initial=0.0))
        return gap <= gap_tol and rnorm <= atol + tol * r_ref

    for it in range(1, int(max_iter) + 1):
        if not np.isfinite(rnorm):
            report.message = f"non-finite residual at iteration {it - 1}"
            break
        if done():
            break
        dx = _solve_increment(K, r, x, fixed_dofs, fixed_values)
        if dx is None:
            report.message = f"singular tangent at iteration {it}"
            break
        # A step that closes a Dirichlet gap is only shortened if it gives a
        # non-finite residual: the old free residual is no reference for it.
        closing_gap = fixed_dofs.size > 0 and bool(np.any(dx[fixed_dofs] != 0.0))
        alpha = 1.0
        trial = evaluate(x + dx)
        best_alpha, best = alpha, trial
        for _ in range(max_backtracks if (line_search or closing_gap) else 0):
            finite = np.isfinite(trial[3])
            if finite and (closing_gap or not line_search or trial[3] <= (1.0 - 1e-4 * alpha) * rnorm):
                best_alpha, best = alpha, trial
                break
            alpha *= 0.5
            trial = evaluate(x + alpha * dx)
            if np.isfinite(trial[3]) and (not np.isfinite(best[3]) or trial[3] < best[3]):
                best_alpha, best = alpha, trial
        alpha, trial = best_alpha, best
        if not np.isfinite(trial[3]):
            report.message = f"non-finite residual along the Newton step at iteration {it}"
            break
        x = x + alpha * dx
        energy, r, K, rnorm = trial
        if closing_gap:  # the out-of-balance force after a prescribed jump sets the scale
            r_ref = max(r_ref, rnorm)
        dnorm = float(np.linalg.norm(dx))
        report.iterations = it
        report.residual_norms.append(rnorm)
        report.increment_norms.append(dnorm)
        report.step_lengths.append(alpha)
        report.energy = energy
        logger.info(
            "newton it %d: |r| %.3e (limit %.3e), |dx| %.3e, step %.4g",
            it, rnorm, atol + tol * r_ref, dnorm, alpha,
        )
    report.x = x
    if not report.message:
        if np.isfinite(rnorm) and done():
            report.converged = True
            report.message = f"converged in {report.iterations} iterations, |r| {rnorm:.3e}"
        elif not np.isfinite(rnorm):
            report.message = f"non-finite residual at iteration {report.iterations}"
        else:
            report.message = (
                f"no convergence in {int(max_iter)} iterations (max iterations), "
                f"|r| {rnorm:.3e} > limit {atol + tol * r_ref:.3e}"
            )
    if not report.converged:
        # INFO, not WARNING: a load-stepping caller cuts the step and goes on;
        # the report carries the outcome.
        logger.info("newton stopped: %s", report.message)
    return report


@dataclass
class LoadSteppingReport:
    """Outcome of :func:`solve_load_steps`.

    Attributes
    ----------
    x
        Solution at ``load`` (the last converged state; never a failed iterate).
    converged
        ``True`` if the load parameter reached 1.
    load
        Load parameter reached, in [0, 1].
    loads
        Load parameter of every accepted step.
    step_reports
        Newton report of every accepted step.
    cuts
        Number of step halvings performed in total.
    final
        Report of the last Newton solve attempted (the failed one on failure).
    message
        One sentence: the load reached, and on failure the step and the last residual.
    """

    x: np.ndarray
    converged: bool
    load: float
    loads: list = field(default_factory=list)
    step_reports: list = field(default_factory=list)
    cuts: int = 0
    final: Optional[NewtonReport] = None
    message: str = ""


def solve_load_steps(
    make_problem: Callable[[float], ResidualAndTangent],
    x0: np.ndarray,
    *,
    steps: int = 10,
    max_cuts: int = 5,
    fixed_dofs: Optional[np.ndarray] = None,
    fixed_values: Union[np.ndarray, float, Callable[[float], np.ndarray], None] = None,
    **newton_kwargs,
) -> LoadSteppingReport:
    """Ramp a load parameter ``t`` from 0 to 1, halving a step that fails.

    Parameters
    ----------
    make_problem
        ``t -> residual_and_tangent`` for the load level ``t`` in [0, 1].
    x0
        State at ``t = 0`` (usually zeros).
    steps
        Number of equal nominal steps.
    max_cuts
        Halvings allowed for any one step before giving up. After a cut
        step converges the step grows back (doubles) up to ``1/steps``.
    fixed_dofs
        Prescribed dofs, as for :func:`newton`.
    fixed_values
        Their values: an array (held at every ``t``), or ``t -> array`` to ramp
        a prescribed displacement; defaults to the values in ``x0``.
    **newton_kwargs
        Passed to :func:`newton` (``tol``, ``atol``, ``max_iter``, ``line_search``).

    Returns
    -------
    LoadSteppingReport
        ``converged`` is ``False`` if a step failed after ``max_cuts`` halvings;
        ``x`` is then the last converged state and ``message`` names the load
        reached, the failed step and its last residual.

    Raises
    ------
    ValueError
        If ``steps`` < 1 or ``max_cuts`` < 0.
    """
    if int(steps) < 1:
        raise ValueError(f"steps must be at least 1; got {steps!r}.")
    if int(max_cuts) < 0:
        raise ValueError(f"max_cuts must be non-negative; got {max_cuts!r}.")
    x = np.array(x0, dtype=float, copy=True)
    values_at = fixed_values if callable(fixed_values) else (lambda t: fixed_values)
    nominal = 1.0 / int(steps)
    out = LoadSteppingReport(x=x, converged=False, load=0.0)
    t, dt, cuts_here, step_no = 0.0, nominal, 0, 0
    while t < 1.0:
        t_new = 1.0 if t + dt > 1.0 - 1e-12 else t + dt
        t_old = t
        rep = newton(make_problem(t_new), x, fixed_dofs=fixed_dofs, fixed_values=values_at(t_new), **newton_kwargs)
        out.final = rep
        if rep.converged:
            step_no += 1
            x, t = rep.x, t_new
            out.loads.append(t)
            out.step_reports.append(rep)
            logger.info("load step %d: t %.4g (dt %.3g, cuts %d), %s", step_no, t, t - t_old, cuts_here, rep.message)
            cuts_here = 0
            dt = min(2.0 * dt, nominal)
            continue
        if cuts_here >= int(max_cuts):
            last = rep.residual_norms[-1] if rep.residual_norms else float("nan")
            out.message = (
                f"load step {step_no + 1} (t {t:.6g} -> {t_new:.6g}) failed after {cuts_here} cuts: "
                f"{rep.message}; last residual {last:.3e}; load reached t={t:.6g}"
            )
            logger.warning("load stepping: %s", out.message)
            break
        cuts_here += 1
        out.cuts += 1
        dt = 0.5 * (t_new - t)
        logger.info("load step %d: cut to dt %.3g after: %s", step_no + 1, dt, rep.message)
    out.x, out.load = x, t
    if t >= 1.0:
        out.converged = True
        out.message = f"reached t=1 in {step_no} steps with {out.cuts} cuts"
    return out


def _factorise(A):
    """Sparse LU of a symmetric matrix, or ``None`` if it is (numerically) singular.

    SuperLU in symmetric mode with a minimum-degree ordering of A^T + A and a
    relaxed diagonal pivot threshold: on the apparatus tangent (5,000 dofs) this
    is about 15 ms against about 90 ms for ``spsolve``'s default (COLAMD,
    partial pivoting), with the same accuracy (relative residual ~1e-11).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return spl.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                            options=dict(SymmetricMode=True))
        except RuntimeError:  # exactly singular
            return None


class OrderedSolver:
    """Sparse LU solves of a sequence of symmetric matrices with one sparsity pattern.

    The matrices must be symmetric (Hessians of a potential): a CSR matrix is
    read as the CSC matrix of its transpose, without conversion.

    The fill-reducing ordering (minimum degree on A^T + A, see :func:`_factorise`)
    is computed at the first solve and reused while the pattern stays the same:
    the matrix is permuted symmetrically through a precomputed map of its data
    array and factorised in natural order, which skips SuperLU's ordering phase
    (about a fifth of the factorisation time of the apparatus tangent, 14 ms
    instead of 18 ms) with the same fill. A matrix of another pattern is
    factorised from scratch and its ordering kept. Returns ``None`` for a
    singular matrix. ``factorisations`` counts the factorisations.

    (Reusing the LU itself as a GMRES preconditioner was tried and rejected: the
    tangent changes too much between iterations, contact nodes switching and the
    Levenberg shift moving, so fewer than one solve in ten converged in 20
    Krylov iterations.)
    """

    def __init__(self):
        self.factorisations = 0
        self._key = None

    def _prepare(self, A: sp.csc_matrix):
        lu = _factorise(A)
        if lu is None:
            self._key = None
            return lu
        perm = np.argsort(lu.perm_c)       # A Pc = A[:, perm]; SymmetricMode permutes rows alike
        tagged = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr), shape=A.shape)
        tagged = tagged[perm][:, perm].tocsc()
        tagged.sort_indices()
        self._key = (A.indptr, A.indices)   # the caller's arrays: later matrices often share them
        self._perm, self._map = perm, tagged.data.astype(np.int64) - 1
        self._pattern = (tagged.indices, tagged.indptr)
        return lu

    def solve(self, A, b: np.ndarray) -> Optional[np.ndarray]:
        if sp.isspmatrix_csr(A) or getattr(A, "format", "") == "csr":
            # symmetric: the CSR arrays of A are the CSC arrays of A^T = A (no conversion)
            A = sp.csc_matrix((A.data, A.indices, A.indptr), shape=A.shape)
        else:
            A = sp.csc_matrix(A)
        self.factorisations += 1
        same = self._key is not None and A.indices is self._key[1]
        if not same:
            if not A.has_sorted_indices:
                A = A.sorted_indices()
            same = (self._key is not None and A.indptr.shape == self._key[0].shape
                    and A.indices.shape == self._key[1].shape and np.array_equal(A.indptr, self._key[0])
                    and np.array_equal(A.indices, self._key[1]))
        if not same:
            lu = self._prepare(A)
            return None if lu is None else lu.solve(b)
        B = sp.csc_matrix((A.data[self._map], *self._pattern), shape=A.shape)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                lu = spl.splu(B, permc_spec="NATURAL", diag_pivot_thresh=0.1, options=dict(SymmetricMode=True))
            except RuntimeError:
                return None
        x = np.empty_like(b)
        x[self._perm] = lu.solve(b[self._perm])
        return x


def minimize(energy_residual_tangent: ResidualAndTangent, x0: np.ndarray, *, atol: float,
             max_iter: int = 50, max_backtracks: int = 12,
             energy: Optional[Callable[[np.ndarray], float]] = None,
             max_step: float = np.inf, damp_short_steps: bool = False, initial_shift: float = 0.0,
             damping: float = 1e-6, linear_solver: Optional["OrderedSolver"] = None) -> NewtonReport:
    """Newton's method on a potential: descent directions, energy line search, adaptive shift.

    For problems with a total potential (hyperelasticity, penalty contact,
    tension-only springs) the energy is the natural merit function. Each step
    solves ``(K + s d I) dx = -r`` (d: mean |diag K|); the shift s starts at 0
    and grows tenfold whenever dx is not a descent direction, the solve fails,
    or no Armijo step on the energy is found, and shrinks again after full
    steps. So slack or sliding parts with a singular or indefinite tangent are
    crossed like a trust-region method would, and the final iterations are pure
    Newton (quadratic). Converged when ``|r| <= atol``. Never raises.

    Line search: backtracking with safeguarded quadratic interpolation of the
    energy along the step (the next trial is the minimiser of the parabola
    through E(0), E'(0) and E(alpha), kept within [0.1, 0.5] alpha), so a step
    that overshoots a contact or a slack spring is cut to about the right
    length at once instead of by repeated halving. ``energy`` (optional,
    ``x -> float``, the same value as the first output of
    ``energy_residual_tangent``) evaluates trial points without the residual
    and tangent; the full evaluation is then done once, at the accepted point.
    """
    x = np.array(x0, dtype=float, copy=True)
    e0, r, K = energy_residual_tangent(x)
    rnorm = float(np.linalg.norm(r))
    report = NewtonReport(x=x, converged=False, iterations=0, residual_norms=[rnorm], energy=e0)
    scale = float(np.mean(np.abs(K.diagonal()))) or 1.0
    shift = float(initial_shift)
    trial_energy = energy if energy is not None else (lambda z: energy_residual_tangent(z)[0])
    for it in range(1, int(max_iter) + 1):
        if not np.isfinite(rnorm):
            report.message = f"non-finite residual at iteration {it - 1}"
            break
        if rnorm <= atol:
            break
        accepted = False
        while shift <= 1e6:
            if shift > 0:  # on the diagonal in place: the sparsity pattern stays that of K
                A = sp.csr_matrix(K, copy=True)
                A.setdiag(A.diagonal() + shift * scale)
            else:
                A = K
            if linear_solver is not None:
                dx = linear_solver.solve(A, -r)
            else:
                lu = _factorise(A)
                dx = lu.solve(-r) if lu is not None else None
            if dx is None:
                dx = np.full(x.size, np.nan)
            slope = float(r @ dx)
            if not np.all(np.isfinite(dx)) or slope >= 0:
                shift = max(1e-8, 10 * shift)
                continue
            alpha = min(1.0, max_step / max(float(np.max(np.abs(dx))), 1e-300))
            alpha0, full = alpha, None
            # Below round-off the energy cannot rank the trials (its predicted decrease
            # -slope is under ~1e-11 |E|): then the merit is the residual norm.
            blind = abs(slope) <= 1e-11 * abs(e0)
            for _ in range(max_backtracks):
                if alpha < 1e-4 * alpha0:  # as short as 12 halvings: give up this direction
                    break
                if blind:
                    full = energy_residual_tangent(x + alpha * dx)
                    r_t = float(np.linalg.norm(full[1]))
                    if np.isfinite(r_t) and r_t <= (1.0 - 1e-4 * alpha) * rnorm:
                        accepted = True
                        break
                    alpha *= 0.5
                    continue
                e_t = trial_energy(x + alpha * dx)
                if np.isfinite(e_t) and e_t <= e0 + 1e-4 * alpha * slope:
                    accepted = True
                    break
                if np.isfinite(e_t):  # minimiser of the parabola through E(0), E'(0), E(alpha)
                    curv = e_t - e0 - slope * alpha
                    a_new = -slope * alpha * alpha / (2.0 * curv) if curv > 0 else 0.5 * alpha
                    alpha = float(np.clip(a_new, 0.1 * alpha, 0.5 * alpha))
                else:
                    alpha *= 0.25
            if accepted:
                break
            shift = max(1e-8, 10 * shift)
        if not accepted:
            report.message = f"no descent step found at iteration {it} (shift {shift:.1e})"
            break
        if full is not None:  # the energy-blind search evaluated the accepted point already
            x = x + alpha * dx
            e_full, r, K = full
            e0 = e_full
            rnorm = float(np.linalg.norm(r))
            if alpha == 1.0:
                shift = 0.0 if shift < 1e-7 else shift / 10
            report.iterations = it
            report.residual_norms.append(rnorm)
            report.increment_norms.append(float(alpha * np.linalg.norm(dx)))
            report.step_lengths.append(alpha)
            continue
        x = x + alpha * dx
        e_prev = e0
        if damp_short_steps and alpha == 1.0:  # decrease predicted by the quadratic model of Pi
            predicted = -(slope + 0.5 * float(dx @ (K @ dx)))
        e_full, r, K = energy_residual_tangent(x)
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
        report.iterations = it
        report.residual_norms.append(rnorm)
        report.increment_norms.append(float(alpha * np.linalg.norm(dx)))
        report.step_lengths.append(alpha)
        logger.info("minimize it %d: |r| %.3e (limit %.3e), |dx| %.3e, step %.3g, shift %.1e",
                    it, rnorm, atol, alpha * np.linalg.norm(dx), alpha, shift)
    report.x, report.energy = x, e0
    report.converged = bool(np.isfinite(rnorm) and rnorm <= atol)
    if report.converged:
        report.message = f"converged in {report.iterations} iterations, |r| {rnorm:.3e}"
    elif not report.message:
        report.message = f"no convergence in {max_iter} iterations (max iterations), |r| {rnorm:.3e} > {atol:.3e}"
    return report
