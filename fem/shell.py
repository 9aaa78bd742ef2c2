r"""Solid-shell SVK kernel with assumed natural transverse shear strains (ANS).

Why: one layer of trilinear hexahedra through the 0.5-0.8 mm thick apparatus,
integrated at 2x2x2 points, *locks in bending*: bending the sheet along xi
(the finger axis) makes the covariant shear strain E_{xi zeta} vary linearly
in xi, a parasitic shear whose energy grows as (element length / thickness)^2.
On the apparatus the difference between the bone-side and the dorsal
central-slip strain (posture 3) grew from 0.03 to 0.11 % strain as the mesh
went from 1.5 to 0.6 mm, and the slip strains of Eq. 1 did not converge. The standard remedy for solid shells (assumed natural strain,
Bathe and Dvorkin 1986; for solid shells Hauptmann and Schweizerhof 1998,
Betsch and Stein 1995) samples the transverse shear strains where the
parasitic part vanishes: E_{xi zeta} on the line xi = 1/2 and E_{eta zeta}
on eta = 1/2 of the reference cube, at each quadrature point's other
coordinates. The kernel takes the reference axis zeta (the third) as the
thickness direction, as :mod:`meshes.apparatus` orders its hexahedra; a mesh
in another node order must be permuted to match (see tests/test_fem_shell.py).

Formulation: with covariant bases G_a = dX/dxi_a and g_a = dx/dxi_a, the
covariant Green-Lagrange strains are E_ab = (g_a . g_b - G_a . G_b) / 2;
E_13 and E_23 are replaced by their values at the sampling points, and the
energy density is the SVK one, W = 1/2 E_ab C^{abcd} E_cd with
C^{abcd} = lam G^ab G^cd + mu (G^ac G^bd + G^ad G^bc) (G^ab the contravariant
reference metric). The strains are still functions of the nodal positions
only, so W is a potential: the residual and the consistent tangent (material
B^T C B plus geometric term) are its exact derivatives, and a rigid motion is
strain free. Homogeneous strain states are reproduced exactly (patch test),
so the uniaxial-tension verification is unchanged; without the substitution
the kernel equals :func:`fem.forms.assemble_svk` (tested).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .forms import _kernel, _per_element

__all__ = ["assemble_ans", "ans_energy"]

_VOIGT = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_SETS = (0, 0, 0, 0, 1, 2)   # point set of each Voigt strain: quadrature points, xi = 1/2, eta = 1/2


@dataclass(frozen=True)
class _Shell:
    """Per-basis constants: natural derivatives at the points where each strain is sampled."""

    X: np.ndarray        # (nel, nb, 3) reference node positions
    dN: tuple            # natural derivatives (nqp, nb, 3) at the quadrature points, xi- and eta-lines
    D: np.ndarray        # (nb, 3 * nqp * 3) the three dN side by side, for one matrix product
    M0: np.ndarray       # (3, nel, nqp, 3, 3) reference metrics G_a . G_b at the three point sets
    P: np.ndarray        # (3 * nqp * 9, nb * nb) dN_Aa dN_Bb per point set, point and (a, b)
    Bsel: np.ndarray     # (nqp, 6 * nb, 9) Voigt strain derivatives by the bases g_c at point set s, (s, c)
    C: np.ndarray        # (2, nel, nqp, 6, 6) Voigt G^ab G^cd and G^ac G^bd + G^ad G^bc
    dx: np.ndarray       # (nel, nqp)


_SHELLS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _natural_derivatives(elem, points: np.ndarray) -> np.ndarray:
    """(npts, nb, 3) derivatives of the scalar shape functions in reference coordinates."""
    return np.stack([elem.lbasis(points, a)[1] for a in range(elem.doflocs.shape[0])]).transpose(2, 0, 1)


def _moduli(Ginv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Voigt matrices of G^ab G^cd and of G^ac G^bd + G^ad G^bc (shear entries engineering)."""
    idx = np.array(_VOIGT)
    a, b = idx[:, 0], idx[:, 1]
    GG = Ginv[..., a[:, None], b[:, None]] * Ginv[..., a[None, :], b[None, :]]
    sym = (Ginv[..., a[:, None], a[None, :]] * Ginv[..., b[:, None], b[None, :]]
           + Ginv[..., a[:, None], b[None, :]] * Ginv[..., b[:, None], a[None, :]])
    return GG, sym


def _shell(basis, ans: bool) -> _Shell:
    """The constants of ``basis`` (computed once, cached weakly with the basis)."""
    cache = _SHELLS.setdefault(basis, {})
    if ans in cache:
        return cache[ans]
    elem = basis.elem.elem
    Q = basis.quadrature[0]
    lines = [Q, Q.copy(), Q.copy()]
    if ans:
        lines[1][0] = 0.5      # E_{xi zeta} sampled on xi = 1/2
        lines[2][1] = 0.5      # E_{eta zeta} sampled on eta = 1/2
    dN = tuple(_natural_derivatives(elem, p) for p in lines)
    mesh = basis.mesh
    X = np.ascontiguousarray(mesh.p[:, mesh.t].transpose(2, 1, 0))
    D = np.concatenate([d.transpose(1, 0, 2).reshape(d.shape[1], -1) for d in dN], axis=1)
    G = _bases(X, D)
    M0 = np.einsum("seqia,seqib->seqab", G, G)
    Ginv = np.linalg.inv(M0[0])
    nqp, nb = dN[0].shape[:2]
    P = np.concatenate([np.einsum("qAa,qBb->qabAB", d, d).reshape(nqp * 9, nb * nb) for d in dN])
    dx = basis.quadrature[1][None, :] * np.abs(np.linalg.det(G[0]))
    out = _Shell(X=X, dN=dN, D=D, M0=M0, P=P, Bsel=_b_selector(dN), C=np.stack(_moduli(Ginv)), dx=dx)
    cache[ans] = out
    return out


def _blocked(a: np.ndarray, b: np.ndarray, rows: int = 64) -> np.ndarray:
    """``a @ b`` in blocks of ``rows`` rows of ``a``.

    Why: each block stays under OpenBLAS's threading threshold; threaded products of this
    size cost 5-10 times more CPU on a loaded two-core machine (measured: 7.8 ms against
    0.4 ms for the geometric stiffness of the default mesh).
    """
    return np.concatenate([a[i:i + rows] @ b for i in range(0, a.shape[0], rows)])


def _bases(x: np.ndarray, D: np.ndarray) -> np.ndarray:
    """(3, nel, nqp, 3 i, 3 a) covariant bases dx/dxi_a of node positions ``x`` (nel, nb, 3)."""
    nel, nb = x.shape[:2]
    g = _blocked(x.transpose(0, 2, 1).reshape(nel * 3, nb), D).reshape(nel, 3, 3, -1, 3)
    return g.transpose(2, 0, 3, 1, 4)


def _strains(sh: _Shell, u: np.ndarray, edofs: np.ndarray):
    """Current covariant bases at the three point sets and the Voigt strains (nel, nqp, 6)."""
    nel, nb = sh.X.shape[:2]
    g = _bases(sh.X + np.asarray(u, dtype=float)[edofs].reshape(nel, nb, 3), sh.D)
    m = np.einsum("seqia,seqib->seqab", g, g) - sh.M0
    e = np.stack([0.5 * m[0, ..., 0, 0], 0.5 * m[0, ..., 1, 1], 0.5 * m[0, ..., 2, 2],
                  m[0, ..., 0, 1], m[1, ..., 0, 2], m[2, ..., 1, 2]], axis=-1)
    return g, e


def _stress(sh: _Shell, e: np.ndarray, lam: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Contravariant 2nd Piola-Kirchhoff stress in Voigt form (nel, nqp, 6)."""
    return (lam[:, None, None] * np.einsum("eqIJ,eqJ->eqI", sh.C[0], e)
            + mu[:, None, None] * np.einsum("eqIJ,eqJ->eqI", sh.C[1], e))


def ans_energy(basis, u: np.ndarray, lam_e, mu_e, ans: bool = True) -> float:
    """Strain energy [J] alone (for line searches); same value as ``assemble_ans(...)[0]``."""
    k = _kernel(basis)
    sh = _shell(basis, ans)
    nel = sh.X.shape[0]
    lam, mu = _per_element(lam_e, nel, "lam_e"), _per_element(mu_e, nel, "mu_e")
    _, e = _strains(sh, u, k.edofs)
    return float(0.5 * np.sum(sh.dx * np.sum(e * _stress(sh, e, lam, mu), axis=-1)))


def _b_selector(dN: tuple) -> np.ndarray:
    """(nqp, 6 nb, 9): dE_I / dx_Ai = sum_(s, c) sel[q, (I, A), (s, c)] g_s[i, c], from
    d(g_a . g_b) / dx_Ai = dN_Aa g_bi + dN_Ab g_ai at the point set s of strain I."""
    nqp, nb = dN[0].shape[:2]
    sel = np.zeros((nqp, 6, nb, 3, 3))
    for I, ((a, b), s) in enumerate(zip(_VOIGT, _SETS)):
        sel[:, I, :, s, b] += dN[s][:, :, a]
        if a != b:
            sel[:, I, :, s, a] += dN[s][:, :, b]
    return sel.reshape(nqp, 6 * nb, 9)


def _b_matrix(sh: _Shell, g: np.ndarray) -> np.ndarray:
    """(nel, nqp, 6, nb * 3) derivatives of the Voigt strains by the nodal positions (node-major)."""
    nel, nqp = g.shape[1:3]
    gv = g.transpose(1, 2, 0, 4, 3).reshape(nel, nqp, 9, 3)
    return np.matmul(sh.Bsel[None], gv).reshape(nel, nqp, 6, -1)


def _geometric(sh: _Shell, S: np.ndarray) -> np.ndarray:
    """(nel, nb, nb) initial-stress stiffness: sum_q dx dN S dN^T over each strain's sampling points."""
    nel, nqp = S.shape[:2]
    Sw = S * sh.dx[..., None]
    m = np.zeros((nel, 3, nqp, 3, 3))
    for s_, (a, b), col in ((0, (0, 0), 0), (0, (1, 1), 1), (0, (2, 2), 2), (0, (0, 1), 3), (1, (0, 2), 4),
                            (2, (1, 2), 5)):
        m[:, s_, :, a, b] = Sw[..., col]
        m[:, s_, :, b, a] = Sw[..., col]
    nb = sh.X.shape[1]
    return _blocked(m.reshape(nel, -1), sh.P).reshape(nel, nb, nb)


def assemble_ans(basis, u: np.ndarray, lam_e, mu_e, ans: bool = True):
    """Energy [J], residual [N] and consistent tangent [N/m] (CSR, the pattern of
    :func:`fem.forms.assemble_svk`) of the ANS solid shell; ``ans=False`` gives plain SVK."""
    k = _kernel(basis)
    sh = _shell(basis, ans)
    nel, nb = sh.X.shape[:2]
    lam, mu = _per_element(lam_e, nel, "lam_e"), _per_element(mu_e, nel, "mu_e")
    g, e = _strains(sh, u, k.edofs)
    S = _stress(sh, e, lam, mu)
    C = lam[:, None, None, None] * sh.C[0] + mu[:, None, None, None] * sh.C[1]
    energy = float(0.5 * np.sum(sh.dx * np.sum(e * S, axis=-1)))
    B = _b_matrix(sh, g)                                           # (nel, nqp, 6, 3 nb)
    Bw = (B * sh.dx[..., None, None]).transpose(0, 3, 1, 2).reshape(nel, 3 * nb, -1)
    re = np.matmul(Bw, S.reshape(nel, -1, 1))[..., 0]
    CB = np.matmul(C, B).reshape(nel, -1, 3 * nb)
    Ke = np.matmul(Bw, CB).reshape(nel, nb, 3, nb, 3)
    Ke += _geometric(sh, S)[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]
    residual = np.bincount(k.edofs.ravel(), weights=re.ravel(), minlength=k.ndofs)
    data = np.bincount(k.csr_slot, weights=Ke.ravel(), minlength=k.csr_indices.size)
    tangent = sp.csr_matrix((data, k.csr_indices, k.csr_indptr), shape=(k.ndofs, k.ndofs))
    return energy, residual, tangent
