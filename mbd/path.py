"""Musculotendon paths: ordered via points fixed in bodies, with optional wrapping cylinders.

The length of a segment that wraps on a cylinder is the exact shortest path
(straight tangent, helical arc, straight tangent): in the plane normal to the
cylinder axis it is tangent-arc-tangent, and since a geodesic developed onto
the plane is straight, the axial offset adds as ``sqrt(L_plane^2 + dz^2)``.
A segment wraps only when its straight line would cut through the cylinder's
circle in that plane; it then passes on the side given by ``side``, as an
OpenSim ``WrapCylinder`` with a quadrant does. Moment arms are ``-dl/dq``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PathGeometry", "Wrap", "segment_length", "wrapped_length", "path_length"]


@dataclass(frozen=True)
class Wrap:
    """A wrapping cylinder, expressed in the frame of ``frame`` (a Pinocchio frame id)."""

    frame: int
    centre: np.ndarray
    axis: np.ndarray
    radius: float
    side: np.ndarray
    segment: int


@dataclass(frozen=True)
class PathGeometry:
    """One muscle's path: per point the Pinocchio frame id and local position, and its wraps."""

    frames: tuple[int, ...]
    points: np.ndarray          # (n, 3) in each point's frame
    wraps: tuple[Wrap, ...]


def segment_length(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(b - a))


def wrapped_length(a: np.ndarray, b: np.ndarray, centre: np.ndarray, axis: np.ndarray,
                   radius: float, side: np.ndarray) -> tuple[float, bool]:
    """Length of the shortest path from ``a`` to ``b`` passing the cylinder on ``side``.

    All vectors in one frame. Returns (length, wrapped).
    """
    e3 = axis
    e1 = side - np.dot(side, e3) * e3
    n1 = np.linalg.norm(e1)
    if n1 < 1e-12:
        raise ValueError("the wrap side must not be parallel to the cylinder axis")
    e1 = e1 / n1
    e2 = np.cross(e3, e1)
    ra, rb = a - centre, b - centre
    pa = np.array([ra @ e1, ra @ e2])
    pb = np.array([rb @ e1, rb @ e2])
    da, db = np.hypot(*pa), np.hypot(*pb)
    straight = segment_length(a, b)
    if da <= radius or db <= radius:
        return straight, False  # an end point inside the cylinder: no wrap (OpenSim does the same)
    d = pb - pa
    t = np.clip(-(pa @ d) / max(d @ d, 1e-300), 0.0, 1.0)
    closest = pa + t * d
    if np.hypot(*closest) >= radius:
        return straight, False
    # tangent points for going round counter-clockwise (+) and clockwise (-) in the (e1, e2) plane
    phi_a, phi_b = np.arctan2(pa[1], pa[0]), np.arctan2(pb[1], pb[0])
    beta_a, beta_b = np.arccos(radius / da), np.arccos(radius / db)
    best = None
    for sense in (1.0, -1.0):
        ta = phi_a + sense * beta_a
        tb = phi_b - sense * beta_b
        arc = (sense * (tb - ta)) % (2 * np.pi)
        mid = ta + sense * 0.5 * arc
        on_side = np.cos(mid)  # side is +e1 by construction
        if best is None or on_side > best[0]:
            best = (on_side, arc)
    arc = best[1]
    plane = np.sqrt(da ** 2 - radius ** 2) + radius * arc + np.sqrt(db ** 2 - radius ** 2)
    dz = (rb - ra) @ e3
    return float(np.hypot(plane, dz)), True


def path_length(path: PathGeometry, frame_placements: list) -> float:
    """Length of one path given the world placements ``oMf`` of all Pinocchio frames."""
    world = [frame_placements[f].act(p) for f, p in zip(path.frames, path.points)]
    lengths = [segment_length(a, b) for a, b in zip(world[:-1], world[1:])]
    for w in path.wraps:
        oMw = frame_placements[w.frame]
        centre = oMw.act(w.centre)
        axis = oMw.rotation @ w.axis
        side = oMw.rotation @ w.side
        lengths[w.segment], _ = wrapped_length(world[w.segment], world[w.segment + 1], centre, axis,
                                               w.radius, side)
    return float(sum(lengths))
