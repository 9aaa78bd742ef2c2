"""Verification of the ANS solid-shell kernel (fem.shell).

Closed form: a cantilever of length L, width b, thickness t under a tip force P deflects
P L^3 / (3 E I), I = b t^3 / 12 (Euler-Bernoulli; shear deflection is under 0.3 % at
L / t = 15). One layer of trilinear hexahedra locks in bending (plain SVK: 39 % of it on
8 elements, 66 % on 16); with the assumed transverse shear the deflection is about 0.88 of
it on both meshes: the rest is the one-layer element's constant thickness strain (Poisson
stiffening, about 1 / (1 - nu^2) = 1.10) and the clamp, and it no longer depends on the mesh.
"""
from __future__ import annotations

import numpy as np
import pytest
from skfem import Basis, ElementHex1, ElementVector, MeshHex, condense, solve

from fem.forms import assemble_svk, lame
from fem.shell import ans_energy, assemble_ans

L, B, T, E_Y, NU, P = 12e-3, 2e-3, 0.8e-3, 100e6, 0.3, 1e-3


def _beam(nx: int):
    """One-layer strip; ``init_tensor(x, y, z)`` maps reference axes (0, 1, 2) to (z, x, y), so
    the thickness goes along y to be the kernel's zeta (axis 2), as in meshes.apparatus."""
    mesh = MeshHex.init_tensor(np.linspace(0, L, nx + 1), np.linspace(0, T, 2), np.linspace(0, B, 3))
    return Basis(mesh, ElementVector(ElementHex1()), intorder=2)


def _tip_deflection(basis, assemble) -> float:
    lam, mu = lame(E_Y, NU)
    K = assemble(basis, np.zeros(basis.N), lam, mu)[2]
    clamp = basis.get_dofs(lambda x: x[0] < 1e-12).all()
    tip = basis.get_dofs(lambda x: x[0] > L - 1e-12).nodal["u^2"]
    f = np.zeros(basis.N)
    f[tip] = P / len(tip)
    return float(solve(*condense(K, f, D=clamp))[tip].mean())


def test_cantilever_without_shear_locking():
    exact = P * L ** 3 / (3 * E_Y * B * T ** 3 / 12)
    ans = {nx: _tip_deflection(_beam(nx), assemble_ans) / exact for nx in (8, 16)}
    plain = {nx: _tip_deflection(_beam(nx), assemble_svk) / exact for nx in (8, 16)}
    print(f"\n[cantilever / beam theory] ANS {ans}, plain SVK {plain}")
    assert all(0.85 < v < 1.0 for v in ans.values())
    assert abs(ans[16] / ans[8] - 1) < 0.02
    assert plain[8] < 0.5 * ans[8]


@pytest.fixture(scope="module")
def bent():
    basis = _beam(6)
    rng = np.random.default_rng(0)
    return basis, 1e-4 * rng.standard_normal(basis.N), rng


def test_without_substitution_equals_plain_svk(bent):
    basis, u, _ = bent
    e0, r0, K0 = assemble_svk(basis, u, 3e7, 2e7)
    e1, r1, K1 = assemble_ans(basis, u, 3e7, 2e7, ans=False)
    assert e1 == pytest.approx(e0, rel=1e-12)
    assert np.abs(r1 - r0).max() <= 1e-10 * np.abs(r0).max()
    assert abs(K1 - K0).max() <= 1e-10 * abs(K0).max()


def test_residual_and_tangent_are_derivatives_of_the_energy(bent):
    basis, u, rng = bent
    e, r, K = assemble_ans(basis, u, 3e7, 2e7)
    assert ans_energy(basis, u, 3e7, 2e7) == pytest.approx(e, rel=1e-12)
    d, h = rng.standard_normal(basis.N), 1e-7
    plus, minus = assemble_ans(basis, u + h * d, 3e7, 2e7), assemble_ans(basis, u - h * d, 3e7, 2e7)
    assert (plus[0] - minus[0]) / (2 * h) == pytest.approx(r @ d, rel=1e-6)
    assert np.linalg.norm((plus[1] - minus[1]) / (2 * h) - K @ d) <= 1e-6 * np.linalg.norm(K @ d)
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()


def test_rigid_rotation_is_strain_free(bent):
    basis = bent[0]
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    X = basis.mesh.p.T
    u = np.zeros(basis.N)
    u[basis.nodal_dofs.T] = X @ R.T - X
    e, r, _ = assemble_ans(basis, u, 3e7, 2e7)
    assert abs(e) <= 1e-20
    assert np.abs(r).max() <= 1e-9
