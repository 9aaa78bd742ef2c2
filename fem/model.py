"""The FE extensor apparatus: an immutable model built once, and its total potential.

Formulation: a solid shell (``layers`` of trilinear hexahedra through the
thickness, see :mod:`meshes.apparatus`) of Saint Venant–Kirchhoff material
per region, total Lagrangian, geometrically nonlinear (:mod:`fem.forms`);
the thickness gives bending stiffness, so slack or compressed parts stay
solvable. On it act tension-only springs to the bones (:mod:`fem.springs`),
frictionless penalty contact with the bone capsules (:mod:`fem.contact`) and
dead tendon loads at the tendon ends. Bones are rigid and posed from the
joint angles with the shared anatomy (:func:`cosim.anatomy.segment_poses`).

Everything derives from one total potential

    Pi(u; q) = W_svk(u) + W_springs(u; q) + W_contact(u; q) - f_tendons . u,

plus the tendon guides (linear springs across each tendon's line of action at
its end, fixed to the metacarpal), so the equilibrium is dPi/du = 0 and the moment the apparatus exerts about
joint j is M_j = -dPi/dq_j at equilibrium (flexion positive), computed from
the spring and contact forces on the bones distal to j.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from cosim.anatomy import DISTAL_SEGMENTS, Anatomy, joint_axes, segment_poses
from .config import REGIONS, FemConfig
from .contact import Capsule, bone_capsules, contact_terms
from .forms import assemble_svk, lame
from .springs import SpringSet, build_springs, spring_terms

__all__ = ["FEModel", "Potential", "build_fe_model", "potential", "joint_moments", "node_positions",
           "tendon_load_vector"]


@dataclass(frozen=True)
class FEModel:
    """Constant description of the apparatus (never mutated by a solve)."""

    anatomy: Anatomy
    config: FemConfig
    mesh: object                 # meshes.apparatus.ApparatusMesh
    basis: object                # skfem Basis of ElementVector(ElementHex1)
    lam: np.ndarray              # (E,) Lame parameters [Pa]
    mu: np.ndarray
    dofs: np.ndarray             # (N, 3) dof index of each node component
    springs: SpringSet
    capsules: tuple[Capsule, ...]
    contact_nodes: np.ndarray    # nodes checked for contact (bone side)
    tendon_nodes: dict           # tendon name -> node indices of its end face

    @property
    def ndofs(self) -> int:
        return int(self.dofs.size)

    @property
    def joints(self) -> tuple[str, ...]:
        return self.anatomy.free_joints()


def build_fe_model(anatomy: Anatomy, cfg: FemConfig) -> FEModel:
    """Mesh, basis, materials, springs and contact sets from the validated config."""
    from skfem import Basis, ElementHex1, ElementVector, MeshHex
    from meshes.apparatus import build_apparatus_mesh

    mesh = build_apparatus_mesh(anatomy, cfg)
    skmesh = MeshHex(mesh.points.T.copy(), mesh.hexes.T.copy())
    basis = Basis(skmesh, ElementVector(ElementHex1()), intorder=2)  # 2x2x2 Gauss: exact enough, 8x cheaper than the default
    if np.any(basis.mapping.detDF(basis.X) <= 0):
        raise ValueError("apparatus mesh has inverted hexahedra")
    E = np.array([cfg.regions[REGIONS[r]].modulus for r in mesh.region])
    nu = np.array([cfg.regions[REGIONS[r]].poisson_ratio for r in mesh.region])
    lam, mu = lame(E, nu)
    dofs = np.asarray(basis.nodal_dofs).T.copy()
    rest = segment_poses(anatomy, {})
    springs = build_springs(anatomy, cfg.springs, mesh.node_sets, mesh.points, rest)
    return FEModel(anatomy=anatomy, config=cfg, mesh=mesh, basis=basis, lam=np.asarray(lam),
                   mu=np.asarray(mu), dofs=dofs, springs=springs, capsules=bone_capsules(anatomy),
                   contact_nodes=np.asarray(mesh.node_sets["inner_surface"]),
                   tendon_nodes={t: np.asarray(mesh.node_sets[f"{t}_end"]) for t in cfg.tendons})


def node_positions(model: FEModel, u: np.ndarray) -> np.ndarray:
    """Current node positions (N, 3) [m]."""
    return model.mesh.points + u[model.dofs]


def tendon_load_vector(model: FEModel, tendon_forces: dict) -> np.ndarray:
    """Dead nodal loads: each tendon's force along its line of action, shared by its end nodes."""
    f = np.zeros(model.ndofs)
    for name, force in tendon_forces.items():
        nodes = model.tendon_nodes[name]
        direction = np.array(model.config.tendons[name].line_of_action)
        idx = model.dofs[nodes]
        # values at the full index shape: numpy 2.4's add.at misreads broadcast values
        np.add.at(f, idx, np.broadcast_to(force * direction / len(nodes), idx.shape).copy())
    return f


@dataclass
class Potential:
    """Pi and its derivatives at one state, with the pieces needed for outputs."""

    energy: float
    residual: np.ndarray
    tangent: sp.csr_matrix
    springs: object
    contact: object
    parts: dict


def _blocks(model: FEModel, nodes: np.ndarray, blocks: np.ndarray) -> sp.csr_matrix:
    d = model.dofs[nodes]                                    # (M, 3)
    rows = np.repeat(d, 3, axis=1).ravel()
    cols = np.tile(d, (1, 3)).ravel()
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(model.ndofs, model.ndofs))


def potential(model: FEModel, u: np.ndarray, posture: dict, load: np.ndarray) -> Potential:
    """Total potential, residual dPi/du and tangent at displacement ``u`` [m], joint angles
    ``posture`` [rad] and dead load vector ``load`` [N]."""
    poses = segment_poses(model.anatomy, posture)
    w_el, r, K = assemble_svk(model.basis, u, model.lam, model.mu)
    x = node_positions(model, u)
    s = model.springs
    st = spring_terms(x[s.node], poses, s)
    np.add.at(r, model.dofs[s.node], -st.force)
    K = K + _blocks(model, s.node, st.hessian)
    energy = w_el + st.energy - float(load @ u)
    ct = None
    if model.config.contact.enabled:
        cn = model.contact_nodes
        ct = contact_terms(x[cn], poses, model.capsules, model.config.contact.penalty)
        r[model.dofs[cn]] -= ct.force
        K = K + _blocks(model, cn, ct.hessian)
        energy += ct.energy
    w_guide = 0.0
    for name, nodes in model.tendon_nodes.items():
        tcfg = model.config.tendons[name]
        if tcfg.guide_stiffness <= 0:
            continue
        d = np.array(tcfg.line_of_action)
        P = np.eye(3) - np.outer(d, d)
        k = tcfg.guide_stiffness / len(nodes)
        idx = model.dofs[nodes]
        across = u[idx] @ P
        w_guide += 0.5 * k * float(np.sum(across * across))
        r[idx] += k * across
        K = K + _blocks(model, nodes, np.broadcast_to(k * P, (len(nodes), 3, 3)))
    energy += w_guide
    r = r - load
    parts = {"strain": w_el, "springs": st.energy, "contact": ct.energy if ct else 0.0,
             "tendon_guides": w_guide, "load": -float(load @ u)}
    return Potential(energy=energy, residual=r, tangent=K.tocsr(), springs=st, contact=ct, parts=parts)


def joint_moments(model: FEModel, pot: Potential, u: np.ndarray, posture: dict) -> dict[str, float]:
    """Moment [N m] the apparatus exerts about each free joint (flexion positive).

    Sum over the bones distal to the joint of (r - c) x f . a, with f the spring
    forces at their anchors and the contact forces at the contact nodes.
    """
    axes = joint_axes(model.anatomy, posture)
    x = node_positions(model, u)
    s = model.springs
    from cosim.anatomy import SEGMENTS
    out = {}
    for j in model.joints:
        centre, axis = axes[j]
        total = 0.0
        for seg in DISTAL_SEGMENTS[j]:
            b = SEGMENTS.index(seg)
            sel = s.bone == b
            if np.any(sel):
                f_bone = -pot.springs.force[sel]
                total += float(np.sum(np.cross(pot.springs.anchor_world[sel] - centre, f_bone) @ axis))
            if pot.contact is not None:
                f_bone = pot.contact.bone_force[seg]
                total += float(np.sum(np.cross(x[model.contact_nodes] - centre, f_bone) @ axis))
        out[j] = total
    return out
