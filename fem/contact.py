"""Frictionless sliding contact of the apparatus on rigid bones (penalty on capsules).

Each bone is a capsule: the segment from its proximal joint centre to its
distal end along the bone's ``x`` axis, inflated by its ``bone_radius``. A
node at distance d < r from the capsule's axis segment has penetration
g = r - d and stores the energy k g^2 / 2, so the contact force is k g along
the outward normal: no friction, the node slides freely along the surface.
The energy form gives an exact tangent and makes the joint moments the
derivatives of one potential (checked in the tests).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.anatomy import SEGMENTS, Anatomy

__all__ = ["Capsule", "bone_capsules", "ContactTerms", "contact_terms"]


@dataclass(frozen=True)
class Capsule:
    segment: str
    length: float
    radius: float


def bone_capsules(anatomy: Anatomy) -> tuple[Capsule, ...]:
    return tuple(Capsule(s, anatomy.segment(s).length, anatomy.segment(s).bone_radius) for s in SEGMENTS)


@dataclass
class ContactTerms:
    energy: float
    force: np.ndarray          # (M, 3) force on each node (from all bones)
    hessian: np.ndarray        # (M, 3, 3) d2E/dx2 per node
    bone_force: dict           # segment -> (M, 3) force on that bone from each node
    max_penetration: float


def contact_terms(x: np.ndarray, poses: dict, capsules: tuple[Capsule, ...], penalty: float) -> ContactTerms:
    """Penalty contact of nodes ``x`` (M, 3) [m] with the bone capsules at ``poses``."""
    M = len(x)
    force = np.zeros((M, 3))
    hess = np.zeros((M, 3, 3))
    energy, max_pen = 0.0, 0.0
    bone_force = {}
    eye = np.eye(3)
    for cap in capsules:
        R, p = poses[cap.segment]
        y = (x - p) @ R                      # node positions in the bone frame
        t = np.clip(y[:, 0], 0.0, cap.length)
        rel = y.copy()
        rel[:, 0] -= t
        d = np.linalg.norm(rel, axis=1)
        g = cap.radius - d
        hit = (g > 0) & (d > 1e-12)
        f_bone = np.zeros((M, 3))
        if np.any(hit):
            n_loc = rel[hit] / d[hit, None]
            n = n_loc @ R.T                  # world outward normals
            gh = g[hit]
            energy += 0.5 * penalty * float(gh @ gh)
            max_pen = max(max_pen, float(gh.max()))
            f_node = penalty * gh[:, None] * n
            force[hit] += f_node
            f_bone[hit] = -f_node
            # d2E = k n n^T - k g d2d; d2d = (I - n n^T - a a^T)/d on the shaft, (I - n n^T)/d at the caps
            on_shaft = (y[hit, 0] > 0) & (y[hit, 0] < cap.length)
            axis = R[:, 0]
            nn = n[:, :, None] * n[:, None, :]
            d2d = (eye - nn - on_shaft[:, None, None] * np.outer(axis, axis)) / d[hit, None, None]
            hess[hit] += penalty * (nn - gh[:, None, None] * d2d)
        bone_force[cap.segment] = f_bone
    return ContactTerms(energy=energy, force=force, hessian=hess, bone_force=bone_force,
                        max_penetration=max_pen)
