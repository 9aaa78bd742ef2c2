r"""Total-Lagrangian Saint Venant–Kirchhoff solid: weak forms and a fast assembler.

Formulation (reference configuration, displacement :math:`u`, test
function :math:`v`, increment :math:`\Delta u`):

.. math::

    F &= I + \nabla u, \qquad
    E = \tfrac12 (F^T F - I), \\
    S &= \lambda \operatorname{tr}(E)\, I + 2 \mu E, \qquad
    P = F S, \\
    W &= \tfrac{\lambda}{2} \operatorname{tr}(E)^2 + \mu\, E : E,

with the residual (internal virtual work) and its consistent linearisation

.. math::

    r(u; v) &= \int_{\Omega_0} P : \nabla v \, \mathrm{d}X, \\
    a(u; \Delta u, v) &= \int_{\Omega_0}
        (\nabla \Delta u\, S) : \nabla v
        + F\, \Delta S : \nabla v \, \mathrm{d}X, \\
    \Delta S &= \lambda \operatorname{tr}(\Delta E)\, I + 2 \mu \Delta E,
    \qquad \Delta E = \operatorname{sym}(F^T \nabla \Delta u).

The Lamé parameters :math:`\lambda, \mu` (Pa) may differ per element (the
apparatus has several tissue regions), so they reach the forms through
``w`` like the displacement: ``w["u"]`` is the interpolated displacement
(``basis.interpolate(u)``), ``w["lam"]`` and ``w["mu"]`` are quadrature-point
fields of shape ``(nelems, nqp)``, e.g. ``np.broadcast_to(lam_e[:, None],
basis.dx.shape)`` (skfem wraps any ndarray of ndim > 1 as a
``DiscreteField``; a 1-d array would instead be *interpolated as a dof
vector*), or plain floats for a homogeneous body.

The decorated forms (``svk_energy``, ``svk_residual``, ``svk_tangent``) are
the readable reference. :func:`assemble_svk` evaluates the same integrals
in one vectorised pass (skfem calls a bilinear form once per pair of local
basis functions, 576 times for a trilinear vector hexahedron) and is what
the Newton solver should call; the tests check the two agree.

Use ``intorder=2`` (2×2×2 Gauss points, the usual full integration of
trilinear hexahedra) for ``ElementHex1``: skfem's default for that element
is ``intorder=6`` (64 points), eight times the work.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm, Functional, LinearForm
from skfem.element import ElementVector
from skfem.helpers import ddot, grad, mul, trace, transpose

__all__ = [
    "assemble_svk",
    "dead_traction",
    "element_green_lagrange",
    "green_lagrange",
    "lame",
    "svk_energy",
    "svk_residual",
    "svk_tangent",
]


def lame(E, nu):
    """Lamé parameters from Young's modulus and Poisson's ratio.

    Parameters
    ----------
    E
        Young's modulus (Pa), scalar or array; must be positive.
    nu
        Poisson's ratio, scalar or array; must lie in (-1, 0.5).

    Returns
    -------
    (lam, mu)
        First and second Lamé parameters (Pa), broadcast like the inputs.

    Raises
    ------
    ValueError
        If ``E`` is not positive or ``nu`` is outside (-1, 0.5).
    """
    E = np.asarray(E, dtype=float)
    nu = np.asarray(nu, dtype=float)
    if np.any(~(E > 0)):
        raise ValueError(f"Young's modulus must be positive; got {E.min()!r}.")
    if np.any(~((nu > -1.0) & (nu < 0.5))):
        bad = nu[~((nu > -1.0) & (nu < 0.5))] if nu.ndim else nu
        raise ValueError(
            f"Poisson's ratio must lie in (-1, 0.5); got {np.ravel(bad)[0]!r}."
        )
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    if lam.ndim == 0:
        return float(lam), float(mu)
    return lam, mu


def _identity_like(A):
    """Identity broadcastable against ``A`` of shape (n, n, ...)."""
    n = A.shape[0]
    return np.eye(n).reshape((n, n) + (1,) * (A.ndim - 2))


def green_lagrange(grad_u):
    """Green–Lagrange strain ``E = (FᵀF − I)/2`` with ``F = I + grad_u``.

    Parameters
    ----------
    grad_u
        Displacement gradient in skfem's layout, shape ``(3, 3, ...)``
        (component axes first, then elements and quadrature points), or a
        single 3×3 matrix.

    Returns
    -------
    ndarray
        ``E`` with the shape of ``grad_u`` (dimensionless).
    """
    eye = _identity_like(grad_u)
    F = grad_u + eye
    return 0.5 * (mul(transpose(F), F) - eye)


def _stress(E, lam, mu):
    """Second Piola–Kirchhoff stress ``λ tr(E) I + 2μ E`` (skfem layout)."""
    return lam * trace(E) * _identity_like(E) + 2.0 * mu * E


def _state(w):
    """Deformation gradient and 2nd Piola–Kirchhoff stress at the quadrature points."""
    grad_u = grad(w["u"])
    F = grad_u + _identity_like(grad_u)
    S = _stress(green_lagrange(grad_u), w["lam"], w["mu"])
    return F, S


@Functional
def svk_energy(w):
    """Stored energy density ``λ/2 tr(E)² + μ E:E`` (J/m³); integrates to J."""
    E = green_lagrange(grad(w["u"]))
    return 0.5 * w["lam"] * trace(E) ** 2 + w["mu"] * ddot(E, E)


@LinearForm
def svk_residual(v, w):
    """Internal virtual work ``P : grad v`` with ``P = F S`` (N per unit test function)."""
    F, S = _state(w)
    return ddot(mul(F, S), grad(v))


@BilinearForm
def svk_tangent(du, v, w):
    """Consistent tangent ``(grad du S) : grad v + F dS : grad v``."""
    F, S = _state(w)
    FtdG = mul(transpose(F), grad(du))
    dE = 0.5 * (FtdG + transpose(FtdG))
    dS = _stress(dE, w["lam"], w["mu"])
    return ddot(mul(grad(du), S) + mul(F, dS), grad(v))


def dead_traction(traction):
    """Factory: dead (nominal) traction load ``∫ t · v dA₀`` on a FacetBasis.

    Parameters
    ----------
    traction
        Constant traction vector (Pa) per unit *reference* area, shape (3,).

    Returns
    -------
    LinearForm
        Assemble it on a ``FacetBasis`` of the loaded facets to get the
        consistent nodal forces (N); their sum is ``t`` times the facet area.
    """
    t = np.asarray(traction, dtype=float).reshape(3, 1, 1)

    @LinearForm
    def _dead_traction(v, w):
        return np.sum(t * v, axis=0)

    return _dead_traction


# ---------------------------------------------------------------------------
# Vectorised assembler
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Kernel:
    """Per-basis data that does not change between Newton iterations."""

    grads: np.ndarray  # (nel, nqp, nb, 3) reference gradients of the scalar shape functions
    dx: np.ndarray  # (nel, nqp) quadrature weights times Jacobian determinants
    edofs: np.ndarray  # (nel, nb*3) global dofs, local order node-major (3a + i)
    ndofs: int
    csr_indptr: np.ndarray
    csr_indices: np.ndarray
    csr_slot: np.ndarray  # position in the CSR data array of every element-matrix entry


_KERNELS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _csr_pattern(edofs, n):
    """CSR structure of the global matrix and the CSR slot of every element entry.

    Returns ``(indptr, indices, slot)`` where ``slot`` has one entry per
    element-matrix coefficient in the order ``(element, row, column)``. For
    ElementVector bases the global dofs are interleaved (dof ``3s + i`` is
    component ``i`` of scalar dof ``s``), so the pattern is found on the
    scalar dofs (nine times fewer keys to sort) and expanded into 3×3 blocks.
    """
    nel, ndof_e = edofs.shape
    nb = ndof_e // 3
    sdofs = edofs[:, 0::3] // 3
    interleaved = n % 3 == 0 and np.array_equal(
        edofs.reshape(nel, nb, 3), 3 * sdofs[:, :, None] + np.arange(3)
    )
    if not interleaved:
        rows = np.repeat(edofs, ndof_e, axis=1).ravel().astype(np.int64)
        cols = np.tile(edofs, (1, ndof_e)).ravel().astype(np.int64)
        keys, slot = np.unique(rows * n + cols, return_inverse=True)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(keys // n, minlength=n), out=indptr[1:])
        return indptr.astype(np.int32), (keys % n).astype(np.int32), slot.ravel()
    nn = n // 3
    brows = np.repeat(sdofs, nb, axis=1).ravel().astype(np.int64)
    bcols = np.tile(sdofs, (1, nb)).ravel().astype(np.int64)
    bkeys, bslot = np.unique(brows * nn + bcols, return_inverse=True)
    brow, bcol = bkeys // nn, bkeys % nn
    bptr = np.zeros(nn + 1, dtype=np.int64)
    np.cumsum(np.bincount(brow, minlength=nn), out=bptr[1:])
    width = np.diff(bptr)  # blocks per block row
    # dof row 3p+i holds columns 3q+k of every block (p, q), in order of q then k
    j = np.arange(bkeys.size) - bptr[brow]
    ik = np.arange(3)
    pos = (9 * bptr[brow][:, None, None] + 3 * ik[None, :, None] * width[brow][:, None, None]
           + 3 * j[:, None, None] + ik[None, None, :])  # (nnzb, 3 rows i, 3 cols k)
    indices = np.empty(9 * bkeys.size, dtype=np.int32)
    indices[pos] = (3 * bcol[:, None, None] + ik[None, None, :]).astype(np.int32)
    indptr = np.empty(n + 1, dtype=np.int64)
    indptr[:-1] = (9 * bptr[:-1, None] + 3 * ik[None, :] * width[:, None]).ravel()
    indptr[-1] = 9 * bkeys.size
    slot = pos[bslot.reshape(nel, nb, nb)].transpose(0, 1, 3, 2, 4).ravel()
    return indptr.astype(np.int32), indices, slot


def _kernel(basis) -> _Kernel:
    """Build (once per basis, cached weakly) the gradients and CSR pattern."""
    cached = _KERNELS.get(basis)
    if cached is not None:
        return cached
    if not isinstance(basis.elem, ElementVector) or basis.elem.dim != 3:
        raise ValueError(
            "assemble_svk needs a basis of ElementVector over a 3-d scalar "
            f"element; got {type(basis.elem).__name__}."
        )
    nb = basis.Nbfun // 3
    # ElementVector orders local dofs node-major: local dof 3a+i is
    # component i of scalar shape function a (skfem ElementVector.gbasis).
    grads = np.stack([basis.basis[3 * a][0].grad[0] for a in range(nb)])  # (nb, 3, nel, nqp)
    grads = np.ascontiguousarray(grads.transpose(2, 3, 0, 1))
    edofs = np.ascontiguousarray(basis.element_dofs.T)
    n = basis.N
    indptr, indices, slot = _csr_pattern(edofs, n)
    kernel = _Kernel(
        grads=grads,
        dx=np.ascontiguousarray(basis.dx),
        edofs=edofs,
        ndofs=n,
        csr_indptr=indptr,
        csr_indices=indices,
        csr_slot=slot,
    )
    _KERNELS[basis] = kernel
    return kernel


def _per_element(value, nel, name):
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(nel, float(arr))
    if arr.shape != (nel,):
        raise ValueError(f"{name} must be a scalar or have shape ({nel},); got shape {arr.shape}.")
    return arr


def assemble_svk(basis, u, lam_e, mu_e):
    """Energy, residual and consistent tangent of the SVK solid in one pass.

    Evaluates exactly the integrals of :data:`svk_energy`,
    :data:`svk_residual` and :data:`svk_tangent` (on ``basis``' quadrature)
    with batched matrix products instead of skfem's loop over local basis
    function pairs. The element gradients and the CSR sparsity pattern are
    computed on the first call for a basis and cached (weakly) afterwards.

    Parameters
    ----------
    basis
        ``CellBasis`` of ``ElementVector(<3-d scalar element>)``, e.g.
        ``Basis(MeshHex(...), ElementVector(ElementHex1()), intorder=2)``.
    u
        Displacement dof vector (m), shape ``(basis.N,)``.
    lam_e, mu_e
        Lamé parameters (Pa) per element, shape ``(nelems,)``, or scalars.

    Returns
    -------
    energy : float
        Stored energy (J).
    residual : ndarray
        Internal force vector ``∂energy/∂u`` (N), shape ``(basis.N,)``.
    tangent : scipy.sparse.csr_matrix
        ``∂residual/∂u`` (N/m), symmetric, shape ``(basis.N, basis.N)``.

    Raises
    ------
    ValueError
        If the basis is not a 3-d vector basis or a Lamé array has the wrong shape.
    """
    k = _kernel(basis)
    nel, nqp, nb, _ = k.grads.shape
    lam = _per_element(lam_e, nel, "lam_e")[:, None]
    mu = _per_element(mu_e, nel, "mu_e")[:, None]
    G = k.grads
    ue = np.asarray(u, dtype=float)[k.edofs].reshape(nel, 1, nb, 3)

    # F[e,q,i,J] = δ_iJ + Σ_a u[e,a,i] G[e,q,a,J]
    F = np.matmul(ue.transpose(0, 1, 3, 2), G) + np.eye(3)
    E = 0.5 * (np.matmul(F.transpose(0, 1, 3, 2), F) - np.eye(3))
    trE = np.trace(E, axis1=2, axis2=3)
    S = (lam * trE)[..., None, None] * np.eye(3) + (2.0 * mu)[..., None, None] * E
    energy = float(np.sum(k.dx * (0.5 * lam * trE**2 + mu * np.sum(E * E, axis=(2, 3)))))

    # residual: r[e,a,i] = Σ_q dx P[e,q,i,J] G[e,q,a,J]
    P = np.matmul(F, S) * k.dx[..., None, None]
    Gq = G.transpose(0, 2, 1, 3).reshape(nel, nb, nqp * 3)
    re = np.matmul(Gq, P.transpose(0, 1, 3, 2).reshape(nel, nqp * 3, 3))  # (nel, nb, 3)
    residual = np.bincount(k.edofs.ravel(), weights=re.ravel(), minlength=k.ndofs)

    # Tangent, per local pair (a, i), (b, k) with H_ai = (F G_a)_i,
    # b = F Fᵀ and g_ab = G_a · G_b:
    #   F dS : grad v = λ H_ai H_bk + μ (H_ak H_bi + b_ik g_ab)
    #   (grad du S) : grad v = (G_a · S G_b) δ_ik.
    # λ and μ are constant per element, so the quadrature sums are taken
    # first and scaled afterwards (batched matrix products, no 4-d einsum).
    H = np.matmul(G, F.transpose(0, 1, 3, 2)).reshape(nel, nqp, 3 * nb)
    X = np.matmul(H.transpose(0, 2, 1) * k.dx[:, None, :], H).reshape(nel, nb, 3, nb, 3)
    Ke = lam[:, :, None, None, None] * X + mu[:, :, None, None, None] * X.transpose(0, 1, 4, 3, 2)
    g = np.matmul(G, G.transpose(0, 1, 3, 2)) * k.dx[..., None, None]  # (nel, nqp, nb, nb)
    bF = np.matmul(F, F.transpose(0, 1, 3, 2))  # (nel, nqp, 3, 3)
    Y = np.matmul(g.reshape(nel, nqp, nb * nb).transpose(0, 2, 1), bF.reshape(nel, nqp, 9))
    Ke += mu[:, :, None, None, None] * Y.reshape(nel, nb, nb, 3, 3).transpose(0, 1, 3, 2, 4)
    GS = (np.matmul(G, S) * k.dx[..., None, None]).transpose(0, 2, 1, 3).reshape(nel, nb, nqp * 3)
    Kg = np.matmul(GS, Gq.transpose(0, 2, 1))  # (nel, nb, nb)
    Ke += Kg[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]

    data = np.bincount(k.csr_slot, weights=Ke.ravel(), minlength=k.csr_indices.size)
    tangent = sp.csr_matrix((data, k.csr_indices, k.csr_indptr), shape=(k.ndofs, k.ndofs))
    return energy, residual, tangent


def element_green_lagrange(basis, u):
    """Element-averaged Green–Lagrange strain (volume-weighted over quadrature points).

    Parameters
    ----------
    basis
        ``CellBasis`` of ``ElementVector(<3-d scalar element>)``.
    u
        Displacement dof vector (m), shape ``(basis.N,)``.

    Returns
    -------
    ndarray
        Shape ``(nelems, 3, 3)``, dimensionless.
    """
    E = green_lagrange(grad(basis.interpolate(u)))  # (3, 3, nel, nqp)
    dx = basis.dx
    return np.einsum("ijeq,eq->eij", E, dx) / dx.sum(axis=1)[:, None, None]
