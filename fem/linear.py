"""Sparse LU solves of the symmetric tangents of the FE potential.

The Newton steps of :func:`fem.newton.minimize` solve one symmetric sparse
system per iteration, and along a load ramp every tangent has the same
sparsity pattern. :func:`factorise` is SuperLU tuned for such matrices
(symmetric mode, minimum-degree ordering of A^T + A, relaxed diagonal
pivoting), faster than ``spsolve``'s default at the same accuracy.
:class:`OrderedSolver` also computes that fill-reducing ordering once per
pattern and reuses it, which skips SuperLU's ordering phase.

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
* SuperLU orderings: MMD on A^T + A (kept) gives 667 000 nonzeros in L + U;
  MMD on A^T A 815 000, COLAMD 1 110 000, reverse Cuthill-McKee 1 021 000, a
  geometric nested dissection of the flat pattern 1 170 000, all slower.
"""
from __future__ import annotations

import hashlib
import warnings
from typing import Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from .cache import Recent

__all__ = ["OrderedSolver", "factorise"]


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
    """

    def __init__(self) -> None:
        self.factorisations = 0
        self._key = None

    def _keep(self, A: sp.csc_matrix, ordering: tuple) -> None:
        self._key = (A.indptr, A.indices)   # the caller's arrays: later matrices often share them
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
