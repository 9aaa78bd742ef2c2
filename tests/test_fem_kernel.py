"""Verification of the SVK solid kernel (fem.forms) and the Newton solver (fem.newton).

Closed forms used: for Saint Venant–Kirchhoff in uniaxial stress the second
Piola–Kirchhoff stress is S11 = E_Y E11 exactly and E22 = E33 = -ν E11, so
a bar of reference section A0 under an axial dead force F stretches by λ
with F = A0 E_Y λ (λ² - 1) / 2. A trilinear hexahedral mesh represents the
homogeneous solution exactly, so the FE answer should match to round-off.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import brentq
from skfem import Basis, ElementHex1, ElementVector, FacetBasis, MeshHex

from fem.forms import (
    assemble_svk,
    dead_traction,
    element_green_lagrange,
    green_lagrange,
    lame,
    svk_energy,
    svk_residual,
    svk_tangent,
)
from fem.newton import newton, solve_load_steps

L, W, H = 20e-3, 4e-3, 1e-3  # strip length, width, thickness (m)
E_Y, NU = 500e6, 0.3  # Pa


def _strip(nx=10, ny=4, nz=2):
    mesh = MeshHex.init_tensor(np.linspace(0, L, nx + 1), np.linspace(0, W, ny + 1), np.linspace(0, H, nz + 1))
    return mesh, Basis(mesh, ElementVector(ElementHex1()), intorder=2)


def _strip_supports(mesh, basis):
    """x fixed on the face x=0; y at the origin; z at the origin and at (0, W, 0)."""
    p = mesh.p
    left = np.flatnonzero(np.isclose(p[0], 0.0))
    origin = np.flatnonzero(np.all(np.isclose(p, 0.0), axis=0))[0]
    corner = np.flatnonzero(np.isclose(p[0], 0) & np.isclose(p[1], W) & np.isclose(p[2], 0))[0]
    nd = basis.nodal_dofs
    return np.concatenate([nd[0, left], [nd[1, origin], nd[2, origin], nd[2, corner]]])


def _end_load(mesh, basis, force):
    """Consistent nodal forces of a total axial dead force (N) on the face x=L."""
    facets = mesh.facets_satisfying(lambda x: np.isclose(x[0], L))
    fb = FacetBasis(mesh, basis.elem, facets=facets, intorder=2)
    return dead_traction([force / (W * H), 0.0, 0.0]).assemble(fb)


def _loaded_problem(basis, lam_e, mu_e, f_ext):
    def make(t):
        def residual_and_tangent(u):
            energy, r, K = assemble_svk(basis, u, lam_e, mu_e)
            return energy - t * f_ext @ u, r - t * f_ext, K
        return residual_and_tangent
    return make


def _uniaxial_force(stretch, young=E_Y):
    return W * H * young * stretch * (stretch**2 - 1.0) / 2.0


def _stretch_for_force(force, young):
    return brentq(lambda s: _uniaxial_force(s, young) - force, 1.0, 3.0, xtol=1e-15, rtol=1e-15)


def _distorted_block(rng, n=(3, 2, 2), amp=0.08):
    mesh = MeshHex.init_tensor(*(np.linspace(0, 1e-3 * k, k + 1) for k in n))
    p = mesh.p + amp * 1e-3 * rng.uniform(-1, 1, mesh.p.shape)
    return MeshHex(p, mesh.t)


def _skfem_fields(basis, u, lam_e, mu_e):
    shape = basis.dx.shape
    return dict(
        u=basis.interpolate(u),
        lam=np.broadcast_to(np.asarray(lam_e, float).reshape(-1, 1), shape),
        mu=np.broadcast_to(np.asarray(mu_e, float).reshape(-1, 1), shape),
    )


# ---------------------------------------------------------------------------
# Material helpers
# ---------------------------------------------------------------------------

def test_lame_matches_textbook_and_rejects_bad_input():
    lam, mu = lame(E_Y, NU)
    assert mu == pytest.approx(E_Y / 2.6)
    assert lam == pytest.approx(E_Y * 0.3 / (1.3 * 0.4))
    # Young's modulus back from the Lamé pair
    assert mu * (3 * lam + 2 * mu) / (lam + mu) == pytest.approx(E_Y, rel=1e-14)
    with pytest.raises(ValueError, match="Poisson"):
        lame(E_Y, 0.5)
    with pytest.raises(ValueError, match="Young"):
        lame(-1.0, 0.3)


def test_green_lagrange_of_a_single_matrix():
    grad_u = np.array([[0.1, 0.2, 0.0], [0.0, -0.05, 0.0], [0.0, 0.0, 0.0]])
    F = np.eye(3) + grad_u
    np.testing.assert_allclose(green_lagrange(grad_u), 0.5 * (F.T @ F - np.eye(3)), atol=1e-15)


# ---------------------------------------------------------------------------
# Kernel consistency
# ---------------------------------------------------------------------------

def test_fast_assembler_equals_skfem_forms():
    rng = np.random.default_rng(0)
    mesh = _distorted_block(rng)
    basis = Basis(mesh, ElementVector(ElementHex1()), intorder=2)
    lam_e = rng.uniform(1e6, 3e6, mesh.nelements)
    mu_e = rng.uniform(0.5e6, 1.5e6, mesh.nelements)
    u = 5e-5 * rng.standard_normal(basis.N)
    energy, r, K = assemble_svk(basis, u, lam_e, mu_e)
    w = _skfem_fields(basis, u, lam_e, mu_e)
    energy_ref = svk_energy.assemble(basis, **w)
    r_ref = svk_residual.assemble(basis, **w)
    K_ref = svk_tangent.assemble(basis, **w)
    assert isinstance(K, sp.csr_matrix)
    assert abs(energy - energy_ref) <= 1e-12 * abs(energy_ref)
    assert np.linalg.norm(r - r_ref) <= 1e-12 * np.linalg.norm(r_ref)
    assert abs(K - K_ref).max() <= 1e-12 * abs(K_ref).max()
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()


def test_tangent_and_residual_match_finite_differences():
    rng = np.random.default_rng(1)
    mesh = _distorted_block(rng, n=(2, 1, 1))
    basis = Basis(mesh, ElementVector(ElementHex1()), intorder=2)
    lam_e = rng.uniform(1e6, 3e6, mesh.nelements)
    mu_e = rng.uniform(0.5e6, 1.5e6, mesh.nelements)
    u = 5e-5 * rng.standard_normal(basis.N)  # about 5 % strain on 1 mm elements
    _, r, K = assemble_svk(basis, u, lam_e, mu_e)
    h = 1e-9  # m; the residual is a cubic in u, so central differences are exact up to h²
    K_fd = np.empty((basis.N, basis.N))
    for j in range(basis.N):
        e = np.zeros(basis.N)
        e[j] = h
        K_fd[:, j] = (assemble_svk(basis, u + e, lam_e, mu_e)[1] - assemble_svk(basis, u - e, lam_e, mu_e)[1]) / (2 * h)
    err_K = np.abs(K.toarray() - K_fd).max() / np.abs(K_fd).max()
    assert err_K <= 1e-6, err_K

    d = rng.standard_normal(basis.N)
    d *= 1e-9 / np.linalg.norm(d)
    dW = (assemble_svk(basis, u + d, lam_e, mu_e)[0] - assemble_svk(basis, u - d, lam_e, mu_e)[0]) / 2
    err_r = abs(dW - r @ d) / abs(r @ d)
    assert err_r <= 1e-6, err_r


def test_rigid_rotation_is_strain_and_stress_free():
    rng = np.random.default_rng(2)
    mesh = _distorted_block(rng)
    basis = Basis(mesh, ElementVector(ElementHex1()), intorder=2)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = 1.2  # rad
    K_axis = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(angle) * K_axis + (1 - np.cos(angle)) * K_axis @ K_axis
    u = basis.zeros()
    u[basis.nodal_dofs] = (R - np.eye(3)) @ mesh.p
    lam, mu = lame(E_Y, NU)
    energy, r, _ = assemble_svk(basis, u, lam, mu)
    # scale: the internal forces of a 1 % stretch of the same block
    u_ref = basis.zeros()
    u_ref[basis.nodal_dofs[0]] = 0.01 * mesh.p[0]
    r_scale = np.linalg.norm(assemble_svk(basis, u_ref, lam, mu)[1])
    assert np.abs(element_green_lagrange(basis, u)).max() <= 1e-12
    assert np.abs(green_lagrange(basis.interpolate(u).grad)).max() <= 1e-12
    assert np.linalg.norm(r) <= 1e-12 * r_scale
    assert abs(energy) <= 1e-20 * E_Y * 1e-9


# ---------------------------------------------------------------------------
# Closed-form problems
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("strain", [0.05, 0.15])
def test_uniaxial_tension_matches_closed_form(strain):
    mesh, basis = _strip()
    stretch = 1.0 + strain
    force = _uniaxial_force(stretch)
    f_ext = _end_load(mesh, basis, force)
    assert f_ext.sum() == pytest.approx(force, rel=1e-13)
    lam, mu = lame(E_Y, NU)
    fixed = _strip_supports(mesh, basis)
    out = solve_load_steps(_loaded_problem(basis, lam, mu, f_ext), basis.zeros(), steps=2, max_cuts=3,
                           fixed_dofs=fixed, fixed_values=0.0, tol=1e-10)
    assert out.converged, out.message
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    u_end = out.x[basis.nodal_dofs[0, right]].mean()
    err = abs(u_end / (strain * L) - 1.0)
    assert err <= 5e-3, err
    E = element_green_lagrange(basis, out.x)
    E11 = (stretch**2 - 1) / 2
    np.testing.assert_allclose(E[:, 0, 0], E11, rtol=1e-8)
    np.testing.assert_allclose(E[:, 1, 1], -NU * E11, rtol=1e-7)
    np.testing.assert_allclose(E[:, 2, 2], -NU * E11, rtol=1e-7)


def test_two_regions_in_series_strain_by_modulus():
    mesh, basis = _strip(nx=8, ny=2, nz=1)
    soft, stiff = 200e6, 600e6
    x_mid = mesh.p[0, mesh.t].mean(axis=0)
    young_e = np.where(x_mid < L / 2, soft, stiff)
    # ν = 0 makes each region's uniaxial state exact: no lateral mismatch at the interface
    lam_e, mu_e = lame(young_e, np.zeros_like(young_e))
    force = 60.0  # N: 6.8 % stretch in the soft half, 2.4 % in the stiff one
    f_ext = _end_load(mesh, basis, force)
    fixed = _strip_supports(mesh, basis)
    out = solve_load_steps(_loaded_problem(basis, lam_e, mu_e, f_ext), basis.zeros(), steps=2, max_cuts=3,
                           fixed_dofs=fixed, fixed_values=0.0, tol=1e-10)
    assert out.converged, out.message
    E = element_green_lagrange(basis, out.x)
    for young in (soft, stiff):
        s = _stretch_for_force(force, young)
        sel = young_e == young
        np.testing.assert_allclose(E[sel, 0, 0], (s**2 - 1) / 2, rtol=1e-8)
    s_soft, s_stiff = _stretch_for_force(force, soft), _stretch_for_force(force, stiff)
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    u_end = out.x[basis.nodal_dofs[0, right]].mean()
    assert u_end == pytest.approx((s_soft - 1 + s_stiff - 1) * L / 2, rel=1e-9)


# ---------------------------------------------------------------------------
# Newton and load stepping
# ---------------------------------------------------------------------------

def test_newton_converges_quadratically_on_the_strip(caplog):
    mesh, basis = _strip()
    f_ext = _end_load(mesh, basis, _uniaxial_force(1.15))
    lam, mu = lame(E_Y, NU)
    problem = _loaded_problem(basis, lam, mu, f_ext)(1.0)
    with caplog.at_level(logging.INFO, logger="fem.newton"):
        rep = newton(problem, basis.zeros(), fixed_dofs=_strip_supports(mesh, basis), fixed_values=0.0,
                     tol=1e-12, max_iter=20)
    assert rep.converged, rep.message
    assert rep.iterations <= 8
    assert len([rec for rec in caplog.records if rec.name == "fem.newton"]) == rep.iterations
    e = np.array(rep.residual_norms) / rep.residual_norms[0]
    # quadratic: e_{k+1} <= e_k² once started, wherever e_{k+1} is above round-off
    pairs = [(e[k], e[k + 1]) for k in range(1, len(e) - 1) if e[k + 1] > 1e-12]
    assert len(pairs) >= 2, e
    for ek, ek1 in pairs:
        assert ek1 <= ek**2, e


def test_load_stepping_cuts_an_impossible_step_and_reaches_the_end():
    mesh, basis = _strip()
    strain = 0.15
    f_ext = _end_load(mesh, basis, _uniaxial_force(1 + strain))
    lam, mu = lame(E_Y, NU)
    make = _loaded_problem(basis, lam, mu, f_ext)
    fixed = _strip_supports(mesh, basis)
    # the full load in one step needs 5 iterations; allow 4
    out = solve_load_steps(make, basis.zeros(), steps=1, max_cuts=4, fixed_dofs=fixed, fixed_values=0.0,
                           tol=1e-10, max_iter=4)
    assert out.converged, out.message
    assert out.cuts >= 1
    assert out.load == 1.0 and out.loads[-1] == 1.0
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    assert out.x[basis.nodal_dofs[0, right]].mean() == pytest.approx(strain * L, rel=1e-9)


def test_load_stepping_failure_is_reported_not_silent():
    mesh, basis = _strip(nx=4, ny=2, nz=1)
    f_ext = _end_load(mesh, basis, _uniaxial_force(1.15))
    lam, mu = lame(E_Y, NU)
    out = solve_load_steps(_loaded_problem(basis, lam, mu, f_ext), basis.zeros(), steps=1, max_cuts=2,
                           fixed_dofs=_strip_supports(mesh, basis), fixed_values=0.0, tol=1e-10, max_iter=1)
    assert not out.converged
    assert out.load == 0.0 and out.loads == []
    assert out.cuts == 2
    assert np.all(out.x == 0.0)  # the last converged state, not a failed iterate
    assert "load step 1" in out.message and "load reached t=0" in out.message
    assert "last residual" in out.message and "max iterations" in out.message


def test_newton_on_a_small_algebraic_system():
    # r(x) = x³ - a componentwise; x = a^(1/3); energy x⁴/4 - a x
    a = np.array([8.0, 27.0, 1.0])

    def problem(x):
        return float(np.sum(x**4 / 4 - a * x)), x**3 - a, sp.diags(3 * x**2).tocsr()

    rep = newton(problem, np.ones(3), fixed_dofs=[2], fixed_values=1.0, tol=1e-14, atol=1e-13)
    assert rep.converged, rep.message
    np.testing.assert_allclose(rep.x, [2.0, 3.0, 1.0], rtol=1e-13)
    assert len(rep.step_lengths) == rep.iterations == len(rep.increment_norms)


def test_newton_reports_singular_tangent_and_nan():
    def singular(x):
        return 0.0, x - 1.0, sp.csr_matrix((2, 2))

    rep = newton(singular, np.zeros(2), tol=1e-10)
    assert not rep.converged and "singular" in rep.message

    def not_finite(x):
        return float("nan"), np.full(2, np.nan), sp.identity(2, format="csr")

    rep = newton(not_finite, np.zeros(2), tol=1e-10)
    assert not rep.converged and "non-finite" in rep.message


def test_newton_prescribed_displacement_converges():
    """Prescribed end displacement (no load): the reaction matches the closed-form force."""
    mesh, basis = _strip(nx=6, ny=2, nz=1)
    lam, mu = lame(E_Y, NU)
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    fixed = np.concatenate([_strip_supports(mesh, basis), basis.nodal_dofs[0, right]])
    values = np.zeros(fixed.size)
    values[-right.size:] = 0.1 * L

    def problem(u):
        return assemble_svk(basis, u, lam, mu)

    rep = newton(problem, basis.zeros(), fixed_dofs=fixed, fixed_values=values, tol=1e-10)
    assert rep.converged, rep.message
    reaction = assemble_svk(basis, rep.x, lam, mu)[1][basis.nodal_dofs[0, right]].sum()
    assert reaction == pytest.approx(_uniaxial_force(1.1), rel=1e-9)
