"""The multibody finger: an immutable model built once from the config, and a mutable workspace.

Pinocchio's split is kept: :class:`FingerModel` holds the ``pin.Model``, the
muscle parameters and the paths and is never changed; :class:`FingerData`
holds ``pin.Data`` and scratch results. Algorithms are free functions taking
``(model, data, ...)``. The metacarpal is the fixed world body; locked joints
are folded into the placement of the next joint, so the model's coordinates
are exactly :meth:`cosim.core.anatomy.Anatomy.free_joints`.

Named effects the base model lacks, each off (``None``) at its null value and
then skipped: joint friction (:mod:`mbd.friction`) and the oblique retinacular
ligament (:mod:`mbd.ligaments`) join the passive joint torques; sheath friction
(:mod:`mbd.path`) makes the effective moment arms (joint torque per unit
muscle force) differ from ``-dl/dq``; pulley laxity (:mod:`mbd.pulleys`) is
path geometry.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import math

import numba
import numpy as np
import pinocchio as pin

from cosim.core.anatomy import JOINTS, SEGMENTS, Anatomy
from .config import MbdConfig
from .friction import JointFriction, build_joint_friction, friction_torques
from .ligaments import ObliqueRetinacular, build_orl, orl_torques
from .muscle import MuscleSet, build_muscle_set
from .path import PathGeometry, PathSet, Wrap, build_path_set
from .path_kernel import effective_path_kernel, path_kernel
from .pulleys import lax_muscles

__all__ = ["FingerModel", "FingerData", "build_finger", "new_data", "forward_kinematics",
           "mt_lengths", "moment_arms", "moment_arms_fd", "lengths_and_moment_arms", "mt_lengths_and_moment_arms",
           "lengths_and_effective_arms", "effective_arms", "fingertip_jacobian", "fingertip_position",
           "passive_joint_torques", "q_from_posture"]


@dataclass(frozen=True)
class FingerModel:
    """Constant description of the finger (never mutated by an algorithm)."""

    pin_model: pin.Model
    anatomy: Anatomy
    config: MbdConfig
    joint_names: tuple[str, ...]            # coordinate order (free joints)
    body_frames: dict                       # segment name -> frame id (placed in its joint's frame)
    fingertip_frame: int
    muscles: MuscleSet
    paths: tuple[PathGeometry, ...]
    path_set: PathSet
    passive: tuple = ()                     # per coordinate: PassiveJointConfig or None
    #: Segment name -> inertia of that segment alone, in its own frame. The ``pin_model`` holds the
    #: same values placed in joint frames, summed over segments merged by locked joints; the
    #: metacarpal's is kept too although it is the fixed world and no Pinocchio body.
    segment_inertias: dict = field(default_factory=dict)
    friction: JointFriction | None = None       # effect joint_friction (None: none)
    orl: ObliqueRetinacular | None = None       # effect oblique_retinacular_ligament (None: absent)
    #: per coordinate (on, neutral, stiffness, flexion and extension exponents, damping) of
    #: ``passive``, for :func:`_passive_kernel` (derived)
    passive_table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        table = np.array([(0.0,) * 6 if p is None else
                          (1.0, p.neutral, p.stiffness, p.flexion_exponent, p.extension_exponent, p.damping)
                          for p in self.passive], dtype=float).reshape(-1, 6)
        object.__setattr__(self, "passive_table", table)

    @property
    def nq(self) -> int:
        return self.pin_model.nq


@dataclass
class FingerData:
    """Mutable workspace of one simulation (one per thread/process)."""

    pin_data: pin.Data
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _segment_inertia(anatomy: Anatomy, name: str) -> pin.Inertia:
    """Solid cylinder along x from the joint centre to the segment's length."""
    seg = anatomy.segment(name)
    m, r, length = anatomy.mass(name), seg.radius, seg.length
    ixx = 0.5 * m * r ** 2
    iyy = m * (3 * r ** 2 + length ** 2) / 12.0
    return pin.Inertia(m, np.array([0.5 * length, 0.0, 0.0]), np.diag([ixx, iyy, iyy]))


def build_finger(anatomy: Anatomy, cfg: MbdConfig) -> FingerModel:
    """Build the Pinocchio finger, muscles and paths from the validated config."""
    model = pin.Model()
    model.name = "index_finger"
    model.gravity.linear = np.array(cfg.gravity)
    body_frames = {"metacarpal": model.addFrame(
        pin.Frame("metacarpal", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))}
    parent_joint, pending = 0, pin.SE3.Identity()  # pending: child frame seen from parent joint
    names = []
    inertias = {s: _segment_inertia(anatomy, s) for s in SEGMENTS}
    for joint_name, _, child in JOINTS:
        joint = anatomy.joint(joint_name)
        axis = np.array(joint.axis)
        placement = pending * pin.SE3(np.eye(3), anatomy.joint_centre(joint_name))
        if joint.locked:
            pending = placement * pin.SE3(pin.AngleAxis(joint.locked_angle, axis).matrix(), np.zeros(3))
        else:
            jid = model.addJoint(parent_joint, pin.JointModelRevoluteUnaligned(axis), placement,
                                 joint_name, np.array([1e3]), np.array([1e3]),
                                 np.array([joint.lower]), np.array([joint.upper]))
            names.append(joint_name)
            parent_joint, pending = jid, pin.SE3.Identity()
        if child in SEGMENTS:
            model.appendBodyToJoint(parent_joint, inertias[child], pending)
            body_frames[child] = model.addFrame(pin.Frame(child, parent_joint, pending,
                                                          pin.FrameType.BODY))
    tip_placement = pending * pin.SE3(np.eye(3), anatomy.fingertip_point())
    tip = model.addFrame(pin.Frame("fingertip", parent_joint, tip_placement, pin.FrameType.OP_FRAME))
    muscles = build_muscle_set(cfg.muscles, cfg.muscle_model)
    geometry = lax_muscles(cfg.muscles, cfg.pulleys, anatomy)
    paths = tuple(_path_geometry(geometry[n], body_frames) for n in muscles.names)
    passive = tuple(cfg.passive.joints.get(j) if cfg.passive.enabled else None for j in names)
    sheath = [cfg.muscles[n].sheath_friction for n in muscles.names]
    return FingerModel(pin_model=model, anatomy=anatomy, config=cfg, joint_names=tuple(names),
                       body_frames=dict(body_frames), fingertip_frame=tip, muscles=muscles,
                       paths=paths, path_set=build_path_set(paths, sheath), passive=passive,
                       segment_inertias=inertias, friction=build_joint_friction(cfg.friction, tuple(names)),
                       orl=build_orl(cfg.ligaments.orl, tuple(names)))


def _path_geometry(muscle, body_frames: dict) -> PathGeometry:
    frames = tuple(body_frames[p.body] for p in muscle.path)
    points = np.array([p.location for p in muscle.path])
    wraps = tuple(Wrap(frame=body_frames[w.body], centre=np.array(w.centre), axis=np.array(w.axis),
                       radius=w.radius, side=np.array(w.side, dtype=float), segment=w.segment)
                  for w in muscle.wraps)
    return PathGeometry(frames=frames, points=points, wraps=wraps)


def new_data(model: FingerModel) -> FingerData:
    return FingerData(pin_data=model.pin_model.createData(), q=np.zeros(model.nq))


def q_from_posture(model: FingerModel, posture: dict) -> np.ndarray:
    """Coordinates [rad] from a posture mapping (joint name -> angle [rad]); missing joints at 0."""
    return np.array([posture.get(j, 0.0) for j in model.joint_names], dtype=float)


def forward_kinematics(model: FingerModel, data: FingerData, q: np.ndarray) -> None:
    pin.framesForwardKinematics(model.pin_model, data.pin_data, q)
    data.q = np.array(q, dtype=float)


def mt_lengths(model: FingerModel, data: FingerData, q: np.ndarray) -> np.ndarray:
    """Musculotendon lengths [m] of all muscles at ``q``.

    Computed by :func:`mbd.path_kernel.path_kernel`, bit for bit :func:`mbd.path.path_length`
    of every path.
    """
    forward_kinematics(model, data, q)
    jac = np.zeros((len(model.path_set.frames), 6, model.nq))
    return path_kernel(_frame_placements(model, data), jac, *model.path_set.kernel_args, 0)[0]


def lengths_and_moment_arms(model: FingerModel, data: FingerData,
                            q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Musculotendon lengths [m] (n,) and moment arms ``-dl/dq`` [m] (n, nq), analytically.

    One kinematics pass and the frame Jacobians; a flexion moment arm is positive. Bit for bit
    :func:`mbd.path.lengths_and_gradients` (the lengths may differ from :func:`mt_lengths` in
    the last bit: the via points are placed with other rounding).
    """
    _, lengths, grad = path_kernel(*_path_frames(model, data, q), *model.path_set.kernel_args, 1)
    return lengths, -grad


def mt_lengths_and_moment_arms(model: FingerModel, data: FingerData,
                               q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mt_lengths` and the moment arms of :func:`lengths_and_moment_arms` in one pass."""
    lmt, _, grad = path_kernel(*_path_frames(model, data, q), *model.path_set.kernel_args, 2)
    return lmt, -grad


def lengths_and_effective_arms(model: FingerModel, data: FingerData,
                               q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lengths [m] (n,), moment arms ``-dl/dq`` [m] (n, nq) and effective moment arms [m] (n, nq).

    The effective moment arms give the joint torques of the muscle forces f,
    ``tau = A.T @ f``; they differ from ``-dl/dq`` only with sheath friction
    (:mod:`mbd.path`), and without it are the same array.
    """
    if model.path_set.sheath_friction is None:
        lengths, R = lengths_and_moment_arms(model, data, q)
        return lengths, R, R
    ps = model.path_set
    lengths, grad, egrad = effective_path_kernel(*_path_frames(model, data, q), *ps.kernel_args, ps.sheath_friction)
    return lengths, -grad, -egrad


def effective_arms(model: FingerModel, data: FingerData, q: np.ndarray,
                   moment_arms: np.ndarray) -> np.ndarray:
    """Effective moment arms [m] (n, nq) at ``q``: ``moment_arms`` itself without sheath friction."""
    if model.path_set.sheath_friction is None:
        return moment_arms
    return lengths_and_effective_arms(model, data, q)[2]


def _path_frames(model: FingerModel, data: FingerData, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World placements (F, 4, 4) and world-aligned Jacobians (F, 6, nq) of the path frames."""
    pm, pd = model.pin_model, data.pin_data
    q = np.asarray(q, dtype=float)
    pin.computeJointJacobians(pm, pd, q)
    pin.updateFramePlacements(pm, pd)
    data.q = q.copy()
    jac = np.array([pin.getFrameJacobian(pm, pd, f, _LWA) for f in model.path_set.frames])
    return _frame_placements(model, data), jac


def _rot_trans_jac(model: FingerModel, data: FingerData, q: np.ndarray):
    """The frames of :func:`_path_frames` as the (rotations, origins, Jacobians) of :mod:`mbd.path`."""
    placements, jac = _path_frames(model, data, q)
    return placements[:, :3, :3].copy(), placements[:, :3, 3].copy(), jac


def _frame_placements(model: FingerModel, data: FingerData) -> np.ndarray:
    """Homogeneous world placements (F, 4, 4) of the path frames, from ``data.oMf`` (one
    binding call per frame: cheaper than reading rotation and translation apart)."""
    oMf = data.pin_data.oMf
    return np.array([oMf[f].homogeneous for f in model.path_set.frames])


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def moment_arms_fd(model: FingerModel, data: FingerData, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Moment arms by central differences of the path length (the independent check)."""
    q = np.asarray(q, dtype=float)
    out = np.empty((model.muscles.n, model.nq))
    for j in range(model.nq):
        dq = np.zeros(model.nq)
        dq[j] = h
        out[:, j] = -(mt_lengths(model, data, q + dq) - mt_lengths(model, data, q - dq)) / (2 * h)
    forward_kinematics(model, data, q)
    return out


def moment_arms(model: FingerModel, data: FingerData, q: np.ndarray) -> np.ndarray:
    """Moment arms ``-dl/dq`` [m], shape (n_muscles, nq); flexion positive."""
    return lengths_and_moment_arms(model, data, q)[1]


def fingertip_position(model: FingerModel, data: FingerData, q: np.ndarray) -> np.ndarray:
    forward_kinematics(model, data, q)
    return data.pin_data.oMf[model.fingertip_frame].translation.copy()


def fingertip_jacobian(model: FingerModel, data: FingerData, q: np.ndarray) -> np.ndarray:
    """Linear Jacobian (3, nq) of the fingertip point in the world frame."""
    J = pin.computeFrameJacobian(model.pin_model, data.pin_data, q, model.fingertip_frame,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return J[:3].copy()


def passive_joint_torques(model: FingerModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Passive joint torques [N m] on each coordinate: elastic (double exponential) plus viscous,
    plus the effects joint friction (zero at rest) and the oblique retinacular ligament when on."""
    tau = _passive_kernel(model.passive_table, np.asarray(q, dtype=float), np.asarray(v, dtype=float))
    if model.friction is not None:
        tau = tau + friction_torques(model.friction, v)
    if model.orl is not None:
        tau = tau + orl_torques(model.orl, q)
    return tau


@numba.njit(cache=True)
def _passive_kernel(table, q, v):
    """Elastic and viscous joint torques, operation for operation the former per-joint numpy loop:
    -0.5 k (expm1(b_f d) / b_f - expm1(-b_e d) / b_e) - c v with d = q - neutral."""
    tau = np.zeros(table.shape[0])
    for i in range(table.shape[0]):
        if table[i, 0] == 0.0:
            continue
        d = q[i] - table[i, 1]
        bf, be = table[i, 3], table[i, 4]
        tau[i] = -0.5 * table[i, 2] * (math.expm1(bf * d) / bf - math.expm1(-be * d) / be) - table[i, 5] * v[i]
    return tau
