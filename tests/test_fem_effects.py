"""The FE effects the model lacks by default (toe_region, dorsal_adhesion, lateral_band_slack).

Each is switched by config and its null value must reproduce today's model exactly; at a
plausible amplitude it must move the observables that see it the way physics predicts.

Closed forms: with the toe correction D of :mod:`fem.shell`, a strip stretched by lambda
along its fibres (lateral faces free) is in uniaxial stress with S = Y E |E| / (2 e0)
(|E| <= e0) and Y (E - e0 sign(E) / 2) beyond, E = (lambda^2 - 1) / 2, so its axial force is
A0 lambda S. A strip prestrained by p (meshed length (1 + p) times the natural one) is SVK
relative to its natural length: free, it reaches lambda = 1 / (1 + p); stretched by lambda
it pulls A0 Y l (l^2 - 1) / 2 with l = (1 + p) lambda (its natural cross-section is the
meshed one).
"""
from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import Basis, ElementHex1, ElementVector, MeshHex

import cosim
from cosim.core.anatomy import REGIONS, segment_poses
from cosim.core.errors import ConfigError
from fem.forms import lame
from fem.model import build_fe_model, potential, tendon_load_vector
from fem.outputs import slip_strains, state_report
from fem.shell import FibreLaw, ans_energy, assemble_ans, toe_correction
from fem.solve import solve_posture

CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")
L, T, B = 12e-3, 0.8e-3, 2e-3          # strip length, thickness, width [m]
Y, NU = 100e6, 0.3


# ---------------------------------------------------------------------------
# Kernel
# ---------------------------------------------------------------------------

def _strip(nx=4):
    """One-layer strip along x; ``init_tensor(x, y, z)`` maps reference axes (0, 1, 2) to (z, x, y),
    so the thickness (y) is the kernel's zeta and the fibre (x) lies in span(G_1, G_2)."""
    mesh = MeshHex.init_tensor(np.linspace(0, L, nx + 1), np.linspace(0, T, 2), np.linspace(0, B, 3))
    return mesh, Basis(mesh, ElementVector(ElementHex1()), intorder=2)


def _law(nel, direction=(1.0, 0.0, 0.0), toe=0.0, prestrain=0.0):
    d = np.tile(np.asarray(direction, float) / np.linalg.norm(direction), (nel, 1))
    return FibreLaw(direction=d, toe_strain=np.broadcast_to(toe, (nel,)).astype(float),
                    modulus=np.full(nel, Y), prestrain=np.broadcast_to(prestrain, (nel,)).astype(float))


@pytest.fixture(scope="module")
def block():
    """A distorted two-layer block, its basis and a random state of a few % strain."""
    rng = np.random.default_rng(0)
    mesh = MeshHex.init_tensor(np.linspace(0, 3e-3, 4), np.linspace(0, 0.8e-3, 3), np.linspace(0, 2e-3, 3))
    mesh = MeshHex(mesh.p + 0.05e-3 * rng.uniform(-1, 1, mesh.p.shape), mesh.t)
    basis = Basis(mesh, ElementVector(ElementHex1()), intorder=2)
    return basis, 3e-5 * rng.standard_normal(basis.N), rng


def test_null_law_is_bit_identical_to_the_plain_kernel(block):
    basis, u, _ = block
    nel = basis.mesh.nelements
    lam, mu = lame(Y, NU)
    plain = assemble_ans(basis, u, lam, mu)
    for fibre in (None, _law(nel), _law(nel, toe=0.0, prestrain=0.0)):
        e, r, K = assemble_ans(basis, u, lam, mu, fibre=fibre)
        assert e == plain[0]
        assert np.array_equal(r, plain[1])
        assert np.array_equal(K.data, plain[2].data) and np.array_equal(K.indices, plain[2].indices)
        assert ans_energy(basis, u, lam, mu, fibre=fibre) == ans_energy(basis, u, lam, mu)


@pytest.mark.parametrize("field, value, message", [
    ("direction", np.ones((3, 2)), "must be"), ("toe_strain", np.array([0.0, -0.01, 0.0]), "toe strains"),
    ("prestrain", np.array([0.0, -1.0, 0.0]), "prestrains"), ("modulus", np.ones(2), "must be")])
def test_fibre_law_rejects_bad_values(field, value, message):
    good = dict(direction=np.ones((3, 3)), toe_strain=np.zeros(3), modulus=np.ones(3), prestrain=np.zeros(3))
    with pytest.raises(ValueError, match=message):
        FibreLaw(**{**good, field: value})


def test_toe_correction_is_c1_with_zero_slope_at_rest():
    e0 = 0.02
    E = np.array([-3 * e0, -e0, -0.5 * e0, 0.0, 0.5 * e0, e0, 3 * e0])
    D, dD, d2D = toe_correction(E, e0, Y)
    stress = Y * E + dD                                   # uniaxial fibre stress
    np.testing.assert_allclose(stress, [-2.5 * Y * e0, -0.5 * Y * e0, -0.125 * Y * e0, 0.0,
                                        0.125 * Y * e0, 0.5 * Y * e0, 2.5 * Y * e0], rtol=1e-14)
    np.testing.assert_allclose(Y + d2D, [Y, Y, 0.5 * Y, 0.0, 0.5 * Y, Y, Y], rtol=1e-14)  # slope
    h = 1e-7                                              # D' and D'' are derivatives, across e0 too
    for x in (-1.3 * e0, -0.4 * e0, 0.7 * e0, e0, 1.6 * e0):
        Dp, dDp, _ = toe_correction(np.array(x + h), e0, Y)
        Dm, dDm, _ = toe_correction(np.array(x - h), e0, Y)
        assert (Dp - Dm) / (2 * h) == pytest.approx(toe_correction(np.array(x), e0, Y)[1], rel=1e-7)
        assert (dDp - dDm) / (2 * h) == pytest.approx(toe_correction(np.array(x), e0, Y)[2], rel=1e-6, abs=1e-5 * Y)


@pytest.mark.parametrize("toe, prestrain", [(0.02, 0.0), (0.0, -0.03), (0.015, 0.02)],
                         ids=["toe", "prestrain", "both"])
def test_residual_and_tangent_are_derivatives_of_the_energy(block, toe, prestrain):
    """As tests/test_fem_kernel.py for SVK: the tangent against central differences of the
    residual, the residual against central differences of the energy, on an oblique fibre
    and a state whose fibre strains span compression, the toe and beyond it."""
    basis, u, rng = block
    nel = basis.mesh.nelements
    lam, mu = lame(Y, NU)
    fibre = _law(nel, direction=(1.0, 0.4, 0.3), toe=toe, prestrain=np.where(np.arange(nel) % 2, prestrain, 0.0))
    e, r, K = assemble_ans(basis, u, lam, mu, fibre=fibre)
    assert ans_energy(basis, u, lam, mu, fibre=fibre) == pytest.approx(e, rel=1e-12)
    h = 1e-9
    K_fd = np.empty((basis.N, basis.N))
    for j in range(basis.N):
        du = np.zeros(basis.N)
        du[j] = h
        K_fd[:, j] = (assemble_ans(basis, u + du, lam, mu, fibre=fibre)[1]
                      - assemble_ans(basis, u - du, lam, mu, fibre=fibre)[1]) / (2 * h)
    assert np.abs(K.toarray() - K_fd).max() <= 1e-6 * np.abs(K_fd).max()
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    d = rng.standard_normal(basis.N)
    d *= 1e-9 / np.linalg.norm(d)
    dW = (assemble_ans(basis, u + d, lam, mu, fibre=fibre)[0] - assemble_ans(basis, u - d, lam, mu, fibre=fibre)[0]) / 2
    assert dW == pytest.approx(r @ d, rel=1e-6)


def _solve_lateral(basis, mesh, lam, mu, fibre, stretch, fix_x="all"):
    """The strip with its x-displacements prescribed (``stretch - 1``) x at every node
    (``fix_x="all"``) or only u_x = 0 on the face x = 0 (``"left"``, a free strip), the rest free
    but for the rigid motions; Newton from that guess. Returns u and the residual."""
    p = mesh.p
    nd = basis.nodal_dofs
    origin = np.flatnonzero(np.all(np.isclose(p, 0.0), axis=0))[0]
    corner = np.flatnonzero(np.isclose(p[0], 0) & np.isclose(p[1], T) & np.isclose(p[2], 0))[0]
    u = np.zeros(basis.N)
    if fix_x == "all":
        fixed = nd[0]
        u[nd[0]] = (stretch - 1.0) * p[0]
    else:
        fixed = nd[0, np.isclose(p[0], 0.0)]
    fixed = np.concatenate([fixed, [nd[1, origin], nd[2, origin], nd[2, corner]]])
    free = np.setdiff1d(np.arange(basis.N), fixed)
    for _ in range(30):
        _, r, K = assemble_ans(basis, u, lam, mu, fibre=fibre)
        if np.linalg.norm(r[free]) <= 1e-13 * Y * T * B:
            break
        u[free] -= sp.linalg.spsolve(K[free][:, free].tocsc(), r[free])
    else:
        raise AssertionError("strip Newton did not converge")
    return u, r


@pytest.mark.parametrize("strain", [-0.04, -0.01, 0.005, 0.01, 0.02, 0.05])
def test_toe_in_uniaxial_tension_and_compression_matches_closed_form(strain):
    e0 = 0.02
    mesh, basis = _strip()
    lam, mu = lame(Y, NU)
    stretch = np.sqrt(1.0 + 2.0 * strain)                     # Green-Lagrange strain ``strain``
    u, r = _solve_lateral(basis, mesh, lam, mu, _law(mesh.nelements, toe=e0), stretch)
    right = basis.nodal_dofs[0, np.isclose(mesh.p[0], L)]
    x = abs(strain)
    S = Y * strain * x / (2 * e0) if x <= e0 else Y * (strain - 0.5 * e0 * np.sign(strain))
    assert r[right].sum() == pytest.approx(T * B * stretch * S, rel=1e-9)
    # the toe acts on the fibre strain only: the lateral contraction is SVK's, -nu E
    u_y = u[basis.nodal_dofs[1]]
    thinning = u_y[np.isclose(mesh.p[1], T)].mean() - u_y[np.isclose(mesh.p[1], 0.0)].mean()
    assert thinning == pytest.approx(T * (np.sqrt(1 - 2 * NU * strain) - 1), rel=1e-8)


@pytest.mark.parametrize("prestrain", [-0.02, 0.03])
def test_prestrained_free_strip_reaches_the_stretch_of_its_metric(prestrain):
    mesh, basis = _strip()
    lam, mu = lame(Y, NU)
    u, _ = _solve_lateral(basis, mesh, lam, mu, _law(mesh.nelements, prestrain=prestrain), 1.0, fix_x="left")
    right = np.isclose(mesh.p[0], L)
    assert L + u[basis.nodal_dofs[0, right]] == pytest.approx(L / (1 + prestrain), rel=1e-10)
    u_y = u[basis.nodal_dofs[1]]
    assert np.abs(u_y).max() <= 1e-12 * T          # lengths across the fibre are unchanged


def test_prestrain_shifts_the_force_length_relation():
    mesh, basis = _strip()
    lam, mu = lame(Y, NU)
    right = basis.nodal_dofs[0, np.isclose(mesh.p[0], L)]
    for p in (0.0, -0.02, 0.03):
        for stretch in (0.99, 1.0, 1.02, 1.06):
            _, r = _solve_lateral(basis, mesh, lam, mu, None if p == 0 else _law(mesh.nelements, prestrain=p), stretch)
            s = (1 + p) * stretch
            assert r[right].sum() == pytest.approx(T * B * Y * s * (s * s - 1) / 2, rel=1e-9), (p, stretch)


# ---------------------------------------------------------------------------
# Config
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("override, path, message", [
    ("fem.regions.lateral_bands.toe_strain=-0.01", "fem.regions.lateral_bands.toe_strain", "at least 0"),
    ("fem.regions.central_slip.toe_strain=0.5", "fem.regions.central_slip.toe_strain", "at most 0.2"),
    ("fem.regions.lateral_bands.prestrain_percent=-25", "fem.regions.lateral_bands.prestrain_percent",
     "at least -20"),
    ("fem.springs.dorsal_adhesion.stiffness_N_per_mm=0", "fem.springs.dorsal_adhesion.stiffness_N_per_mm",
     "greater than 0"),
    ("fem.springs.dorsal_adhesion.anchor=bonded", "fem.springs.dorsal_adhesion.anchor", "unknown choice"),
])
def test_effect_keys_are_validated_at_load(override, path, message):
    with pytest.raises(ConfigError) as err:
        cosim.load_config(os.path.join(CONFIGS, "validate_strain.yaml"), [override])
    assert any(p.path == path and message in p.problem for p in err.value.problems), err.value


def test_effect_defaults_are_the_null():
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_strain.yaml"),
                            ["fem.springs.dorsal_adhesion.enabled=true"])
    for name in REGIONS:
        assert cfg.fem.regions[name].toe_strain == 0.0 and cfg.fem.regions[name].prestrain == 0.0
    scar = cfg.fem.springs["dorsal_adhesion"]
    assert scar.stiffness == pytest.approx(20e3) and scar.anchor == "node"
    listed = cosim.load_config(os.path.join(CONFIGS, "validate_strain.yaml"), ["fem.springs.dorsal_adhesion.slack_mm=0"])
    assert listed.fem.springs["dorsal_adhesion"].enabled is False


# ---------------------------------------------------------------------------
# The apparatus: null = today, and the directions at a plausible amplitude
# ---------------------------------------------------------------------------

SIZE = "fem.mesh.size_mm=3.0"
STRAIGHT = {"mcp": 0.0, "pip": 0.0, "dip": 0.0}   # posture 1 of Table 2 of Jadelis et al. 2023
EDC = {"EDC": 11.8}
NULL_KEYS = ([f"fem.regions.{r}.toe_strain=0" for r in REGIONS] + [f"fem.regions.{r}.prestrain_percent=0" for r in REGIONS]
             + ["fem.springs.dorsal_adhesion.enabled=false", "fem.springs.dorsal_adhesion.stiffness_N_per_mm=20"])
EFFECTS = {"toe_region": [f"fem.regions.{r}.toe_strain=0.02" for r in REGIONS],
           "dorsal_adhesion": ["fem.springs.dorsal_adhesion.enabled=true"],
           "lateral_band_slack": ["fem.regions.lateral_bands.prestrain_percent=-2"]}


def _model(overrides=()):
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_strain.yaml"), [SIZE, *overrides])
    return build_fe_model(cfg.anatomy, cfg.fem)


def _observed(model, sol) -> dict:
    """Slip strains [-], the EDC's joint moments [N m] and the slip insertions' pulls on their
    bones along them [N], each loaded minus unloaded (the load's share, as Eq. 1 takes it)."""
    assert sol.converged, sol.message
    loaded = state_report(model, sol.u_loaded, sol.posture)
    unloaded = state_report(model, sol.u_unloaded, sol.posture)
    poses = segment_poses(model.anatomy, sol.posture)
    out = dict(slip_strains(model, sol))
    for j in ("mcp", "pip", "dip"):
        out[j] = loaded["joint_moments_Nm"][j] - unloaded["joint_moments_Nm"][j]
    for key, group, bone in (("CS_force", "central_slip_insertion", "middle"),
                             ("TS_force", "terminal_slip_insertion", "distal")):
        proximal = -poses[bone][0][:, 0]
        out[key] = float(np.dot(np.subtract(loaded["spring_groups"][group]["resultant_N"],
                                            unloaded["spring_groups"][group]["resultant_N"]), proximal))
    return out


@pytest.fixture(scope="module")
def today():
    model = _model()
    return model, solve_posture(model, STRAIGHT, EDC)


def test_effect_keys_at_null_reproduce_today_bit_for_bit(today):
    model, sol = today
    null = _model(NULL_KEYS)
    assert model.fibre is None and null.fibre is None
    assert null.springs.groups == model.springs.groups
    for name in ("node", "anchor", "rest_length", "stiffness"):
        assert np.array_equal(getattr(null.springs, name), getattr(model.springs, name)), name
    rng = np.random.default_rng(1)
    u = 1e-5 * rng.standard_normal(model.ndofs)
    posture = {"mcp": 0.3, "pip": 0.5, "dip": 0.2}
    a, b = (potential(m, u, posture, tendon_load_vector(m, EDC)) for m in (model, null))
    assert a.energy == b.energy and np.array_equal(a.residual, b.residual) and np.array_equal(a.tangent.data, b.tangent.data)
    sol_null = solve_posture(null, STRAIGHT, EDC)
    assert sol_null.newton_iterations == sol.newton_iterations
    assert np.array_equal(sol_null.u_loaded, sol.u_loaded) and np.array_equal(sol_null.u_unloaded, sol.u_unloaded)
    assert _observed(null, sol_null) == _observed(model, sol)


@pytest.fixture(scope="module")
def effect(request, today):
    model = _model(EFFECTS[request.param])
    return _observed(*today), _observed(model, solve_posture(model, STRAIGHT, EDC))


@pytest.mark.parametrize("effect", ["toe_region"], indirect=True)
def test_toe_region_raises_the_slip_strains(effect):
    """At the same load a toe makes the bands compliant at small strain: the stress rises from
    zero slope, so the 11.8 N EDC pull (about 1.5 % central-slip strain in SVK, inside a 2 %
    toe) stretches both slips further."""
    base, toe = effect
    assert toe["CS"] > base["CS"] + 0.002 and toe["TS"] > base["TS"] + 0.002


@pytest.mark.parametrize("effect", ["dorsal_adhesion"], indirect=True)
def test_dorsal_adhesion_unloads_the_central_slip(effect):
    """The scar holds the central band on the proximal phalanx, so part of the EDC pull ends on
    that bone instead of passing on to the central slip: the central slip's strain and force
    fall, and with them the EDC's PIP extension moment (extension negative)."""
    base, scar = effect
    assert scar["CS"] < base["CS"] - 0.002
    assert 0 < scar["CS_force"] < base["CS_force"]
    assert base["pip"] < scar["pip"] < 0


@pytest.mark.parametrize("effect", ["lateral_band_slack"], indirect=True)
def test_slack_lateral_bands_unload_the_terminal_slip(effect):
    """Lateral bands 2 % longer than their course must take up their slack before they pull,
    so less of the EDC pull reaches the terminal slip: its strain and force fall, and the EDC's
    DIP extension moment with them (extension negative)."""
    base, slack = effect
    assert slack["TS"] < base["TS"] - 0.001
    assert slack["TS_force"] < base["TS_force"]
    assert base["dip"] < slack["dip"] < 0
