"""Sparse solves of the symmetric tangents of the FE potential.

The Newton steps of :func:`fem.newton.minimize` solve one symmetric sparse
system per iteration, and along a load ramp every tangent has the same
sparsity pattern. Two solvers share one interface (``solve(A, b)``, a
``factorisations`` count), chosen by ``fem.solver.linear_solver``
(:func:`linear_solver`):

* :class:`LDLSolver` (``ldl``, the default): QDLDL's LDL^T (Goulart, Stellato and
  Banjac, the factorisation of the OSQP solver), whose AMD ordering and elimination
  tree are computed at the first solve of a pattern and reused; each later solve
  is a numeric factorisation only, half the time of SuperLU's on the apparatus.
  It does not pivot: a solve whose residual check fails (a zero pivot, or growth
  in an indefinite tangent) is repeated by SuperLU.
* :class:`OrderedSolver` (``superlu``): :func:`factorise`, SuperLU tuned for
  such matrices (symmetric mode, minimum-degree ordering of A^T + A, relaxed
  diagonal pivoting), with that fill-reducing ordering computed once per
  pattern and reused, which skips SuperLU's ordering phase.

Alternatives measured (2026-12-18) on the 6156-dof tangent of the 1.5 mm apparatus
(CPU time, one thread, a loaded machine), against SuperLU's 33 ms, 29 ms with the
reused ordering:

* MKL PARDISO (pypardiso 0.4.7, symmetric indefinite): 20 ms with its analysis,
  7 ms for the numeric factorisation alone. In the Newton iterations, with the
  analysis kept per pattern, postures 1, 4 and 7 took the same iterations and 2-9 % less
  CPU time (the assembly, not the factorisation, dominates an iteration). It
  installs from PyPI alone on x86-64 Linux and Windows, with 1.2 GB of MKL and no
  wheels for ARM Macs: not adopted.
* CHOLMOD (scikit-sparse 0.4.16 on Debian's SuiteSparse 5.12): analysis 6-8 ms,
  numeric 18 ms (simplicial) or 27 ms (supernodal); it fails on the indefinite
  tangents far from equilibrium, and needs SuiteSparse from the system
  (scikit-sparse 0.5 does not build against Debian 12's): not adopted.
* On 2026-12-25 (quiet machine, the loaded tangent at MCP 60 / PIP 30 / DIP 20 deg):
  SuperLU with the reused ordering 18.7 ms; QDLDL 18.4 ms with its analysis, 9.6 ms
  refactorising the full matrix, 8.0 ms its upper triangle (kept); cholespy 2.2 (CHOLMOD
  in a wheel) 21.7 ms, with no refactorisation that keeps the analysis: not adopted.
* SuperLU orderings: MMD on A^T + A (kept) gives 667 000 nonzeros in L + U;
  MMD on A^T A 815 000, COLAMD 1 110 000, reverse Cuthill-McKee 1 021 000, a
  geometric nested dissection of the flat pattern 1 170 000, all slower.
"""
from __future__ import annotations

import hashlib
import warnings
from typing import Optional, Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl
import qdldl

from .cache import Recent

__all__ = ["LDLSolver", "LinearSolver", "OrderedSolver", "factorise", "linear_solver"]


def factorise(A: sp.spmatrix) -> Optional[spl.SuperLU]:
    """Sparse LU of a symmetric matrix, or ``None`` if it is (numerically) singular.

    Parameters
    ----------
    A
        Square sparse matrix, symmetric (a Hessian); any scipy sparse format.

    Returns
    -------
    scipy.sparse.linalg.SuperLU or None
        The factorisation (SuperLU in symmetric mode, minimum-degree ordering
        of A^T + A, diagonal pivot threshold 0.1), ``None`` if SuperLU finds
        the matrix exactly singular.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return spl.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                            options=dict(SymmetricMode=True))
        except RuntimeError:  # exactly singular
            return None


def _fingerprint(A: sp.csc_matrix) -> str:
    """Hash of a sparsity pattern (sorted CSC index arrays)."""
    return hashlib.sha1(np.ascontiguousarray(A.indptr).tobytes()
                        + np.ascontiguousarray(A.indices).tobytes()).hexdigest()


def _ordering(A: sp.csc_matrix) -> tuple | None:
    """SuperLU's fill-reducing ordering of ``A``'s pattern (one factorisation), as (permutation,
    map of A's data into the permuted matrix, the permuted pattern); None if A is singular.

    The factorisation itself is not used: every solve factorises the permuted matrix in natural
    order, so a solution does not depend on whether the process saw the pattern before (a
    resumed sweep gives the values of an uninterrupted one, bit for bit).
    """
    lu = factorise(A)
    if lu is None:
        return None
    perm = np.argsort(lu.perm_c)       # A Pc = A[:, perm]; SymmetricMode permutes rows alike
    tagged = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr), shape=A.shape)
    tagged = tagged[perm][:, perm].tocsc()
    tagged.sort_indices()
    return perm, tagged.data.astype(np.int64) - 1, (tagged.indices, tagged.indptr)


#: fill-reducing orderings by pattern, shared by the solvers of a process (one per posture
#: solve: a sweep's cases on one mesh compute it once)
_ORDERINGS = Recent(4)


def _pattern_key(A: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """Copies of ``A``'s index arrays (indptr, indices): what a solver's analysis is of."""
    return A.indptr.copy(), A.indices.copy()


def _has_pattern(A: sp.csc_matrix, key: tuple | None) -> bool:
    """Whether ``A`` (sorted indices) has the pattern ``key`` of :func:`_pattern_key`."""
    return (key is not None and A.indptr.shape == key[0].shape and A.indices.shape == key[1].shape
            and np.array_equal(A.indptr, key[0]) and np.array_equal(A.indices, key[1]))


def _as_csc(A: sp.spmatrix) -> sp.csc_matrix:
    """``A`` (symmetric) as CSC: the CSR arrays of A are the CSC arrays of A^T = A (no conversion)."""
    if getattr(A, "format", "") == "csr":
        return sp.csc_matrix((A.data, A.indices, A.indptr), shape=A.shape)
    return sp.csc_matrix(A)


def _prepared(A: sp.spmatrix, key: tuple | None) -> tuple[sp.csc_matrix, bool]:
    """``A`` as CSC with sorted indices, and whether it has the (sorted) pattern ``key``.

    A matrix of the kept pattern is sorted already, so the sort check, which costs more
    than the comparison, is only made for a matrix of another pattern."""
    A = _as_csc(A)
    if _has_pattern(A, key):
        return A, True
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    return A, _has_pattern(A, key)


class OrderedSolver:
    """Sparse LU solves of a sequence of symmetric matrices with one sparsity pattern.

    The matrices must be symmetric (Hessians of a potential): a CSR matrix is
    read as the CSC matrix of its transpose, without conversion.

    The fill-reducing ordering of :func:`factorise` is computed at the first
    solve and reused while the pattern stays the same: the matrix is permuted
    symmetrically through a precomputed map of its data array and factorised
    in natural order, which skips SuperLU's ordering phase with the same fill.
    A matrix of a pattern not seen before in this process is factorised from
    scratch and its ordering kept for every solver (a sweep's cases on one mesh
    order it once). The LU itself is not reused (e.g. as a Krylov preconditioner): the
    tangent changes too much between iterations, with contact nodes switching
    and the Levenberg shift moving.

    Attributes
    ----------
    factorisations
        Number of factorisations performed (one per :meth:`solve`).
    fallbacks
        Always 0 (the interface of :class:`LDLSolver`).
    """

    fallbacks = 0

    def __init__(self) -> None:
        self.factorisations = 0
        self._key = None

    def _keep(self, A: sp.csc_matrix, ordering: tuple) -> None:
        self._key = _pattern_key(A)
        self._perm, self._map, self._pattern = ordering

    def solve(self, A: sp.spmatrix, b: np.ndarray) -> Optional[np.ndarray]:
        """Solve ``A x = b``.

        Parameters
        ----------
        A
            Symmetric sparse matrix (CSR is used without conversion).
        b
            Right-hand side, shape ``(n,)``.

        Returns
        -------
        numpy.ndarray or None
            The solution, or ``None`` if ``A`` is singular.
        """
        A, same = _prepared(A, self._key)
        self.factorisations += 1
        if not same:
            key = _fingerprint(A)
            ordering = _ORDERINGS.get(key)   # the pattern of another solver's matrices (same mesh)
            if ordering is None:
                ordering = _ordering(A)
                if ordering is None:
                    self._key = None
                    return None
                _ORDERINGS.put(key, ordering)
            self._keep(A, ordering)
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


class LDLSolver:
    """Sparse LDL^T solves (QDLDL) of a sequence of symmetric matrices with one sparsity pattern.

    The first solve of a pattern computes QDLDL's symbolic analysis (AMD ordering
    of the upper triangle, elimination tree); later solves of the same pattern only
    factorise numerically (``qdldl.Solver.update``), which gives the bits a fresh
    analysis gives. Without pivoting an LDL^T of an indefinite matrix may be
    inaccurate, and QDLDL's refactorisation does not report a zero pivot: every
    solution is therefore checked, and one whose residual exceeds ``1e-8 |b|`` (or
    whose factorisation failed) is repeated by an :class:`OrderedSolver`. A singular
    but consistent system may thus be answered with one of its solutions, where a
    fresh analysis (which does report the zero pivot) hands it to SuperLU. The Newton
    tangents of the apparatus are positive definite or nearly so: ``fallbacks`` counts
    the repeated solves (``FESolution.linear_fallbacks``; none in the strain postures,
    ``python benchmarks/fe_posture.py``).

    Attributes
    ----------
    factorisations
        Number of solves performed (one factorisation each).
    fallbacks
        Solves repeated by SuperLU.
    """

    def __init__(self) -> None:
        self.factorisations = 0
        self.fallbacks = 0
        self._lu = OrderedSolver()
        self._ldl = None
        self._key = None      # (indptr, indices) of the pattern the symbolic analysis is of
        self._upper = None    # (positions of the upper triangle in A's data, its indices, its indptr)

    def _upper_part(self, A: sp.csc_matrix) -> sp.csc_matrix:
        """The upper triangle of ``A`` (through the map of its pattern)."""
        keep, indices, indptr = self._upper
        return sp.csc_matrix((A.data[keep], indices, indptr), shape=A.shape)

    def _analyse(self, A: sp.csc_matrix) -> None:
        """QDLDL's symbolic analysis (and a first factorisation) of ``A``'s pattern; raises on a zero pivot."""
        rows = A.indices
        cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        keep = np.flatnonzero(rows <= cols)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols[keep], minlength=A.shape[1]))])
        self._ldl, self._key = None, None
        self._upper = (keep, rows[keep], indptr)
        self._ldl = qdldl.Solver(self._upper_part(A), upper=True)
        self._key = _pattern_key(A)

    def solve(self, A: sp.spmatrix, b: np.ndarray) -> Optional[np.ndarray]:
        """Solve ``A x = b`` (``A`` symmetric sparse, CSR used without conversion).

        Returns the LDL^T's solution when it meets ``|A x - b| <= 1e-8 |b|``, else SuperLU's
        (``None`` if SuperLU finds ``A`` singular).
        """
        A, same = _prepared(A, self._key)
        self.factorisations += 1
        x = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # overflow in an unpivoted factorisation: checked below
            try:
                if same:
                    self._ldl.update(self._upper_part(A), upper=True)
                else:
                    self._analyse(A)
                x = self._ldl.solve(b)
            except (RuntimeError, ValueError):   # a zero pivot in the analysis, or a pattern QDLDL cannot take
                pass
        if x is not None and np.all(np.isfinite(x)) and np.linalg.norm(A @ x - b) <= 1e-8 * np.linalg.norm(b):
            return x
        self.fallbacks += 1
        return self._lu.solve(A, b)


class LinearSolver(Protocol):
    """What :func:`fem.newton.minimize` needs of a linear solver."""

    factorisations: int
    fallbacks: int

    def solve(self, A: sp.spmatrix, b: np.ndarray) -> Optional[np.ndarray]:
        ...


#: the solvers ``fem.solver.linear_solver`` names
SOLVERS = {"ldl": LDLSolver, "superlu": OrderedSolver}


def linear_solver(name: str = "ldl") -> LinearSolver:
    """A new solver of the kind ``name`` (a key of :data:`SOLVERS`)."""
    return SOLVERS[name]()
