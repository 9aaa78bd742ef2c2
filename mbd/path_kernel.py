"""Compiled (numba) evaluation of all musculotendon paths at one posture.

The same rules as :mod:`mbd.path` (straight segments, cylinder wraps with a quadrant), for
all muscles in one call, giving in one pass

* the lengths as :func:`mbd.path.path_length` computes them (``mt_lengths``),
* the lengths and ``dl/dq`` as :func:`mbd.path.lengths_and_gradients` computes them,

and (:func:`effective_path_kernel`) the sheath-friction weighted gradient of
:func:`mbd.path.effective_gradients`, which sums the segment ends in another order and so
agrees to rounding (1e-12 relative, tested), not bit for bit.

The two length computations of :mod:`mbd.path` differ in the last bit (Pinocchio's
``SE3.act`` for the via points in one, an ``einsum`` in the other), and both are kept
here exactly: every operation of the numpy code is repeated in the same order, with the
same rounding, so the results are bit for bit those of :mod:`mbd.path` (checked in the
tests on random postures). The orders were measured on the numpy and Pinocchio builds in
use: ``einsum("pij,pj->pi")`` sums (x0 + x2) + x1; a 3x3 ``matmul`` with a vector is
fma(r2, p2, fma(r0, p0, r1 p1)) for a C-ordered matrix and ((x0 + x1) + x2) for a Fortran-ordered
one (Pinocchio's rotations); ``SE3.act`` sums ((x0 + x1) + x2) in rows 0 and 1 and
(x0 + (x1 + x2)) in row 2 before adding the translation; 1-D dots and norms sum in order;
a Python float's ``** 2`` is libm's ``pow``. Should a build change any of these, the
bit-identity test fails and names it; the results stay correct to rounding.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

__all__ = ["path_kernel", "effective_path_kernel"]

_TWO = np.array([2.0])   # a run-time exponent: libm pow(x, 2.0), which LLVM would fold to x * x


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c with one rounding (as the BLAS kernels of numpy's matmul): ``llvm.fma``."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [dbl], ir.FunctionType(dbl, [dbl, dbl, dbl]))
        return builder.call(fn, args)
    return sig, codegen


@numba.njit(cache=True)
def _matvec(R, p, out):
    """``R @ p`` of numpy for a 3x3 matrix and a 3-vector."""
    for i in range(3):
        out[i] = _fma(R[i, 2], p[2], _fma(R[i, 0], p[0], R[i, 1] * p[1]))


@numba.njit(cache=True)
def _matvec_seq(R, p, out):
    """``R @ p`` of numpy for a Fortran-ordered 3x3 matrix (a Pinocchio rotation) and a 3-vector."""
    for i in range(3):
        out[i] = (R[i, 0] * p[0] + R[i, 1] * p[1]) + R[i, 2] * p[2]


@numba.njit(cache=True)
def _se3_act(R, t, p, out):
    """Pinocchio's ``SE3.act(p)`` = R p + t with Eigen's summation order."""
    out[0] = ((R[0, 0] * p[0] + R[0, 1] * p[1]) + R[0, 2] * p[2]) + t[0]
    out[1] = ((R[1, 0] * p[0] + R[1, 1] * p[1]) + R[1, 2] * p[2]) + t[1]
    out[2] = (R[2, 0] * p[0] + (R[2, 1] * p[1] + R[2, 2] * p[2])) + t[2]


@numba.njit(cache=True)
def _norm3s(a0, a1, a2):
    return math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)


@numba.njit(cache=True)
def _dot3s(a0, a1, a2, b0, b1, b2):
    return (a0 * b0 + a1 * b1) + a2 * b2


@numba.njit(cache=True)
def _dot_difference(u0, u1, u2, A, B, q):
    """u . (A[:, q] - B[:, q]) in the summation order of :func:`_dot3s`."""
    return _dot3s(u0, u1, u2, A[0, q] - B[0, q], A[1, q] - B[1, q], A[2, q] - B[2, q])


@numba.njit(cache=True)
def _wrap(a, b, centre, e3, radius, rad2, side, two, t_a, t_b):
    """:func:`mbd.path._wrap`, operation for operation (scalars instead of small arrays). Writes
    the directions into t_a, t_b; returns (length, wrapped, turning angle)."""
    s0, s1, s2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    length = math.sqrt((s0 * s0 + s1 * s1) + s2 * s2)
    den = max(length, 1e-300)
    t_a[0], t_a[1], t_a[2] = s0 / den, s1 / den, s2 / den
    t_b[0], t_b[1], t_b[2] = t_a[0], t_a[1], t_a[2]
    z0, z1, z2 = e3[0], e3[1], e3[2]
    sd = _dot3s(side[0], side[1], side[2], z0, z1, z2)
    x0, x1, x2 = side[0] - sd * z0, side[1] - sd * z1, side[2] - sd * z2
    n1 = math.sqrt((x0 * x0 + x1 * x1) + x2 * x2)
    if n1 < 1e-12:
        raise ValueError("the wrap side must not be parallel to the cylinder axis")
    x0, x1, x2 = x0 / n1, x1 / n1, x2 / n1
    y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
    ra0, ra1, ra2 = a[0] - centre[0], a[1] - centre[1], a[2] - centre[2]
    rb0, rb1, rb2 = b[0] - centre[0], b[1] - centre[1], b[2] - centre[2]
    pa0, pa1 = _dot3s(ra0, ra1, ra2, x0, x1, x2), _dot3s(ra0, ra1, ra2, y0, y1, y2)
    pb0, pb1 = _dot3s(rb0, rb1, rb2, x0, x1, x2), _dot3s(rb0, rb1, rb2, y0, y1, y2)
    da, db = math.hypot(pa0, pa1), math.hypot(pb0, pb1)
    if da <= radius or db <= radius:
        return length, False, 0.0
    d0, d1 = pb0 - pa0, pb1 - pa1
    dd = max(d0 * d0 + d1 * d1, 1e-300)
    pad = pa0 * d0 + pa1 * d1
    c = min(max(-pad / dd, 0.0), 1.0)
    cuts = math.hypot(pa0 + c * d0, pa1 + c * d1) < radius
    near0 = pa0 - pad / dd * d0
    if pa0 >= 0 or pb0 >= 0:
        if not (cuts or ((pa0 < 0) != (pb0 < 0) and near0 < 0)):
            return length, False, 0.0
    phi_a, phi_b = math.atan2(pa1, pa0), math.atan2(pb1, pb0)
    beta_a, beta_b = math.acos(radius / da), math.acos(radius / db)
    two_pi = 2 * np.pi
    best_k0, best_k1, arc, ta, tb = False, 0.0, 0.0, 0.0, 0.0
    for k in range(2):
        sense = 1.0 if k == 0 else -1.0
        ta_s = phi_a + sense * beta_a
        tb_s = phi_b - sense * beta_b
        arc_s = (sense * (tb_s - ta_s)) % two_pi
        on_side = math.cos(ta_s + sense * 0.5 * arc_s)
        k0 = on_side > 0
        k1 = -arc_s if k0 else on_side
        # the tuple comparison (k0, k1) > best of the numpy code
        if k == 0 or (k0 and not best_k0) or (k0 == best_k0 and k1 > best_k1):
            best_k0, best_k1, arc, ta, tb = k0, k1, arc_s, ta_s, tb_s
    la = math.sqrt(math.pow(da, two[0]) - rad2)
    lb = math.sqrt(math.pow(db, two[0]) - rad2)
    plane = la + radius * arc + lb
    za, zb = _dot3s(ra0, ra1, ra2, z0, z1, z2), _dot3s(rb0, rb1, rb2, z0, z1, z2)
    z_ta = za + (zb - za) * la / plane
    z_tb = za + (zb - za) * (la + radius * arc) / plane
    ca, sa, cb, sb = math.cos(ta), math.sin(ta), math.cos(tb), math.sin(tb)
    ua0 = ((centre[0] + radius * (ca * x0 + sa * y0)) + z_ta * z0) - a[0]
    ua1 = ((centre[1] + radius * (ca * x1 + sa * y1)) + z_ta * z1) - a[1]
    ua2 = ((centre[2] + radius * (ca * x2 + sa * y2)) + z_ta * z2) - a[2]
    ub0 = b[0] - ((centre[0] + radius * (cb * x0 + sb * y0)) + z_tb * z0)
    ub1 = b[1] - ((centre[1] + radius * (cb * x1 + sb * y1)) + z_tb * z1)
    ub2 = b[2] - ((centre[2] + radius * (cb * x2 + sb * y2)) + z_tb * z2)
    na = math.sqrt((ua0 * ua0 + ua1 * ua1) + ua2 * ua2)
    nb = math.sqrt((ub0 * ub0 + ub1 * ub1) + ub2 * ub2)
    t_a[0], t_a[1], t_a[2] = ua0 / na, ua1 / na, ua2 / na
    t_b[0], t_b[1], t_b[2] = ub0 / nb, ub1 / nb, ub2 / nb
    wrapped = math.hypot(plane, zb - za)
    return wrapped, True, arc * plane / wrapped


@numba.njit(cache=True)
def _point_jacobian(jac_f, r, out):
    """J_v - r x J_w for a point at offset r from the frame origin (``mbd.path._cross_cols``)."""
    nq = jac_f.shape[1]
    for k in range(nq):
        m0, m1, m2 = jac_f[3, k], jac_f[4, k], jac_f[5, k]
        out[0, k] = jac_f[0, k] - (r[1] * m2 - r[2] * m1)
        out[1, k] = jac_f[1, k] - (r[2] * m0 - r[0] * m2)
        out[2, k] = jac_f[2, k] - (r[0] * m1 - r[1] * m0)


@numba.njit(cache=True)
def path_kernel(placements, jac, point_frame, point_local, seg_start, seg_muscle, n_muscles,
                wrap_index, wrap_data, two, mode):
    """Lengths as ``mt_lengths`` (n,), and as ``lengths_and_gradients`` (n,) with ``dl/dq`` (n, nq).

    ``placements`` (F, 4, 4) and ``jac`` (F, 6, nq): per used frame its world placement
    (homogeneous matrix) and world-aligned Jacobian (as :func:`mbd.model._path_frames`); the
    rest is the flattened :class:`mbd.path.PathSet` (:attr:`mbd.path.PathSet.kernel_args`): per
    wrap its segment and frame index, and its centre, axis, side, radius and radius ** 2.
    ``mode``: 0 the ``mt_lengths`` only, 1 the ``lengths_and_gradients`` only (the other
    result left at zero), 2 both.
    """
    len_act, len_ein, seg_grad, _ = _segments(placements, jac, point_frame, point_local, seg_start, wrap_index,
                                              wrap_data, two, mode != 1, mode != 0, False)
    return _sum_by_muscle(len_act, len_ein, seg_grad, seg_muscle, n_muscles, mode != 1, mode != 0)


@numba.njit(cache=True)
def effective_path_kernel(placements, jac, point_frame, point_local, seg_start, seg_muscle, n_muscles,
                          wrap_index, wrap_data, two, mu):
    """Lengths (n,), ``dl/dq`` (n, nq) as :func:`path_kernel` mode 1, and the sheath-friction
    weighted gradient (n, nq) of :func:`mbd.path.effective_gradients` for the per-muscle
    coefficients ``mu`` (n,): the capstan tension ratio exp(-mu theta) at each segment end, theta
    the angle turned from the origin (via points and wraps). The joint torques of muscle forces f
    are ``-egrad.T @ f``. Arguments otherwise as :func:`path_kernel`."""
    _, len_ein, seg_grad, ends = _segments(placements, jac, point_frame, point_local, seg_start, wrap_index,
                                           wrap_data, two, False, True, True)
    _, lengths, grad = _sum_by_muscle(len_ein, len_ein, seg_grad, seg_muscle, n_muscles, False, True)
    leave, arrive, g_start, g_stop, arc = ends
    nq = jac.shape[2]
    egrad = np.zeros((n_muscles, nq))
    theta = 0.0
    for s in range(seg_start.size):
        m = seg_muscle[s]
        if s > 0 and seg_muscle[s - 1] == m:     # the turn at this segment's via point
            c = _dot3s(arrive[s - 1, 0], arrive[s - 1, 1], arrive[s - 1, 2], leave[s, 0], leave[s, 1], leave[s, 2])
            theta += math.acos(min(max(c, -1.0), 1.0))
        else:                                     # a muscle's origin
            theta = 0.0
        w_start = math.exp(-mu[m] * theta)
        theta += arc[s]
        w_stop = math.exp(-mu[m] * theta)
        for q in range(nq):
            egrad[m, q] += w_start * g_start[s, q] + w_stop * g_stop[s, q]
    return lengths, grad, egrad


@numba.njit(cache=True)
def _sum_by_muscle(len_act, len_ein, seg_grad, seg_muscle, n_muscles, with_lengths, with_gradient):
    """Per-muscle sums of the segment lengths (both conventions) and gradients, in segment order."""
    nq = seg_grad.shape[1]
    lengths_mt = np.zeros(n_muscles)
    lengths = np.zeros(n_muscles)
    grad = np.zeros((n_muscles, nq))
    for s in range(seg_muscle.size):
        m = seg_muscle[s]
        if with_lengths:
            lengths_mt[m] = lengths_mt[m] + len_act[s]
        if with_gradient:
            lengths[m] = lengths[m] + len_ein[s]
            for q in range(nq):
                grad[m, q] = grad[m, q] + seg_grad[s, q]
    return lengths_mt, lengths, grad


@numba.njit(cache=True)
def _segments(placements, jac, point_frame, point_local, seg_start, wrap_index, wrap_data, two,
              with_lengths, with_gradient, keep_ends):
    """Per segment: the length of ``mt_lengths`` and that of ``lengths_and_gradients`` with its
    ``dl/dq``; with ``keep_ends`` also (leaving and arriving directions, the start and end
    parts of ``dl/dq``, the wrap's turning angle), else those arrays are empty."""
    rot = placements[:, :3, :3]
    trans = placements[:, :3, 3]
    n_pts, nq = point_frame.size, jac.shape[2]
    world_act = np.empty((n_pts, 3))        # SE3.act (path_length)
    world_ein = np.empty((n_pts, 3))        # einsum + origin (lengths_and_gradients)
    pj = np.empty((n_pts, 3, nq))
    r = np.empty(3)
    for p in range(n_pts):
        f = point_frame[p]
        R, o, loc = rot[f], trans[f], point_local[p]
        if with_lengths:
            _se3_act(R, o, loc, world_act[p])
        if with_gradient:
            for i in range(3):
                world_ein[p, i] = ((R[i, 0] * loc[0] + R[i, 2] * loc[2]) + R[i, 1] * loc[1]) + o[i]
                r[i] = world_ein[p, i] - o[i]
            _point_jacobian(jac[f], r, pj[p])
    n_seg = seg_start.size
    n_end = n_seg if keep_ends else 0
    leave, arrive = np.zeros((n_end, 3)), np.zeros((n_end, 3))
    g_start, g_stop, arc = np.zeros((n_end, nq)), np.zeros((n_end, nq)), np.zeros(n_end)
    len_act = np.empty(n_seg)
    len_ein = np.empty(n_seg)
    seg_grad = np.zeros((n_seg, nq))
    for s in range(n_seg):
        k = seg_start[s]
        if with_lengths:
            len_act[s] = _norm3s(world_act[k + 1, 0] - world_act[k, 0], world_act[k + 1, 1] - world_act[k, 1],
                                 world_act[k + 1, 2] - world_act[k, 2])
        if with_gradient:
            d0, d1, d2 = (world_ein[k + 1, 0] - world_ein[k, 0], world_ein[k + 1, 1] - world_ein[k, 1],
                          world_ein[k + 1, 2] - world_ein[k, 2])
            len_ein[s] = _norm3s(d0, d1, d2)
            den = max(len_ein[s], 1e-300)
            u0, u1, u2 = d0 / den, d1 / den, d2 / den
            for q in range(nq):
                seg_grad[s, q] = _dot_difference(u0, u1, u2, pj[k + 1], pj[k], q)
            if keep_ends:
                leave[s, 0], leave[s, 1], leave[s, 2] = u0, u1, u2
                arrive[s, 0], arrive[s, 1], arrive[s, 2] = u0, u1, u2
                for q in range(nq):
                    g_start[s, q] = -_dot3s(u0, u1, u2, pj[k, 0, q], pj[k, 1, q], pj[k, 2, q])
                    g_stop[s, q] = _dot3s(u0, u1, u2, pj[k + 1, 0, q], pj[k + 1, 1, q], pj[k + 1, 2, q])
    centre = np.empty(3)
    axis = np.empty(3)
    side = np.empty(3)
    t_a = np.empty(3)
    t_b = np.empty(3)
    jc = np.empty((3, nq))
    for w in range(wrap_index.shape[0]):
        s, f = wrap_index[w, 0], wrap_index[w, 1]
        k = seg_start[s]
        R, o = rot[f], trans[f]
        wrap_centre, wrap_axis, wrap_side = wrap_data[w, 0:3], wrap_data[w, 3:6], wrap_data[w, 6:9]
        radius, rad2 = wrap_data[w, 9], wrap_data[w, 10]
        if with_lengths:
            # path_length: centre by SE3.act, axis and side by numpy matmul on Pinocchio's rotation
            _se3_act(R, o, wrap_centre, centre)
            _matvec_seq(R, wrap_axis, axis)
            _matvec_seq(R, wrap_side, side)
            length, wrapped, _ = _wrap(world_act[k], world_act[k + 1], centre, axis, radius, rad2,
                                       side, two, t_a, t_b)
            len_act[s] = length
        if not with_gradient:
            continue
        # lengths_and_gradients: centre, axis and side by matmul on the stacked (C-ordered) rotation
        _matvec(R, wrap_axis, axis)
        _matvec(R, wrap_side, side)
        _matvec(R, wrap_centre, centre)
        for i in range(3):
            centre[i] = centre[i] + o[i]
        a, b = world_ein[k], world_ein[k + 1]
        length, wrapped, turn = _wrap(a, b, centre, axis, radius, rad2, side, two, t_a, t_b)
        if not wrapped:
            continue
        len_ein[s] = length
        for i in range(3):
            r[i] = b[i] - o[i]
        _point_jacobian(jac[f], r, jc)
        for q in range(nq):
            seg_grad[s, q] = _dot_difference(t_b[0], t_b[1], t_b[2], pj[k + 1], jc, q)
            if keep_ends:
                g_stop[s, q] = seg_grad[s, q]
        for i in range(3):
            r[i] = a[i] - o[i]
        _point_jacobian(jac[f], r, jc)
        for q in range(nq):
            part = _dot_difference(t_a[0], t_a[1], t_a[2], pj[k], jc, q)
            seg_grad[s, q] = seg_grad[s, q] - part
            if keep_ends:
                g_start[s, q] = -part
        if keep_ends:
            for i in range(3):
                leave[s, i], arrive[s, i] = t_a[i], t_b[i]
            arc[s] = turn
    return len_act, len_ein, seg_grad, (leave, arrive, g_start, g_stop, arc)
