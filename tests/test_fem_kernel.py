"""Verification of the SVK solid kernel (fem.forms), the Newton solver (fem.newton.minimize)
and the sparse LU solves (fem.linear).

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
from fem.linear import LDLSolver, OrderedSolver, factorise, linear_solver
from fem.newton import minimize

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
    def energy_residual_tangent(u):
        energy, r, K = assemble_svk(basis, u, lam_e, mu_e)
        return energy - f_ext @ u, r - f_ext, K
    return energy_residual_tangent


def _on_free_dofs(problem, n, fixed, values=0.0):
    """``problem`` with the dofs ``fixed`` held at ``values``, as a function of the free dofs
    (:func:`minimize` has no prescribed dofs), and the map from free dofs to the full vector."""
    free = np.setdiff1d(np.arange(n), fixed)
    u_fixed = np.zeros(n)
    u_fixed[fixed] = values

    def full(z):
        u = u_fixed.copy()
        u[free] = z
        return u

    def reduced(z):
        energy, r, K = problem(full(z))
        return energy, r[free], K[free][:, free]
    return reduced, full, free


def _solve_strip(basis, lam_e, mu_e, f_ext, fixed, tol=1e-10, **kwargs):
    """Solve the supported strip under ``f_ext`` from rest; the full displacement and the report."""
    reduced, full, free = _on_free_dofs(_loaded_problem(basis, lam_e, mu_e, f_ext), basis.N, fixed)
    rep = minimize(reduced, np.zeros(free.size), atol=tol * np.linalg.norm(f_ext[free]),
                   linear_solver=OrderedSolver(), **kwargs)
    return full(rep.x), rep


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
    u, rep = _solve_strip(basis, lam, mu, f_ext, _strip_supports(mesh, basis))
    assert rep.converged, rep.message
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    u_end = u[basis.nodal_dofs[0, right]].mean()
    err = abs(u_end / (strain * L) - 1.0)
    assert err <= 5e-3, err
    E = element_green_lagrange(basis, u)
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
    u, rep = _solve_strip(basis, lam_e, mu_e, f_ext, _strip_supports(mesh, basis))
    assert rep.converged, rep.message
    E = element_green_lagrange(basis, u)
    for young in (soft, stiff):
        s = _stretch_for_force(force, young)
        sel = young_e == young
        np.testing.assert_allclose(E[sel, 0, 0], (s**2 - 1) / 2, rtol=1e-8)
    s_soft, s_stiff = _stretch_for_force(force, soft), _stretch_for_force(force, stiff)
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    u_end = u[basis.nodal_dofs[0, right]].mean()
    assert u_end == pytest.approx((s_soft - 1 + s_stiff - 1) * L / 2, rel=1e-9)


# ---------------------------------------------------------------------------
# Newton (fem.newton.minimize)
# ---------------------------------------------------------------------------

def test_minimize_converges_quadratically_on_the_strip(caplog):
    mesh, basis = _strip()
    f_ext = _end_load(mesh, basis, _uniaxial_force(1.15))
    lam, mu = lame(E_Y, NU)
    with caplog.at_level(logging.DEBUG, logger="fem.newton"):
        _, rep = _solve_strip(basis, lam, mu, f_ext, _strip_supports(mesh, basis), tol=1e-12, max_iter=20)
    assert rep.converged, rep.message
    assert rep.iterations <= 8
    assert len([rec for rec in caplog.records if rec.name == "fem.newton"]) == rep.iterations
    assert len(rep.step_lengths) == len(rep.increment_norms) == len(rep.residual_norms) - 1 == rep.iterations
    e = np.array(rep.residual_norms) / rep.residual_norms[0]
    # quadratic: e_{k+1} <= e_k² once started, wherever e_{k+1} is above round-off
    pairs = [(e[k], e[k + 1]) for k in range(1, len(e) - 1) if e[k + 1] > 1e-12]
    assert len(pairs) >= 2, e
    for ek, ek1 in pairs:
        assert ek1 <= ek**2, e


def test_minimize_failure_is_reported_not_silent():
    mesh, basis = _strip(nx=4, ny=2, nz=1)
    f_ext = _end_load(mesh, basis, _uniaxial_force(1.15))
    lam, mu = lame(E_Y, NU)
    _, rep = _solve_strip(basis, lam, mu, f_ext, _strip_supports(mesh, basis), max_iter=1)
    assert not rep.converged
    assert rep.iterations == 1
    assert "max iterations" in rep.message and f"|r| {rep.residual_norms[-1]:.3e}" in rep.message


def test_minimize_on_a_small_algebraic_system():
    # r(x) = x³ - a componentwise; x = a^(1/3); energy x⁴/4 - a x
    a = np.array([8.0, 27.0, 1.0])

    def problem(x):
        return float(np.sum(x**4 / 4 - a * x)), x**3 - a, sp.diags(3 * x**2).tocsr()

    rep = minimize(problem, np.ones(3), atol=1e-13)
    assert rep.converged, rep.message
    np.testing.assert_allclose(rep.x, [2.0, 3.0, 1.0], rtol=1e-13)
    assert len(rep.step_lengths) == rep.iterations == len(rep.increment_norms)
    assert rep.energy == pytest.approx(float(np.sum(rep.x**4 / 4 - a * rep.x)), rel=1e-15)


def test_minimize_reports_no_descent_and_nan():
    def singular(x):  # a zero tangent and a residual that is no gradient of the (constant) energy
        return 0.0, x - 1.0, sp.csr_matrix((2, 2))

    rep = minimize(singular, np.zeros(2), atol=1e-10)
    assert not rep.converged and "no descent step" in rep.message

    def not_finite(x):
        return float("nan"), np.full(2, np.nan), sp.identity(2, format="csr")

    rep = minimize(not_finite, np.zeros(2), atol=1e-10)
    assert not rep.converged and "non-finite" in rep.message


def test_minimize_prescribed_displacement_converges():
    """Prescribed end displacement (no load): the reaction matches the closed-form force."""
    mesh, basis = _strip(nx=6, ny=2, nz=1)
    lam, mu = lame(E_Y, NU)
    right = np.flatnonzero(np.isclose(mesh.p[0], L))
    fixed = np.concatenate([_strip_supports(mesh, basis), basis.nodal_dofs[0, right]])
    values = np.zeros(fixed.size)
    values[-right.size:] = 0.1 * L

    def problem(u):
        return assemble_svk(basis, u, lam, mu)

    reduced, full, free = _on_free_dofs(problem, basis.N, fixed, values)
    u0 = full(np.zeros(free.size))
    rep = minimize(reduced, np.zeros(free.size), atol=1e-10 * np.linalg.norm(problem(u0)[1][free]),
                   linear_solver=OrderedSolver())
    assert rep.converged, rep.message
    reaction = assemble_svk(basis, full(rep.x), lam, mu)[1][basis.nodal_dofs[0, right]].sum()
    assert reaction == pytest.approx(_uniaxial_force(1.1), rel=1e-9)


# ---------------------------------------------------------------------------
# Sparse LU (fem.linear)
# ---------------------------------------------------------------------------

def _strip_tangents(seed: int, count: int = 3):
    """``count`` tangents of one pattern (CSR, the strip's free dofs) and a right-hand side."""
    mesh, basis = _strip(nx=4, ny=2, nz=1)
    lam, mu = lame(E_Y, NU)
    free = np.setdiff1d(np.arange(basis.N), _strip_supports(mesh, basis))
    rng = np.random.default_rng(seed)
    tangents = [assemble_svk(basis, 1e-4 * rng.standard_normal(basis.N), lam, mu)[2][free][:, free].tocsr()
                for _ in range(count)]
    return tangents, rng.standard_normal(free.size)


def _count_analyses(monkeypatch) -> list:
    """A list that grows by one at each SuperLU ordering or QDLDL symbolic analysis (no ordering kept
    from another test)."""
    import fem.linear
    from fem.cache import Recent
    analyses = []
    ordering = fem.linear._ordering
    monkeypatch.setattr(fem.linear, "_ORDERINGS", Recent(4))
    monkeypatch.setattr(fem.linear, "_ordering", lambda A: analyses.append(1) or ordering(A))

    class Counted(fem.linear.qdldl.Solver):
        def __init__(self, *args, **kwargs):
            analyses.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(fem.linear.qdldl, "Solver", Counted)
    return analyses


@pytest.mark.parametrize("kind", [OrderedSolver, LDLSolver])
def test_linear_solvers_reuse_their_analysis_and_match_a_direct_solve(kind, monkeypatch):
    analyses = _count_analyses(monkeypatch)
    tangents, b = _strip_tangents(3)
    solver = kind()
    for K in tangents:   # three tangents of one pattern: the ordering (analysis) of the first is reused
        x = solver.solve(K, b)
        assert np.linalg.norm(K @ x - b) <= 1e-9 * np.linalg.norm(b)
        np.testing.assert_allclose(x, factorise(K).solve(b), rtol=1e-8, atol=1e-12 * np.abs(x).max())
    assert solver.factorisations == 3 and len(analyses) == 1


def test_ldl_solver_gives_the_bits_of_a_fresh_analysis_and_falls_back_where_a_pivot_vanishes(monkeypatch):
    analyses = _count_analyses(monkeypatch)
    tangents, b = _strip_tangents(4)
    solver = LDLSolver()
    for K in tangents:
        solver.solve(K, b)
    assert (solver.factorisations, solver.fallbacks, len(analyses)) == (3, 0, 1)   # one analysis, reused
    assert np.array_equal(solver.solve(tangents[1], b), LDLSolver().solve(tangents[1], b))  # bits of a fresh analysis
    # another pattern (one dof less) on the same solver: analysed anew (the fresh solver above was the second)
    smaller = tangents[0][:-1, :-1].tocsr()
    x = solver.solve(smaller, b[:-1])
    assert len(analyses) == 3 and np.linalg.norm(smaller @ x - b[:-1]) <= 1e-9 * np.linalg.norm(b)
    # an unpivoted LDL^T of an indefinite matrix is kept when accurate (it is the solution) ...
    K = tangents[2].copy()
    K.setdiag(K.diagonal() - 0.5 * np.median(K.diagonal()))
    assert np.min(np.linalg.eigvalsh(K.toarray())) < 0
    x = solver.solve(K, b)
    assert np.linalg.norm(K @ x - b) <= 1e-9 * np.linalg.norm(b) and solver.fallbacks == 0
    # ... and SuperLU answers where a pivot vanishes, in the analysis or in a later factorisation
    def two(a, c):   # [[a, 1], [1, c]] with its diagonal stored
        return sp.csr_matrix((np.array([a, 1.0, 1.0, c]), np.array([0, 1, 0, 1]), np.array([0, 2, 4])), shape=(2, 2))
    small = LDLSolver()
    np.testing.assert_allclose(small.solve(two(2.0, 2.0), np.ones(2)), [1 / 3, 1 / 3], rtol=1e-15)
    np.testing.assert_allclose(small.solve(two(0.0, 0.0), np.ones(2)), [1.0, 1.0], rtol=1e-15)
    assert (small.factorisations, small.fallbacks) == (2, 1)
    np.testing.assert_allclose(small.solve(two(2.0, 2.0), np.ones(2)), [1 / 3, 1 / 3], rtol=1e-15)
    assert small.fallbacks == 1   # the analysis of the pattern survived the failure
    fresh = LDLSolver()
    np.testing.assert_allclose(fresh.solve(two(0.0, 0.0), np.ones(2)), [1.0, 1.0], rtol=1e-15)
    assert fresh.fallbacks == 1
    assert type(linear_solver("superlu")) is OrderedSolver and type(linear_solver()) is LDLSolver


def test_singular_matrices_give_none():
    regular = sp.csr_matrix(np.array([[2.0, 1.0], [1.0, 2.0]]))
    singular = sp.csr_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    assert factorise(singular) is None
    assert OrderedSolver().solve(singular, np.ones(2)) is None
    solver = OrderedSolver()   # the singular matrix with the ordering of a regular one of its pattern
    np.testing.assert_allclose(solver.solve(regular, np.ones(2)), [1 / 3, 1 / 3], rtol=1e-15)
    assert solver.solve(singular, np.ones(2)) is None
    # the LDL^T: SuperLU's None where its analysis meets the zero pivot, or where its answer fails the
    # residual check; after a regular matrix of the pattern (the refactorisation does not report the
    # zero pivot) a consistent singular system gets one of its solutions
    inconsistent = np.array([1.0, 0.0])
    assert LDLSolver().solve(singular, np.ones(2)) is None
    ldl = LDLSolver()
    np.testing.assert_allclose(ldl.solve(regular, np.ones(2)), [1 / 3, 1 / 3], rtol=1e-15)
    assert ldl.solve(singular, inconsistent) is None
    x = ldl.solve(singular, np.ones(2))
    np.testing.assert_allclose(singular @ x, np.ones(2), rtol=1e-15)
