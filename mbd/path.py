"""Musculotendon paths: ordered via points fixed in bodies, with optional wrapping cylinders.

The length of a segment that wraps on a cylinder is the exact shortest path
(straight tangent, helical arc, straight tangent): in the plane normal to the
cylinder axis it is tangent-arc-tangent, and since a geodesic developed onto
the plane is straight, the axial offset adds as ``sqrt(L_plane^2 + dz^2)``.
A segment wraps when its straight line would cut through the cylinder's
circle in that plane, or would pass on the inactive half (both ends there, or
the line passing the axis there); it then goes round the side given by
``side``. These are the rules of an OpenSim ``WrapCylinder`` with a quadrant,
checked against OpenSim 4.6 in the tests. Moment arms are ``-dl/dq``.

Effect ``sheath_friction`` (capstan loss, ``mbd.muscles.<name>.sheath_friction``):
the tension falls by exp(-mu theta) past every via point and along every wrap,
theta the angle the path turns there (at a via point the angle between the
arriving and leaving directions; along a wrap the turning of the helix,
arc cos(pitch)), from the origin on: the tendon slides towards the muscle, as
when it pulls (concentric or held). Each segment end then pulls its body with
its own tension, so the joint torque per unit muscle force (the *effective*
moment arm) falls below ``-dl/dq`` more the more the path has turned before
the joint. The lengths and ``-dl/dq`` (tendon excursion, fibre velocity) do
not change. With no sheath friction none of this is computed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .path_kernel import _TWO

__all__ = ["PathGeometry", "Wrap", "PathSet", "segment_length", "wrapped_length", "path_length",
           "build_path_set", "lengths_and_gradients", "effective_gradients"]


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


def _cross_cols(r: np.ndarray, m: np.ndarray) -> np.ndarray:
    """r x m column by column: r (..., 3), m (..., 3, k) -> (..., 3, k); np.cross is slow here."""
    r0, r1, r2 = r[..., 0, None], r[..., 1, None], r[..., 2, None]
    m0, m1, m2 = m[..., 0, :], m[..., 1, :], m[..., 2, :]
    return np.stack([r1 * m2 - r2 * m1, r2 * m0 - r0 * m2, r0 * m1 - r1 * m0], axis=-2)


def segment_length(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(b - a))


def wrapped_length(a: np.ndarray, b: np.ndarray, centre: np.ndarray, axis: np.ndarray,
                   radius: float, side: np.ndarray) -> tuple[float, bool, np.ndarray, np.ndarray]:
    """Shortest path from ``a`` to ``b`` passing the cylinder on ``side`` (all in one frame).

    Returns (length, wrapped, t_a, t_b): t_a is the unit direction in which the
    path leaves ``a`` and t_b the one in which it arrives at ``b``, so that
    dl = t_b . db - t_a . da for end point motions relative to the cylinder.
    """
    return _wrap(a, b, centre, axis, radius, side)[:4]


def _wrap(a: np.ndarray, b: np.ndarray, centre: np.ndarray, axis: np.ndarray, radius: float,
          side: np.ndarray) -> tuple[float, bool, np.ndarray, np.ndarray, float]:
    """:func:`wrapped_length` and the angle [rad] the path turns on the cylinder (0 unwrapped)."""
    straight = b - a
    length = float(np.linalg.norm(straight))
    t_straight = straight / max(length, 1e-300)
    e3 = axis
    e1 = side - np.dot(side, e3) * e3
    n1 = np.linalg.norm(e1)
    if n1 < 1e-12:
        raise ValueError("the wrap side must not be parallel to the cylinder axis")
    e1 = e1 / n1
    e2 = np.array([e3[1] * e1[2] - e3[2] * e1[1], e3[2] * e1[0] - e3[0] * e1[2],
                   e3[0] * e1[1] - e3[1] * e1[0]])
    ra, rb = a - centre, b - centre
    pa = np.array([ra @ e1, ra @ e2])
    pb = np.array([rb @ e1, rb @ e2])
    da, db = float(np.hypot(pa[0], pa[1])), float(np.hypot(pb[0], pb[1]))
    if da <= radius or db <= radius:  # an end point inside the cylinder: no wrap (as OpenSim)
        return length, False, t_straight, t_straight, 0.0
    d = pb - pa
    dd = max(d @ d, 1e-300)
    cuts = np.hypot(*(pa + np.clip(-(pa @ d) / dd, 0.0, 1.0) * d)) < radius
    # OpenSim WrapCylinder with a quadrant: besides a cut, the path also wraps when both
    # ends lie on the inactive half, or when they straddle it and the line passes the axis
    # on the inactive half (the line cannot slip round the wrong side)
    near = pa - (pa @ d) / dd * d
    sa, sb = pa[0], pb[0]
    if sa >= 0 or sb >= 0:
        if not (cuts or ((sa < 0) != (sb < 0) and near[0] < 0)):
            return length, False, t_straight, t_straight, 0.0
    # tangent points for going round counter-clockwise (+1) or clockwise (-1) in (e1, e2);
    # keep the shorter arc whose midpoint is on the active (+e1, ``side``) half, else the
    # arc whose midpoint points most along ``side``
    phi_a, phi_b = np.arctan2(pa[1], pa[0]), np.arctan2(pb[1], pb[0])
    beta_a, beta_b = np.arccos(radius / da), np.arccos(radius / db)
    best = None
    for sense in (1.0, -1.0):
        ta = phi_a + sense * beta_a
        tb = phi_b - sense * beta_b
        arc = (sense * (tb - ta)) % (2 * np.pi)
        on_side = np.cos(ta + sense * 0.5 * arc)
        key = (on_side > 0, -arc if on_side > 0 else on_side)
        if best is None or key > best[0]:
            best = (key, arc, ta, tb)
    _, arc, ta, tb = best
    la, lb = np.sqrt(da ** 2 - radius ** 2), np.sqrt(db ** 2 - radius ** 2)
    plane = la + radius * arc + lb
    za, zb = ra @ e3, rb @ e3
    z_ta = za + (zb - za) * la / plane
    z_tb = za + (zb - za) * (la + radius * arc) / plane
    point_a = centre + radius * (np.cos(ta) * e1 + np.sin(ta) * e2) + z_ta * e3
    point_b = centre + radius * (np.cos(tb) * e1 + np.sin(tb) * e2) + z_tb * e3
    t_a = (point_a - a) / np.linalg.norm(point_a - a)
    t_b = (b - point_b) / np.linalg.norm(b - point_b)
    wrapped = float(np.hypot(plane, zb - za))
    # a geodesic on the cylinder is a helix at constant pitch: its tangent turns by arc cos(pitch)
    return wrapped, True, t_a, t_b, float(arc * plane / wrapped)


def path_length(path: PathGeometry, frame_placements: list) -> float:
    """Length of one path given the world placements ``oMf`` of all Pinocchio frames."""
    world = [frame_placements[f].act(p) for f, p in zip(path.frames, path.points)]
    lengths = [segment_length(a, b) for a, b in zip(world[:-1], world[1:])]
    for w in path.wraps:
        oMw = frame_placements[w.frame]
        centre = oMw.act(w.centre)
        axis = oMw.rotation @ w.axis
        side = oMw.rotation @ w.side
        lengths[w.segment], *_ = wrapped_length(world[w.segment], world[w.segment + 1], centre, axis,
                                               w.radius, side)
    return float(sum(lengths))


@dataclass(frozen=True)
class PathSet:
    """All muscles' paths flattened into arrays, for one vectorised pass per posture."""

    frames: tuple[int, ...]          # the distinct frame ids used; arrays below index into it
    point_frame: np.ndarray          # (P,) index into ``frames``
    point_local: np.ndarray          # (P, 3)
    seg_start: np.ndarray            # (S,) point index of each segment's start (end = start + 1)
    seg_muscle: np.ndarray           # (S,) muscle index
    wrapped: tuple                   # ((segment index, Wrap, frame index), ...)
    n_muscles: int
    #: per muscle the sheath friction coefficient mu [-]; None when every mu is 0 (the null)
    sheath_friction: np.ndarray | None = None
    #: the arrays above in the form of :func:`mbd.path_kernel.path_kernel` (derived)
    kernel_args: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        index = np.array([(s, fi) for s, _, fi in self.wrapped], dtype=np.int64).reshape(-1, 2)
        data = np.array([(*w.centre, *w.axis, *w.side, w.radius, w.radius ** 2) for _, w, _ in self.wrapped],
                        dtype=float).reshape(-1, 11)
        args = (np.ascontiguousarray(self.point_frame, dtype=np.int64),
                np.ascontiguousarray(self.point_local, dtype=float),
                np.ascontiguousarray(self.seg_start, dtype=np.int64),
                np.ascontiguousarray(self.seg_muscle, dtype=np.int64), int(self.n_muscles), index, data, _TWO)
        object.__setattr__(self, "kernel_args", args)


def build_path_set(paths: tuple[PathGeometry, ...], sheath_friction=None) -> PathSet:
    """Flatten ``paths``; ``sheath_friction`` (per path, optional) is kept only if one is > 0."""
    frames = sorted({f for p in paths for f in p.frames} | {w.frame for p in paths for w in p.wraps})
    fidx = {f: i for i, f in enumerate(frames)}
    pf, pl, ss, sm, wr = [], [], [], [], []
    for m, p in enumerate(paths):
        base = len(pf)
        pf += [fidx[f] for f in p.frames]
        pl += list(p.points)
        wraps = {w.segment: w for w in p.wraps}
        for k in range(len(p.frames) - 1):
            if k in wraps:
                wr.append((len(ss), wraps[k], fidx[wraps[k].frame]))
            ss.append(base + k)
            sm.append(m)
    mu = None if sheath_friction is None else np.asarray(sheath_friction, dtype=float)
    if mu is not None and mu.shape != (len(paths),):
        raise ValueError(f"sheath_friction needs one value per path ({len(paths)}), got {mu.shape}")
    return PathSet(frames=tuple(frames), point_frame=np.array(pf), point_local=np.array(pl),
                   seg_start=np.array(ss), seg_muscle=np.array(sm), wrapped=tuple(wr),
                   n_muscles=len(paths), sheath_friction=mu if mu is not None and np.any(mu > 0) else None)


def lengths_and_gradients(ps: PathSet, rot: np.ndarray, trans: np.ndarray,
                          jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (n,) and dl/dq (n, nq) of all paths, given per used frame its world rotation
    (F, 3, 3), origin (F, 3) and world-aligned Jacobian (F, 6, nq)."""
    return _lengths_and_gradients(ps, rot, trans, jac, None)[:2]


def effective_gradients(ps: PathSet, rot: np.ndarray, trans: np.ndarray,
                        jac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lengths (n,), dl/dq (n, nq) and the sheath-friction weighted gradient (n, nq).

    The last is sum over segment ends of (tension there / muscle force) times
    that end's part of dl/dq, so the joint torques of muscle forces f are
    ``-egrad.T @ f`` (the capstan model of the module docstring; equal to dl/dq
    with every mu 0). Arguments as :func:`lengths_and_gradients`. The numpy reference of
    :func:`mbd.path_kernel.effective_path_kernel`, which the models use.
    """
    mu = np.zeros(ps.n_muscles) if ps.sheath_friction is None else ps.sheath_friction
    ends: list = []
    lengths, grad, u, pj = _lengths_and_gradients(ps, rot, trans, jac, ends)
    n_seg = len(ps.seg_start)
    start, stop = ps.seg_start, ps.seg_start + 1
    leave, arrive = u.copy(), u.copy()          # directions at the segment's start and end
    g_start = -np.einsum("si,siq->sq", u, pj[start])
    g_stop = np.einsum("si,siq->sq", u, pj[stop])
    arc = np.zeros(n_seg)
    for s, t_a, t_b, ga, gb, turn in ends:
        leave[s], arrive[s], g_start[s], g_stop[s], arc[s] = t_a, t_b, ga, gb, turn
    # turning at each segment's start point (none at a muscle's origin)
    via = np.zeros(n_seg)
    inner = ps.seg_muscle[1:] == ps.seg_muscle[:-1]
    cos = np.einsum("si,si->s", arrive[:-1], leave[1:])
    via[1:] = np.where(inner, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)
    # angle turned from the origin to each segment's start (after its via point) and end
    total = np.cumsum(via + arc)
    first = np.flatnonzero(np.concatenate([[True], ~inner]))
    offset = (total - via - arc)[first][ps.seg_muscle]
    theta_stop = total - offset
    theta_start = theta_stop - arc
    m = mu[ps.seg_muscle]
    seg = (np.exp(-m * theta_start)[:, None] * g_start + np.exp(-m * theta_stop)[:, None] * g_stop)
    egrad = np.zeros_like(grad)
    np.add.at(egrad, ps.seg_muscle, seg)
    return lengths, grad, egrad


def _lengths_and_gradients(ps: PathSet, rot: np.ndarray, trans: np.ndarray, jac: np.ndarray,
                           ends: list | None):
    """(lengths, dl/dq, unit segment directions, point Jacobians); appends to ``ends`` (if given)
    per wrapped segment (index, t_a, t_b, start and end parts of its dl/dq, turning angle)."""
    R, o, J = rot[ps.point_frame], trans[ps.point_frame], jac[ps.point_frame]
    world = np.einsum("pij,pj->pi", R, ps.point_local) + o
    r = world - o
    jv, jw = J[:, :3], J[:, 3:]
    # J_p = J_v - [r]x J_w  (r x (J_w column) for each column)
    pj = jv - _cross_cols(r, jw)
    a, b = world[ps.seg_start], world[ps.seg_start + 1]
    d = b - a
    seg_len = np.linalg.norm(d, axis=1)
    u = d / np.maximum(seg_len, 1e-300)[:, None]
    seg_grad = np.einsum("si,siq->sq", u, pj[ps.seg_start + 1] - pj[ps.seg_start])
    for s, w, fi in ps.wrapped:
        Rw, ow = rot[fi], trans[fi]
        length, wrapped, t_a, t_b, turn = _wrap(a[s], b[s], Rw @ w.centre + ow, Rw @ w.axis,
                                                w.radius, Rw @ w.side)
        if not wrapped:
            continue
        jvw, jww = jac[fi, :3], jac[fi, 3:]
        ja_c = jvw - _cross_cols(a[s] - ow, jww)
        jb_c = jvw - _cross_cols(b[s] - ow, jww)
        k = ps.seg_start[s]
        seg_len[s] = length
        seg_grad[s] = t_b @ (pj[k + 1] - jb_c) - t_a @ (pj[k] - ja_c)
        if ends is not None:
            ends.append((s, t_a, t_b, -(t_a @ (pj[k] - ja_c)), t_b @ (pj[k + 1] - jb_c), turn))
    lengths = np.bincount(ps.seg_muscle, seg_len, minlength=ps.n_muscles)
    grad = np.zeros((ps.n_muscles, jac.shape[2]))
    np.add.at(grad, ps.seg_muscle, seg_grad)
    return lengths, grad, u, pj
