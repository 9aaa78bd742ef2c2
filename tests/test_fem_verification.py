"""Verification of the FE extensor-apparatus model against closed forms and independent computations.

What is checked (measured errors are printed; run ``pytest -s`` to see them):

1. A band wrapped over a rigid cylinder (frictionless belt, no capstan loss): a straight
   strip of SVK hexahedra, a single penalty ``Capsule`` from :mod:`fem.contact` and dead
   end loads ``T`` tangent to the cylinder at the wrap angle ``theta``, solved with
   :func:`fem.newton.minimize` on the total potential assembled here (``assemble_svk`` +
   ``contact_terms`` + supports), its steps retracted onto the cylinder
   (:meth:`_Band.retract`; at most 20 iterations from the kinematic guess). Closed forms:
   the normal line load on the cylinder is ``T / R`` per unit length of its surface (``T``
   per radian, whatever the radius), its resultant ``2 T sin(theta / 2)``, frictionless
   contact forces have no moment about the axis, and the end load has the lever arm
   ``r = R + t / 2`` about the axis. ``r`` is the *mid-surface* radius because a dead load
   spread uniformly over the end face has its resultant at the face centroid
   (mid-thickness) and the straight free part of the band lies with its inner face tangent
   to the cylinder. Corrections, all < 0.5 % here: contact penetration (~1e-9 m), Poisson
   thinning under the ~5 % stretch, and the offset ``M / T`` of the load line by the
   band's bending moment ``M ~ E I / R`` in the wrap.
   The bending stiffness also makes the band lift off an angle ``sqrt(E I / T) / R`` before
   each tangent point (checked too), so the line load is compared in the central half.
   Anchored at one end by bonded ``fem.springs`` springs instead: the anchor carries ``T``
   (no friction, so no capstan reduction) and the anchor + contact forces exert ``T r``
   about the axis.
2. Force (and moment) balance of the apparatus at convergence on a coarse mesh: the spring
   forces on the bones, the contact forces on the bones and the tendon-guide reactions sum
   to the applied tendon load. The SVK internal forces sum to zero (partition of unity) and
   have no net moment (objectivity), so the balance holds up to the free residual.
3. Joint moments (:func:`fem.model.joint_moments`, from spring and contact forces on the
   distal bones) against ``-dPi/dq_j``: the partial derivative at fixed ``u`` (an exact
   identity at any ``u``) and the total derivative of the equilibrium potential
   ``Pi*(q) = min_u Pi(u; q)`` with a re-solve at ``q +- h`` (equal to it at equilibrium).
4. Tension-only springs carry nothing in compression in the apparatus, and a rigid rotation
   of the whole apparatus mesh is strain- and stress-free.
5. (slow) Mesh refinement of the slip strains of Eq. 1 at posture 3 of Table 2 (mesh 1.5, 1.0,
   0.75 and 0.6 mm): under 2 % change between successive levels from 1.0 mm on. What made them
   converge: assumed natural transverse shear strains (:mod:`fem.shell`, no shear locking),
   spring and contact stiffness per unit area (:mod:`fem.springs`, ``fem.contact.penalty_per_mm2``),
   a fixed-width sagittal band anchor strip and the Eq. 1 points on the mid-surface
   (:func:`fem.outputs.slip_strains`).
"""
from __future__ import annotations

import os
import time

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import Basis, ElementHex1, ElementVector, FacetBasis, MeshHex

from cosim.core.anatomy import SEGMENTS, segment_poses
from fem.contact import Capsule, axis_offset, contact_terms
from fem.forms import assemble_svk, dead_traction, element_green_lagrange, lame
from fem.newton import minimize
from fem.springs import SpringSet, spring_terms

CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")
VALIDATE = os.path.join(CONFIGS, "validate_strain.yaml")


def _report(label, **values):
    """Print the measured quantities of a check (visible with ``pytest -s``)."""
    print(f"\n[{label}] " + ", ".join(f"{k} = {v:.3e}" if isinstance(v, float) else f"{k} = {v}"
                                      for k, v in values.items()))


# ---------------------------------------------------------------------------
# 1. Band wrapped over a rigid cylinder
# ---------------------------------------------------------------------------

R_CYL = 4.0e-3      # cylinder radius [m]
T_BAND = 0.2e-3     # band thickness [m]: t / 2R = 2.5 %, so r = R and r = R + t/2 are told apart
W_BAND = 2.0e-3     # band width [m]
E_BAND, NU_BAND = 100e6, 0.3
TENSION = 2.0       # N: about 5 % membrane strain, T / (E w t)
K_CONTACT = 1e7     # N/m per node (penetrations ~1e-9 m)
L_CAP = 0.1         # capsule length [m]: its ends are 50 mm from the band
PEN0 = 1e-8         # initial-guess penetration [m]: keeps contact active in the first Newton step
#: the capsule runs along world y (its bone-frame x), through the origin: columns e_y, e_z, e_x
R_FRAME = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
AXIS = np.array([0.0, 1.0, 0.0])
BONE = "proximal"   # any segment name of cosim.core.anatomy.SEGMENTS: spring_terms looks poses up by it
POSES = {BONE: (R_FRAME, np.array([0.0, -L_CAP / 2, 0.0]))}
CAPSULES = (Capsule(BONE, L_CAP, R_CYL),)
RHO_MID = R_CYL + T_BAND / 2


def _wrap(X, theta):
    """Kinematic initial guess: the strip (x = arc length of the mid-surface, x = 0 at the top)
    laid inextensibly over the cylinder within +-theta/2, straight along the tangents beyond."""
    s, y, z = X
    h = z - RHO_MID
    phi = np.clip(s / RHO_MID, -theta / 2, theta / 2)
    rest = s - RHO_MID * phi
    rad = RHO_MID + h - PEN0
    return np.array([rad * np.sin(phi) + rest * np.cos(phi), y, rad * np.cos(phi) - rest * np.sin(phi)])


class _Band:
    """Straight strip over [s0, s1] x [-w/2, w/2] x [R, R + t] (reference), dead end loads."""

    def __init__(self, s0, s1, dx=0.2e-3, ny=4):
        nx = 2 * int(round((s1 - s0) / dx / 2))
        self.mesh = MeshHex.init_tensor(np.linspace(s0, s1, nx + 1), np.linspace(-W_BAND / 2, W_BAND / 2, ny + 1),
                                        np.array([R_CYL, R_CYL + T_BAND]))
        self.basis = Basis(self.mesh, ElementVector(ElementHex1()), intorder=2)
        self.X = self.mesh.p
        self.dofs = np.asarray(self.basis.nodal_dofs).T
        self.inner = np.flatnonzero(np.isclose(self.X[2], R_CYL))
        self.lam, self.mu = lame(E_BAND, NU_BAND)
        self.extra = []   # callables x -> (energy, nodes, force on nodes (M, 3), hessian blocks)

    def contact(self, x):
        return contact_terms(x[self.inner], POSES, CAPSULES, K_CONTACT)

    def end_load(self, s_end, direction, force):
        """Consistent nodal dead load of total ``force`` * ``direction`` on the end face at ``s_end``."""
        facets = self.mesh.facets_satisfying(lambda x: np.isclose(x[0], s_end))
        fb = FacetBasis(self.mesh, self.basis.elem, facets=facets, intorder=2)
        return dead_traction(force * np.asarray(direction) / (W_BAND * T_BAND)).assemble(fb)

    def _blocks(self, nodes, blocks):
        d = self.dofs[nodes]
        return sp.csr_matrix((np.ascontiguousarray(blocks).ravel(),
                              (np.repeat(d, 3, axis=1).ravel(), np.tile(d, (1, 3)).ravel())),
                             shape=(self.basis.N, self.basis.N))

    def positions(self, u):
        return self.X.T + u[self.dofs]

    def solve(self, load, theta, atol=1e-10 * TENSION):
        def energy_residual_tangent(u):
            energy, r, K = assemble_svk(self.basis, u, self.lam, self.mu)
            x = self.positions(u)
            ct = self.contact(x)
            np.add.at(r, self.dofs[self.inner], -ct.force)
            K = K + self._blocks(self.inner, ct.hessian)
            energy += ct.energy
            for term in self.extra:
                e, nodes, f, H = term(x)
                np.add.at(r, self.dofs[nodes], -f)
                K = K + self._blocks(nodes, H)
                energy += e
            return energy - float(load @ u), r - load, K.tocsr()

        u0 = np.zeros(self.basis.N)
        u0[self.dofs] = (_wrap(self.X, theta) - self.X).T
        return minimize(energy_residual_tangent, u0, atol=atol, max_iter=150, retract=self.retract)

    def retract(self, u, du):
        """``u + du`` with the inner nodes near the cylinder (and the outer node of each one's
        column) moved along its normal to the gap the linearised step predicts
        (:func:`fem.solve._retraction` does the same on the apparatus)."""
        if not hasattr(self, "_partner"):
            outer = np.flatnonzero(np.isclose(self.X[2], R_CYL + T_BAND))
            key = {(round(self.X[0, i], 12), round(self.X[1, i], 12)): i for i in outer}
            self._partner = np.array([key[(round(self.X[0, i], 12), round(self.X[1, i], 12))] for i in self.inner])
        cap, pose = CAPSULES[0], POSES[BONE]
        x0, x1 = self.positions(u)[self.inner], self.positions(u + du)[self.inner]
        (_, rel0, d0), (_, rel1, d1) = axis_offset(x0, pose, cap), axis_offset(x1, pose, cap)
        g0 = cap.radius - d0
        n0, n1 = (rel0 / d0[:, None]) @ pose[0].T, (rel1 / d1[:, None]) @ pose[0].T
        g_lin = g0 - np.einsum("ij,ij->i", n0, x1 - x0)
        shift = ((cap.radius - d1 - g_lin) * (g0 > -T_BAND))[:, None] * n1
        out = u + du
        for nodes in (self.inner, self._partner):
            out[self.dofs[nodes]] += shift
        return out


def _line_load_per_length(band, x, f_node):
    """Contact line load on the cylinder [N/m] per node column: column force / (radius * angle)."""
    cols = np.unique(band.X[0, band.inner])
    phi = np.arctan2(x[band.inner, 0], x[band.inner, 2])
    rad = np.hypot(x[band.inner, 0], x[band.inner, 2])
    f_col, phi_col, rad_col = [], [], []
    for c in cols:
        sel = np.isclose(band.X[0, band.inner], c)
        f_col.append(np.linalg.norm(f_node[sel].sum(axis=0)))
        phi_col.append(phi[sel].mean())
        rad_col.append(rad[sel].mean())
    f_col, phi_col, rad_col = map(np.array, (f_col, phi_col, rad_col))
    order = np.argsort(phi_col)
    f_col, phi_col, rad_col = f_col[order], phi_col[order], rad_col[order]
    dphi = np.gradient(phi_col)   # tributary angle of an interior column (uniform spacing)
    return f_col / (rad_col * dphi), phi_col, f_col


@pytest.mark.parametrize("theta_deg", [60.0, 120.0, 150.0])
def test_band_over_cylinder_frictionless_belt(theta_deg):
    """Both ends pulled with T tangent to the cylinder: line load T/R, resultant 2T sin(theta/2),
    no contact moment about the axis, each end load's moment T (R + t/2), the two cancelling."""
    t0 = time.perf_counter()
    theta = np.radians(theta_deg)
    free = 3e-3                                   # straight free length beyond each tangent point
    half = RHO_MID * theta / 2 + free
    band = _Band(-half, half)
    dirs = {+1: np.array([np.cos(theta / 2), 0.0, -np.sin(theta / 2)]),
            -1: np.array([-np.cos(theta / 2), 0.0, -np.sin(theta / 2)])}
    loads = {s: band.end_load(s * half, dirs[s], TENSION) for s in (+1, -1)}
    load = loads[+1] + loads[-1]

    # Tiny tangential (x, y) supports of the top column remove the belt's sliding mode and its
    # axial translation; by symmetry they should carry nothing.
    top = np.flatnonzero(np.isclose(band.X[0], 0.0) & np.isclose(band.X[2], R_CYL))
    x_top = _wrap(band.X[:, top], theta).T
    k_sup = 1e-3 * TENSION / R_CYL / len(top)     # 0.5 N/m in total: 1e-3 T per radius of slide
    P_t = np.diag([1.0, 1.0, 0.0])

    def supports(x):
        d = (x[top] - x_top) @ P_t
        return 0.5 * k_sup * float(np.sum(d * d)), top, -k_sup * d, np.broadcast_to(k_sup * P_t, (len(top), 3, 3))

    band.extra.append(supports)
    rep = band.solve(load, theta)
    assert rep.converged, rep.message
    # from the kinematic guess, with the steps retracted onto the cylinder (41 iterations at
    # 150 deg without: straight sliding steps overshoot into the penalty)
    assert rep.iterations <= 20, rep.iterations
    x = band.positions(rep.x)
    ct = band.contact(x)
    f_bone = ct.bone_force[BONE]
    F_support = supports(x)[2].sum(axis=0)

    # resultant of the contact forces on the cylinder: 2 T sin(theta/2), along -z (into the cylinder)
    F_c = f_bone.sum(axis=0)
    expected = 2 * TENSION * np.sin(theta / 2)
    err_resultant = abs(np.linalg.norm(F_c) / expected - 1)
    err_direction = np.linalg.norm(F_c / np.linalg.norm(F_c) - [0.0, 0.0, -1.0])

    # line load in the central half of the wrap (away from the bending boundary layers at the
    # tangent points): T / R per unit length of the cylinder surface
    q, phi_col, f_col = _line_load_per_length(band, x, f_bone)
    central = np.abs(phi_col) < theta / 4
    err_line = float(np.max(np.abs(q[central] * R_CYL / TENSION - 1)))
    on = f_col > 0
    extent = float(phi_col[on].max() - phi_col[on].min())
    dphi = float(np.median(np.diff(phi_col)))
    boundary_layer = np.sqrt(E_BAND * W_BAND * T_BAND**3 / 12 / TENSION)
    extent_bending = theta - 2 * boundary_layer / R_CYL

    # moments about the cylinder axis
    M_contact = float(np.sum(np.cross(x[band.inner], f_bone) @ AXIS))
    M_end = {s: float(np.sum(np.cross(x, loads[s][band.dofs]) @ AXIS)) for s in (+1, -1)}
    lever = abs(M_end[+1]) / TENSION
    err_lever = abs(lever / RHO_MID - 1)
    err_lever_R = abs(lever / R_CYL - 1)
    M_net = M_end[+1] + M_end[-1]

    _report(f"band theta={theta_deg:g} deg", iterations=rep.iterations, runtime_s=time.perf_counter() - t0,
            resultant_rel_err=err_resultant, resultant_dir_err=float(err_direction),
            line_load_central_max_rel_err=err_line, contact_extent_deg=float(np.degrees(extent)),
            extent_closed_form_deg=float(np.degrees(extent_bending)), node_spacing_deg=float(np.degrees(dphi)),
            contact_moment_over_TR=abs(M_contact) / (TENSION * R_CYL),
            lever_over_R_plus_t2=lever / RHO_MID, lever_over_R=lever / R_CYL,
            net_load_moment_over_TR=abs(M_net) / (TENSION * R_CYL),
            support_force_over_T=float(np.linalg.norm(F_support)) / TENSION,
            max_penetration_m=ct.max_penetration)
    assert err_resultant <= 0.02, err_resultant
    assert err_direction <= 1e-6, err_direction
    assert central.sum() >= 5
    assert err_line <= 0.02, err_line
    # contact over the wrap angle less the bending boundary layers: the band lifts off an angle
    # l/R = sqrt(EI/T)/R before each tangent point (beam under tension: curvature 1/R decays as
    # exp(-s/l) in the free part and turns the band by l/R), to within the node spacing
    assert abs(extent - extent_bending) <= 2.0 * dphi, (np.degrees(extent), np.degrees(extent_bending))
    assert abs(M_contact) <= 1e-9 * TENSION * R_CYL, M_contact   # frictionless: normals through the axis
    assert err_lever <= 0.02, err_lever                            # r = R + t/2 (mid-surface) ...
    assert err_lever < err_lever_R                                 # ... and clearly not R
    assert abs(M_net) <= 1e-8 * TENSION * R_CYL, M_net            # the two end loads balance
    assert np.linalg.norm(F_support) <= 1e-6 * TENSION, F_support
    assert ct.max_penetration <= 1e-4 * T_BAND   # penalty error on the radius: ~1e-6 R


def test_band_anchored_to_cylinder_carries_T_r():
    """One end bonded to the cylinder by fem.springs springs, the other pulled with T tangentially:
    frictionless, so the anchor carries T (no capstan loss) and the anchor + contact forces exert
    T (R + t/2) about the axis, equal to the load's moment."""
    t0 = time.perf_counter()
    theta = np.radians(90.0)
    s0, s1 = -RHO_MID * theta / 2, RHO_MID * theta / 2 + 3e-3   # the band starts on the cylinder
    band = _Band(s0, s1)
    direction = np.array([np.cos(theta / 2), 0.0, -np.sin(theta / 2)])
    load = band.end_load(s1, direction, TENSION)

    anc = np.flatnonzero(np.isclose(band.X[0], s0))
    R, p = POSES[BONE]
    springs = SpringSet(groups=("anchor",), group=np.zeros(len(anc), int), node=anc,
                        bone=np.full(len(anc), SEGMENTS.index(BONE)),
                        anchor=(_wrap(band.X[:, anc], theta).T - p) @ R,   # bone frame
                        rest_length=np.zeros(len(anc)), stiffness=np.full(len(anc), 1e5 / len(anc)))

    def anchor_springs(x):
        st = spring_terms(x[anc], POSES, springs)
        return st.energy, anc, st.force, st.hessian

    band.extra.append(anchor_springs)
    rep = band.solve(load, theta)
    assert rep.converged, rep.message
    x = band.positions(rep.x)
    ct = band.contact(x)
    st = spring_terms(x[anc], POSES, springs)
    F_anchor = (-st.force).sum(axis=0)                       # force of the band on the bone at the anchors
    F_contact = ct.bone_force[BONE].sum(axis=0)
    M_anchor = float(np.sum(np.cross(st.anchor_world, -st.force) @ AXIS))
    M_contact = float(np.sum(np.cross(x[band.inner], ct.bone_force[BONE]) @ AXIS))
    M_load = float(np.sum(np.cross(x, load[band.dofs]) @ AXIS))
    tangent_at_anchor = np.array([np.cos(theta / 2), 0.0, np.sin(theta / 2)])  # towards the wrap
    err_anchor = abs(np.linalg.norm(F_anchor) / TENSION - 1)
    err_anchor_dir = float(np.linalg.norm(F_anchor / np.linalg.norm(F_anchor) - tangent_at_anchor))
    err_moment = abs((M_anchor + M_contact) / (TENSION * RHO_MID) - 1)
    err_balance = abs(M_anchor + M_contact - M_load) / abs(M_load)
    err_contact = abs(np.linalg.norm(F_contact) / (2 * TENSION * np.sin(theta / 2)) - 1)
    _report("band anchored, theta=90 deg", iterations=rep.iterations, runtime_s=time.perf_counter() - t0,
            anchor_force_rel_err=err_anchor, anchor_dir_err=err_anchor_dir,
            moment_anchor_plus_contact_over_T_r=(M_anchor + M_contact) / (TENSION * RHO_MID),
            moment_rel_err=err_moment, moment_over_TR=(M_anchor + M_contact) / (TENSION * R_CYL),
            moment_balance_rel_err=err_balance, contact_resultant_rel_err=err_contact,
            contact_moment_over_TR=abs(M_contact) / (TENSION * R_CYL))
    assert np.all(st.tension >= 0)
    assert err_anchor <= 0.02, err_anchor
    assert err_anchor_dir <= 0.02, err_anchor_dir
    assert err_moment <= 0.02, err_moment
    assert abs((M_anchor + M_contact) / (TENSION * R_CYL) - 1) > err_moment   # r = R + t/2, not R
    assert err_balance <= 1e-8, err_balance
    assert abs(M_contact) <= 1e-9 * TENSION * R_CYL, M_contact
    assert err_contact <= 0.02, err_contact


# ---------------------------------------------------------------------------
# The apparatus on a coarse mesh, one mild posture
# ---------------------------------------------------------------------------

COARSE_MM = 2.5                      # 1008 nodes; 4.0, 3.0, 2.5 and 2.0 mm all build and solve
MILD = {"mcp": 0.0, "pip": np.radians(20.0), "dip": np.radians(10.0)}
EDC_N = 5.0


def _build(size_mm):
    import cosim
    from fem.model import build_fe_model
    cfg = cosim.load_config(VALIDATE, overrides=[f"fem.mesh.size_mm={size_mm}"])
    return build_fe_model(cfg.anatomy, cfg.fem)


@pytest.fixture(scope="module")
def coarse():
    """Model at 2.5 mm, solved at MCP 0 / PIP 20 / DIP 10 deg under EDC 5 N."""
    from fem.model import potential, tendon_load_vector
    from fem.solve import solve_posture
    t0 = time.perf_counter()
    model = _build(COARSE_MM)
    forces = {"EDC": EDC_N}
    sol = solve_posture(model, MILD, forces)
    assert sol.converged, sol.message
    load = tendon_load_vector(model, forces)
    pot = potential(model, sol.u_loaded, MILD, load)
    _report("coarse model", nodes=len(model.mesh.points), hexes=len(model.mesh.hexes),
            newton_iterations=sol.newton_iterations, build_and_solve_s=time.perf_counter() - t0)
    return model, sol, load, pot


def _guide_reactions(model, u):
    """Per tendon: end nodes and the guide force on the metacarpal (the sheath) at each of them,
    from the config (total stiffness shared by the end nodes, acting across the line of action)."""
    out = {}
    for name, nodes in model.tendon_nodes.items():
        tcfg = model.config.tendons[name]
        d = np.array(tcfg.line_of_action)
        P = np.eye(3) - np.outer(d, d)
        out[name] = (nodes, (tcfg.guide_stiffness / len(nodes)) * (u[model.dofs[nodes]] @ P))
    return out


def test_apparatus_force_and_moment_balance_at_convergence(coarse):
    from fem.model import node_positions
    model, sol, load, pot = coarse
    u = sol.u_loaded
    x = node_positions(model, u)
    atol = model.config.solver.tolerance * max(float(np.linalg.norm(load)), 1.0)
    r_norm = float(np.linalg.norm(pot.residual))

    f_springs = -pot.springs.force                              # on the bones, at the anchors
    f_contact = sum(pot.contact.bone_force.values())            # on the bones, at the contact nodes
    guides = _guide_reactions(model, u)
    F_applied = load[model.dofs].sum(axis=0)
    F_reactions = (f_springs.sum(axis=0) + f_contact.sum(axis=0)
                   + sum(f.sum(axis=0) for _, f in guides.values()))
    err_F = float(np.linalg.norm(F_reactions - F_applied) / np.linalg.norm(F_applied))
    # exact bookkeeping: the imbalance equals the sum of the nodal residuals (internal forces cancel)
    r_sum = pot.residual[model.dofs].sum(axis=0)
    err_bookkeeping = float(np.linalg.norm(F_reactions - F_applied - r_sum) / np.linalg.norm(F_applied))

    # moments about the MCP centre (world origin is the metacarpal base; any point will do)
    c = np.array([model.anatomy.metacarpal.length, 0.0, 0.0])
    M_applied = np.cross(x - c, load[model.dofs]).sum(axis=0)
    M_reactions = (np.cross(pot.springs.anchor_world - c, f_springs).sum(axis=0)
                   + np.cross(x[model.contact_nodes] - c, f_contact).sum(axis=0)
                   + sum(np.cross(x[n] - c, f).sum(axis=0) for n, f in guides.values()))
    err_M = float(np.linalg.norm(M_reactions - M_applied) / np.linalg.norm(M_applied))
    _report("apparatus balance", residual_N=r_norm, solver_atol_N=atol, force_rel_err=err_F,
            bookkeeping_rel_err=err_bookkeeping, moment_rel_err=err_M,
            applied=F_applied.round(6).tolist(), springs=f_springs.sum(axis=0).round(4).tolist(),
            contact=f_contact.sum(axis=0).round(4).tolist(),
            guides=sum(f.sum(axis=0) for _, f in guides.values()).round(4).tolist())
    assert r_norm <= atol, (r_norm, atol)          # all dofs are free: the whole residual
    assert err_F <= 1e-6, err_F
    assert err_bookkeeping <= 1e-10, err_bookkeeping  # round-off level
    assert err_M <= 1e-6, err_M
    # both reaction kinds take part (the check is not carried by one term alone)
    assert np.linalg.norm(f_contact.sum(axis=0)) > 0.05 * EDC_N
    assert np.linalg.norm(f_springs.sum(axis=0)) > 0.05 * EDC_N


def test_joint_moments_equal_partial_derivative_of_potential_at_fixed_u(coarse):
    from fem.model import bone_terms, joint_moments, potential
    model, sol, load, pot = coarse
    u = sol.u_loaded
    moments = joint_moments(model, pot, u, MILD)
    # the springs' and contact's terms alone (what the state reports use) give the same moments
    assert joint_moments(model, bone_terms(model, u, MILD), u, MILD) == moments
    # h: at fixed u the penalty contact makes Pi very curved in q (k ~ 5e7 N/m times lever arms
    # ~1 cm, with nodes entering and leaving contact): in the unloaded state the MCP central
    # difference is off by 54 % at h = 1e-4, 5 % at 1e-5, 0.4 % at 1e-6 and 5e-8 at 1e-7 rad.
    # Round-off at 1e-7: ~eps |Pi| / h ~ 1e-11 N m.
    h = 1e-7  # rad
    errs = {}
    for j in model.joints:
        e_plus = potential(model, u, {**MILD, j: MILD[j] + h}, load).energy
        e_minus = potential(model, u, {**MILD, j: MILD[j] - h}, load).energy
        fd = -(e_plus - e_minus) / (2 * h)
        errs[j] = abs(fd / moments[j] - 1)
    # the identity holds at any u, not only at equilibrium: also at the unloaded state
    pot0 = potential(model, sol.u_unloaded, MILD, 0 * load)
    m0 = joint_moments(model, pot0, sol.u_unloaded, MILD)
    errs0 = {}
    for j in model.joints:
        e_plus = potential(model, sol.u_unloaded, {**MILD, j: MILD[j] + h}, 0 * load).energy
        e_minus = potential(model, sol.u_unloaded, {**MILD, j: MILD[j] - h}, 0 * load).energy
        errs0[j] = abs(-(e_plus - e_minus) / (2 * h) / m0[j] - 1)
    _report("dPi/dq at fixed u", **{f"M_{j}_Nm": moments[j] for j in model.joints},
            **{f"rel_err_{j}": errs[j] for j in model.joints},
            **{f"M0_{j}_Nm": m0[j] for j in model.joints},
            **{f"rel_err_unloaded_{j}": errs0[j] for j in model.joints})
    assert set(model.joints) == {"mcp", "pip", "dip"}
    for j in model.joints:
        assert errs[j] <= 0.01, (j, errs[j])
        assert errs0[j] <= 0.01, (j, errs0[j])
    # sign convention (flexion positive): the EDC load adds an extension (negative) moment at
    # every joint to the passive moment of the unloaded apparatus in the same posture
    for j in model.joints:
        assert moments[j] - m0[j] < 0, (j, moments[j], m0[j])


@pytest.mark.parametrize("joint", ["mcp", "pip", "dip"])
def test_joint_moment_equals_total_derivative_with_resolve(coarse, joint):
    """-dPi*/dq_j with Pi*(q) = min_u Pi(u; q), re-solved from the equilibrium at q +- h."""
    from fem.model import joint_moments, potential
    model, sol, load, pot = coarse
    u = sol.u_loaded
    moment = joint_moments(model, pot, u, MILD)[joint]
    h = 1e-3  # rad: truncation ~h^2, re-solves of a few Newton steps
    energies, iterations = [], []
    t0 = time.perf_counter()
    for sign in (+1, -1):
        q = {**MILD, joint: MILD[joint] + sign * h}

        def ert(v, q=q):
            p = potential(model, v, q, load)
            return p.energy, p.residual, p.tangent

        # atol 1e-7 N (the solver's own is 1.6e-6 N here): the energy error ~|r|^2/k is < 1e-12 J
        # against M h ~ 4e-5 J. Much tighter can stall: minimize's Armijo test on the energy
        # cannot see decreases below eps |Pi| ~ 2e-18 J (|r| 3e-10 N stalled with atol 1e-10).
        rep = minimize(ert, u, atol=1e-7, max_iter=50)
        assert rep.converged, rep.message
        energies.append(rep.energy)
        iterations.append(rep.iterations)
    fd = -(energies[0] - energies[1]) / (2 * h)
    err = abs(fd / moment - 1)
    _report(f"dPi*/dq {joint} with re-solve", M_Nm=moment, fd_Nm=fd, rel_err=err, iterations=iterations,
            runtime_s=time.perf_counter() - t0)
    assert err <= 0.01, err


def test_tension_only_springs_carry_nothing_in_compression(coarse):
    from fem.model import node_positions
    model, sol, load, pot = coarse
    s = model.springs
    st = pot.springs
    x = node_positions(model, sol.u_loaded)
    length = np.linalg.norm(x[s.node] - st.anchor_world, axis=1)
    slack = length < s.rest_length - 1e-14
    # at the solution: no pushing spring, and every shortened spring exactly idle
    assert np.all(st.tension >= 0)
    assert slack.sum() >= 10, slack.sum()          # some are slack, so the check is not vacuous
    assert np.all(st.tension[slack] == 0) and not st.force[slack].any() and not st.hessian[slack].any()

    # forced compression: every spring with a rest length (surface/track: the gap; glide: the distance
    # from the bone axis) at half its rest length, on the line to its anchor, at a posture; bonded
    # ones (rest length 0) cannot shorten
    poses = segment_poses(model.anatomy, MILD)
    surf = s.rest_length > 0
    assert surf.sum() > 0 and np.all(s.rest_length[~surf] == 0)
    anchors = st.anchor_world
    e = (x[s.node] - anchors) / np.maximum(length, 1e-15)[:, None]
    sub = SpringSet(groups=s.groups, group=s.group[surf], node=s.node[surf], bone=s.bone[surf],
                    anchor=s.anchor[surf], rest_length=s.rest_length[surf], stiffness=s.stiffness[surf],
                    follow_axis=s.follow_axis[surf])
    pushed = spring_terms(anchors[surf] + 0.5 * s.rest_length[surf, None] * e[surf], poses, sub)
    assert pushed.energy == 0.0 and not pushed.force.any() and not pushed.tension.any()
    assert not pushed.hessian.any()
    pulled = spring_terms(anchors[surf] + 1.5 * s.rest_length[surf, None] * e[surf], poses, sub)
    np.testing.assert_allclose(pulled.tension, 0.5 * s.stiffness[surf] * s.rest_length[surf], rtol=1e-9)
    _report("tension-only springs", springs=s.size, slack_at_solution=int(slack.sum()),
            surface_springs=int(surf.sum()), max_pushed_force=float(np.abs(pushed.force).max(initial=0.0)))


def test_rigid_rotation_of_the_apparatus_is_strain_free(coarse):
    model = coarse[0]
    rng = np.random.default_rng(20240611)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = 0.9  # rad
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Q = np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx
    X = model.mesh.points
    c = X.mean(axis=0)
    u = np.zeros(model.ndofs)
    u[model.dofs] = (X - c) @ Q.T + c + rng.uniform(-1e-3, 1e-3, 3) - X   # rotation + translation
    E = element_green_lagrange(model.basis, u)
    energy, r, _ = assemble_svk(model.basis, u, model.lam, model.mu)
    # scale: the internal forces of a uniform 1 % stretch of the same mesh
    u_ref = np.zeros(model.ndofs)
    u_ref[model.dofs[:, 0]] = 0.01 * (X[:, 0] - c[0])
    e_ref, r_ref, _ = assemble_svk(model.basis, u_ref, model.lam, model.mu)
    _report("rigid rotation", max_abs_green_lagrange=float(np.abs(E).max()),
            residual_rel=float(np.linalg.norm(r) / np.linalg.norm(r_ref)), energy_rel=abs(energy) / e_ref)
    assert np.abs(E).max() <= 1e-12
    assert np.linalg.norm(r) <= 1e-10 * np.linalg.norm(r_ref)
    assert abs(energy) <= 1e-20 * e_ref


# ---------------------------------------------------------------------------
# 5. Mesh refinement (slow)
# ---------------------------------------------------------------------------

POSTURE_3 = {"mcp": 0.0, "pip": np.radians(45.0), "dip": np.radians(30.0)}


@pytest.mark.slow
def test_slip_strains_converge_under_mesh_refinement():
    from fem.outputs import slip_strains
    from fem.solve import solve_posture
    sizes = (1.5, 1.0, 0.75, 0.6)   # mm; 1.5 is the shipped default, 0.6 shows the trend
    results = {}
    for size in sizes:
        t0 = time.perf_counter()
        model = _build(size)
        sol = solve_posture(model, POSTURE_3, {"EDC": 11.8})
        if not sol.converged:
            pytest.fail(f"{size} mm: {sol.message}")
        results[size] = slip_strains(model, sol)
        _report(f"slip strains {size} mm", nodes=len(model.mesh.points), **results[size],
                runtime_s=time.perf_counter() - t0)
    # target: under 2 % between the two finest meshes, and shrinking towards them
    changes = []
    for fine, finer in zip(sizes[1:-1], sizes[2:]):
        change = {k: abs(results[finer][k] / results[fine][k] - 1) for k in ("CS", "TS")}
        _report(f"slip strain change {fine} -> {finer} mm", **change)
        changes.append(change)
    for k in ("CS", "TS"):
        assert changes[-1][k] < 0.02, (k, changes, results)
        assert changes[-1][k] < changes[0][k], (k, changes, results)


def test_predictor_projection_returns_nodes_onto_their_bed(coarse):
    """``fem.solve._project_out`` moves a node pushed into the lumbrical's bed back onto the bed's
    surface (not the bone's), its column with it, and leaves every other node where it was."""
    from cosim.core.anatomy import segment_poses
    from fem.model import node_positions
    from fem.solve import _project_out
    model = coarse[0]
    cn, bed = model.contact_nodes, model.contact_standoff
    lifted = cn[bed > 0.5 * bed.max()]
    assert bed.max() > 0 and len(lifted) >= 4
    n2 = len(cn)
    u = np.zeros(model.ndofs)
    for k in range(int(model.mesh.layer.max()) + 1):   # whole columns sink by half their bed
        col = lifted + k * n2
        p = model.mesh.points[col]
        radial = p * [0.0, 1.0, 1.0]
        u[model.dofs[col]] = -0.5 * (bed[np.searchsorted(cn, lifted)] / np.linalg.norm(radial, axis=1))[:, None] * radial
    poses = segment_poses(model.anatomy, {})
    before = contact_terms(node_positions(model, u)[cn], poses, model.capsules, 1.0, standoff=bed)
    v = _project_out(model, u, {})
    after = contact_terms(node_positions(model, v)[cn], poses, model.capsules, 1.0, standoff=bed)
    assert before.max_penetration > 0.4 * bed.max()
    assert after.max_penetration <= 1e-9
    moved = np.flatnonzero(np.any(np.abs(v - u)[model.dofs] > 0, axis=1))
    assert set(moved) <= set(np.concatenate([lifted + k * n2 for k in range(int(model.mesh.layer.max()) + 1)]))
    shift = (v - u)[model.dofs]
    assert np.allclose(shift[lifted], shift[lifted + n2])   # the column moves as one
