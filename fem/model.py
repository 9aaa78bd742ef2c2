"""The FE extensor apparatus: an immutable model built once, and its total potential.

Formulation: a solid shell (``layers`` of trilinear hexahedra through the
thickness, see :mod:`meshes.apparatus`) of Saint Venant–Kirchhoff material
per region (with, where a region sets them, a toe region and a prestrain along its
fibres, :class:`fem.shell.FibreLaw`), total Lagrangian, geometrically nonlinear (:mod:`fem.forms`), with
assumed natural transverse shear strains against shear locking (:mod:`fem.shell`);
the thickness gives bending stiffness, so slack or compressed parts stay
solvable. On it act tension-only springs to the bones (:mod:`fem.springs`),
frictionless penalty contact with the bone capsules (:mod:`fem.contact`) and
dead tendon loads at the tendon ends. Bones are rigid and posed from the
joint angles with the shared anatomy (:func:`cosim.core.anatomy.segment_poses`).

Everything derives from one total potential

    Pi(u; q) = W_svk(u) + W_springs(u; q) + W_contact(u; q) - f_tendons . u,

plus the tendon guides (linear springs across each tendon's line of action at
its end, fixed to the metacarpal), so the equilibrium is dPi/du = 0 and the moment the apparatus exerts about
joint j is M_j = -dPi/dq_j at equilibrium (flexion positive), computed from
the spring and contact forces on the bones distal to j. W_contact is the
smoothed penalty of :mod:`fem.contact` (``fem.contact.penalty_per_mm2``, given per unit
area and shared by the bone-side nodes by tributary area, and ``smoothing``).

:func:`potential` gives Pi, its gradient and Hessian (the springs, contact and
guides only touch each node's diagonal 3x3 block, added straight into the
solid's CSR data); :func:`potential_energy` gives Pi alone, for line searches.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from skfem import Basis, ElementHex1, ElementVector, MeshHex

from cosim.core.anatomy import DISTAL_SEGMENTS, SEGMENTS, Anatomy, joint_axes, segment_poses
from meshes.apparatus import build_apparatus_mesh
from .cache import Recent
from .config import REGIONS, FemConfig
from .contact import Capsule, ContactTerms, bone_capsules, contact_terms
from .forms import assemble_svk, lame
from .shell import FibreLaw, ans_energy, assemble_ans
from .springs import SpringSet, SpringTerms, build_springs, spring_terms

__all__ = ["FEModel", "Potential", "BoneTerms", "build_fe_model", "potential", "potential_energy", "bone_terms",
           "joint_moments", "node_positions", "tendon_load_vector"]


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
    contact_penalty: np.ndarray  # (M,) penalty stiffness of each contact node [N/m]
    contact_standoff: np.ndarray  # (M,) bed between each contact node and the bones [m]
    tendon_nodes: dict           # tendon name -> node indices of its end face
    fibre: FibreLaw | None = None  # toe regions and prestrains (fem.shell); None: none anywhere

    @property
    def ndofs(self) -> int:
        return int(self.dofs.size)

    @property
    def joints(self) -> tuple[str, ...]:
        return self.anatomy.free_joints()


def _mesh_and_basis(anatomy: Anatomy, cfg: FemConfig):
    """The apparatus mesh and its basis, kept for the last few geometries of the process.

    The mesh is a pure function of the anatomy, ``fem.geometry``, ``fem.mesh`` and the regions'
    thicknesses, and its arrays are read-only: a sweep over moduli or springs (one model per
    case) meshes once.
    """
    key = (anatomy, cfg.geometry, cfg.mesh, tuple(cfg.regions[name].thickness for name in REGIONS))
    kept = _MESHES.get(key)
    if kept is None:
        mesh = build_apparatus_mesh(anatomy, cfg)
        skmesh = MeshHex(mesh.points.T.copy(), mesh.hexes.T.copy())
        basis = Basis(skmesh, ElementVector(ElementHex1()), intorder=2)  # 2x2x2 Gauss: exact enough, 8x cheaper than the default
        if np.any(basis.mapping.detDF(basis.X) <= 0):
            raise ValueError("apparatus mesh has inverted hexahedra")
        kept = _MESHES.put(key, (mesh, basis))
    return kept


_MESHES = Recent(4)   # (anatomy, geometry, mesh settings, thicknesses) -> (mesh, basis)


def build_fe_model(anatomy: Anatomy, cfg: FemConfig) -> FEModel:
    """Mesh, basis, materials, springs and contact sets from the validated config."""
    mesh, basis = _mesh_and_basis(anatomy, cfg)
    E = np.array([cfg.regions[REGIONS[r]].modulus for r in mesh.region])
    nu = np.array([cfg.regions[REGIONS[r]].poisson_ratio for r in mesh.region])
    lam, mu = lame(E, nu)
    fibre = _fibre_law(cfg, mesh, E)
    dofs = np.asarray(basis.nodal_dofs).T.copy()
    rest = segment_poses(anatomy, {})
    springs = build_springs(anatomy, cfg.springs, mesh.node_sets, mesh.points, rest, mesh.node_area)
    contact_nodes = np.asarray(mesh.node_sets["inner_surface"])
    return FEModel(anatomy=anatomy, config=cfg, mesh=mesh, basis=basis, lam=np.asarray(lam),
                   mu=np.asarray(mu), dofs=dofs, springs=springs, capsules=bone_capsules(anatomy),
                   contact_nodes=contact_nodes,
                   contact_penalty=cfg.contact.penalty_per_mm2 * mesh.node_area[contact_nodes] / _MM2,
                   contact_standoff=np.asarray(mesh.bed[contact_nodes]),
                   tendon_nodes={t: np.asarray(mesh.node_sets[f"{t}_end"]) for t in cfg.tendons},
                   fibre=fibre)


def _fibre_law(cfg: FemConfig, mesh, modulus: np.ndarray) -> FibreLaw | None:
    """The regions' toe strains and prestrains per element along the mesh's fibres; None when
    every region has neither (the plain kernel, bit for bit)."""
    toe = np.array([cfg.regions[REGIONS[r]].toe_strain for r in mesh.region])
    pre = np.array([cfg.regions[REGIONS[r]].prestrain for r in mesh.region])
    if not (np.any(toe > 0) or np.any(pre != 0)):
        return None
    return FibreLaw(direction=np.asarray(mesh.fibre), toe_strain=toe, modulus=modulus, prestrain=pre)


_MM2 = 1.0e-6  # m^2: the contact penalty is given per square millimetre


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
    springs: SpringTerms
    contact: ContactTerms | None
    parts: dict


@dataclass(frozen=True)
class BoneTerms:
    """The springs' and the contact's terms of one state: all the apparatus exerts on the bones."""

    springs: SpringTerms
    contact: ContactTerms | None


def _bone_terms(model: FEModel, x: np.ndarray, poses: dict) -> BoneTerms:
    s = model.springs
    ct = None
    if model.config.contact.enabled:
        ct = contact_terms(x[model.contact_nodes], poses, model.capsules, model.contact_penalty,
                           model.config.contact.smoothing, model.contact_standoff)
    return BoneTerms(spring_terms(x[s.node], poses, s), ct)


def bone_terms(model: FEModel, u: np.ndarray, posture: dict) -> BoneTerms:
    """Spring and contact terms at displacement ``u`` [m] and joint angles ``posture`` [rad],
    without the sheet's strain energy (a few per cent of :func:`potential`'s cost): the joint
    moments, insertion and contact forces of a state need only these."""
    return _bone_terms(model, node_positions(model, u), segment_poses(model.anatomy, posture))


def _block_slots(tangent: sp.csr_matrix, dofs: np.ndarray) -> np.ndarray:
    """Position in ``tangent.data`` of every node's diagonal 3x3 block, shape (N, 3, 3).

    Springs, contact and tendon guides only add to the diagonal blocks of their
    nodes, which every node has in the solid's pattern; adding them into the
    data array in place keeps one sparsity pattern and avoids several sparse
    additions per evaluation.
    """
    A = tangent.tocsr()
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    n = A.shape[0]
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr))
    keys = rows * n + A.indices
    want = (np.repeat(dofs, 3, axis=1).reshape(-1, 3, 3).astype(np.int64) * n
            + np.tile(dofs, (1, 3)).reshape(-1, 3, 3))
    pos = np.searchsorted(keys, want)
    if np.any(pos >= keys.size) or np.any(keys[np.minimum(pos, keys.size - 1)] != want):
        raise ValueError("a node's diagonal block is missing from the solid's sparsity pattern")
    return pos


def _pattern(model: FEModel):
    """(indptr, indices, block slots) of the tangent, computed once per basis.

    The pattern depends on the elements and their dofs alone; the models of one geometry share
    their basis (:func:`_mesh_and_basis`), so a sweep over moduli or springs assembles it once.
    """
    kept = _PATTERNS.get(id(model.basis))
    if kept is not None and kept[0]() is model.basis:
        return kept[1]
    _, _, K = assemble_svk(model.basis, np.zeros(model.ndofs), model.lam, model.mu)
    K = K.tocsr()
    if not K.has_sorted_indices:
        K = K.sorted_indices()  # a copy: never sort the solid kernel's cached arrays in place
    out = (K.indptr, K.indices, _block_slots(K, model.dofs))
    _PATTERNS.put(id(model.basis), (weakref.ref(model.basis), out))
    return out


_PATTERNS = Recent(8)  # id(basis) -> (weak reference to the basis, pattern): a Basis is not hashable


def _svk_energy(model: FEModel, u: np.ndarray) -> float:
    """Strain energy alone (no residual or tangent): the cheap evaluation for line searches."""
    return ans_energy(model.basis, u, model.lam, model.mu, fibre=model.fibre)


def _guides(model: FEModel):
    """(nodes, k per node, projector across the line) of every tendon guide."""
    for name, nodes in model.tendon_nodes.items():
        tcfg = model.config.tendons[name]
        if tcfg.guide_stiffness <= 0:
            continue
        d = np.array(tcfg.line_of_action)
        yield nodes, tcfg.guide_stiffness / len(nodes), np.eye(3) - np.outer(d, d)


def potential_energy(model: FEModel, u: np.ndarray, posture: dict, load: np.ndarray) -> float:
    """The total potential Pi alone (same value as ``potential(...).energy``), about a third of its cost."""
    poses = segment_poses(model.anatomy, posture)
    x = node_positions(model, u)
    s = model.springs
    total = _svk_energy(model, u) + spring_terms(x[s.node], poses, s).energy - float(load @ u)
    if model.config.contact.enabled:
        total += contact_terms(x[model.contact_nodes], poses, model.capsules, model.contact_penalty,
                               model.config.contact.smoothing, model.contact_standoff).energy
    for nodes, k, P in _guides(model):
        across = u[model.dofs[nodes]] @ P
        total += 0.5 * k * float(np.sum(across * across))
    return total


def potential(model: FEModel, u: np.ndarray, posture: dict, load: np.ndarray) -> Potential:
    """Total potential, residual dPi/du and tangent at displacement ``u`` [m], joint angles
    ``posture`` [rad] and dead load vector ``load`` [N] (outputs that need the forces on the bones
    only: :func:`bone_terms`)."""
    indptr, indices, slots = _pattern(model)
    poses = segment_poses(model.anatomy, posture)
    w_el, r, K = assemble_ans(model.basis, u, model.lam, model.mu, fibre=model.fibre)
    K = K.tocsr()
    if K.indices is not indices:  # the kernel's cached pattern arrays: nothing to check
        if not K.has_sorted_indices:
            K = K.sorted_indices()
        if K.indices.size != indices.size or not np.array_equal(K.indptr, indptr) \
                or not np.array_equal(K.indices, indices):
            raise RuntimeError("the solid's sparsity pattern changed between evaluations")
    s = model.springs
    bones = _bone_terms(model, node_positions(model, u), poses)
    st, ct = bones.springs, bones.contact
    np.add.at(r, model.dofs[s.node], -st.force)
    block_slots, block_values = [slots[s.node]], [st.hessian]
    energy = w_el + st.energy - float(load @ u)
    if ct is not None:
        cn = model.contact_nodes
        r[model.dofs[cn]] -= ct.force
        block_slots.append(slots[cn])
        block_values.append(ct.hessian)
        energy += ct.energy
    w_guide = 0.0
    for nodes, k, P in _guides(model):
        idx = model.dofs[nodes]
        across = u[idx] @ P
        w_guide += 0.5 * k * float(np.sum(across * across))
        np.add.at(r, idx, k * across)
        block_slots.append(slots[nodes])
        block_values.append(np.broadcast_to(k * P, (len(nodes), 3, 3)))
    energy += w_guide
    r = r - load
    data = K.data + np.bincount(np.concatenate([b.ravel() for b in block_slots]),
                                weights=np.concatenate([np.ravel(v) for v in block_values]),
                                minlength=K.data.size)
    total = sp.csr_matrix((data, indices, indptr), shape=K.shape)
    parts = {"strain": w_el, "springs": st.energy, "contact": ct.energy if ct else 0.0,
             "tendon_guides": w_guide, "load": -float(load @ u)}
    return Potential(energy=energy, residual=r, tangent=total, springs=st, contact=ct, parts=parts)


def joint_moments(model: FEModel, pot: Potential | BoneTerms, u: np.ndarray, posture: dict) -> dict[str, float]:
    """Moment [N m] the apparatus exerts about each free joint (flexion positive).

    Sum over the bones distal to the joint of (r - c) x f . a, with f the spring
    forces at their anchors and the contact forces at the contact nodes (``pot``: the
    state's :func:`potential` or :func:`bone_terms`).
    """
    axes = joint_axes(model.anatomy, posture)
    x = node_positions(model, u)
    s = model.springs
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
