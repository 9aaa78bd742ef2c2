"""Compiled right-hand side of the free finger: chain kinematics, paths, muscles and joint torques.

Each right-hand side of :func:`mbd.forward.simulate_forward` used to cross into Pinocchio a dozen
times (joint Jacobians, frame placements, one frame Jacobian and placement per path frame)
and into four compiled kernels; the Python overhead of those calls cost more than the
arithmetic. Here one compiled call does it all but the articulated-body algorithm
(``pin.aba``, called once): the world placements of the joints and path frames of the
serial chain of revolute joints (Rodrigues' formula, as Pinocchio's
``JointModelRevoluteUnaligned``), the world-aligned frame Jacobians (column k: the joint's
world axis w_k and w_k x (p - p_k)), the paths (:func:`mbd.path_kernel.path_kernel`, or
:func:`mbd.path_kernel.effective_path_kernel` with sheath friction), the muscles
(:func:`mbd.muscle_kernel.muscle_rhs`) and tau = A^T f + passive (A: the effective moment
arms, R itself without sheath friction). The kinematics agree
with Pinocchio's to rounding (checked in the tests), not bit for bit, so the trajectories agree
with those of the Pinocchio-based right-hand side to the integrator's tolerance.

numba's on-disk cache notices a change of this file only, not of the kernels it calls from
:mod:`mbd.path_kernel`, :mod:`mbd.muscle_kernel` and :mod:`mbd.model`; so at import the
digest of those files is compared with the one stored beside the cache, and this module's
cached code is dropped when they changed (:func:`_drop_stale_cache`).
"""
from __future__ import annotations

import hashlib
import math
import os

import numba
import numpy as np
import pinocchio as pin

from . import model as _model_module, muscle_kernel as _muscle_module, path_kernel as _path_module
from .model import _passive_kernel
from .muscle_kernel import muscle_rhs
from .path_kernel import effective_path_kernel, path_kernel

__all__ = ["chain_arrays", "chain_frames", "forward_rhs", "pack_model", "packed_rhs", "packed_rhs_rows"]


def chain_arrays(model) -> tuple:
    """(joint parents, joint data, frame joints, frame data) of the model's serial chain.

    Joint data rows: placement in the parent joint (rotation, 9, translation, 3), unit axis (3),
    coordinate index; frame data rows: placement in its joint (rotation, translation). Parent
    or frame joint -1 is the fixed world (the metacarpal).
    """
    pm = model.pin_model
    parents, joints = [], []
    for i in range(1, pm.njoints):
        jm = pm.joints[i].extract()
        if not isinstance(jm, pin.JointModelRevoluteUnaligned):
            raise ValueError(f"joint {pm.names[i]}: the compiled chain handles revolute joints only")
        M = pm.jointPlacements[i]
        parents.append(pm.parents[i] - 1)
        joints.append((*M.rotation.ravel(), *M.translation, *jm.axis, jm.idx_q))
    frames, fjoint = [], []
    for f in model.path_set.frames:
        fr = pm.frames[f]
        fjoint.append(fr.parentJoint - 1)
        frames.append((*fr.placement.rotation.ravel(), *fr.placement.translation))
    return (np.array(parents, dtype=np.int64), np.array(joints, dtype=float).reshape(-1, 16),
            np.array(fjoint, dtype=np.int64), np.array(frames, dtype=float).reshape(-1, 12))


@numba.njit(cache=True)
def _mm(A, B):
    C = np.empty((3, 3))
    for r in range(3):
        for k in range(3):
            C[r, k] = A[r, 0] * B[0, k] + A[r, 1] * B[1, k] + A[r, 2] * B[2, k]
    return C


@numba.njit(cache=True)
def _mv(A, x):
    return np.array([A[0, 0] * x[0] + A[0, 1] * x[1] + A[0, 2] * x[2], A[1, 0] * x[0] + A[1, 1] * x[1] + A[1, 2] * x[2],
                     A[2, 0] * x[0] + A[2, 1] * x[1] + A[2, 2] * x[2]])


@numba.njit(cache=True)
def chain_frames(q, jparent, jdata, fjoint, fdata):
    """World placements (F, 4, 4) and world-aligned Jacobians (F, 6, nq) of the path frames."""
    nj, nf, nq = jparent.size, fjoint.size, q.size
    oR = np.zeros((nj, 3, 3))
    op = np.zeros((nj, 3))
    w = np.zeros((nj, 3))
    for i in range(nj):
        R0 = jdata[i, 0:9].reshape(3, 3)
        p0 = jdata[i, 9:12]
        ax = jdata[i, 12:15]
        qi = q[int(jdata[i, 15])]
        c, s = math.cos(qi), math.sin(qi)
        Rj = np.empty((3, 3))
        for r in range(3):
            for k in range(3):
                Rj[r, k] = (1.0 - c) * ax[r] * ax[k] + (c if r == k else 0.0)
        Rj[0, 1] -= s * ax[2]
        Rj[0, 2] += s * ax[1]
        Rj[1, 0] += s * ax[2]
        Rj[1, 2] -= s * ax[0]
        Rj[2, 0] -= s * ax[1]
        Rj[2, 1] += s * ax[0]
        if jparent[i] < 0:
            Rp = np.eye(3)
            pp = np.zeros(3)
        else:
            Rp = oR[jparent[i]]
            pp = op[jparent[i]]
        RpR0 = _mm(Rp, R0)
        oR[i] = _mm(RpR0, Rj)
        op[i] = pp + _mv(Rp, p0)
        w[i] = _mv(RpR0, ax)
    H = np.zeros((nf, 4, 4))
    jac = np.zeros((nf, 6, nq))
    for f in range(nf):
        j = fjoint[f]
        Rf = fdata[f, 0:9].reshape(3, 3)
        pf = fdata[f, 9:12]
        if j < 0:
            H[f, :3, :3] = Rf
            H[f, :3, 3] = pf
        else:
            H[f, :3, :3] = _mm(oR[j], Rf)
            H[f, :3, 3] = op[j] + _mv(oR[j], pf)
        H[f, 3, 3] = 1.0
        k = j
        while k >= 0:
            col = int(jdata[k, 15])
            d = H[f, :3, 3] - op[k]
            jac[f, 0, col] = w[k, 1] * d[2] - w[k, 2] * d[1]
            jac[f, 1, col] = w[k, 2] * d[0] - w[k, 0] * d[2]
            jac[f, 2, col] = w[k, 0] * d[1] - w[k, 1] * d[0]
            jac[f, 3, col] = w[k, 0]
            jac[f, 4, col] = w[k, 1]
            jac[f, 5, col] = w[k, 2]
            k = jparent[k]
    return H, jac


@numba.njit(cache=True)
def forward_rhs(q, v, a, lm, excitation, prescribed, prescribed_force, acting, torque_mask, tau_extra,
                chain, paths, consts, curves, passive_table, mu):
    """(da/dt, dl_M/dt, tendon forces, joint torques, lengths, moment arms R, effective arms A)
    at one state.

    ``chain``: :func:`chain_arrays`; ``paths``: :attr:`mbd.path.PathSet.kernel_args`;
    ``consts``, ``curves``: :class:`mbd.muscle.MuscleSet`'s kernel data; ``tau_extra``: joint
    torques added to the muscles' and the passive ones (friction, ligament, external); ``mu``:
    per muscle the sheath friction coefficient (all 0: A is R, the same array).
    """
    jparent, jdata, fjoint, fdata = chain
    H, jac = chain_frames(q, jparent, jdata, fjoint, fdata)
    point_frame, point_local, seg_start, seg_muscle, n_muscles, wrap_index, wrap_data, two = paths
    capstan = np.any(mu > 0.0)
    if capstan:
        lengths, grad, egrad = effective_path_kernel(H, jac, point_frame, point_local, seg_start, seg_muscle,
                                                     n_muscles, wrap_index, wrap_data, two, mu)
    else:
        _, lengths, grad = path_kernel(H, jac, point_frame, point_local, seg_start, seg_muscle, n_muscles,
                                       wrap_index, wrap_data, two, 1)
        egrad = grad
    n, nq = lengths.size, q.size
    vmt = np.zeros(n)
    for i in range(n):
        for k in range(nq):
            vmt[i] += grad[i, k] * v[k]
    dadt, dlm, force = muscle_rhs(consts, curves, excitation, a, lm, lengths, vmt, prescribed,
                                  prescribed_force, acting)
    tau = _passive_kernel(passive_table, q, v)
    for k in range(nq):
        s = tau_extra[k]
        for i in range(n):
            s -= egrad[i, k] * force[i] * torque_mask[i]
        tau[k] += s
    R = -grad
    return dadt, dlm, force, tau, lengths, R, -egrad if capstan else R



#: the float arrays of :func:`pack_model`, in order, with their number of dimensions
_FLOATS = (("jdata", 2), ("fdata", 2), ("point_local", 2), ("wrap_data", 2), ("two", 1), ("consts", 2),
           ("scalars", 1), ("c", 3), ("d", 3), ("p", 2), ("passive", 2), ("mu", 1))
_INTS = (("jparent", 1), ("fjoint", 1), ("point_frame", 1), ("seg_start", 1), ("seg_muscle", 1), ("wrap_index", 2))


def pack_model(model) -> tuple[np.ndarray, np.ndarray]:
    """The constant arrays of :func:`forward_rhs` in one float and one int array (each array
    passed to a compiled function costs ~0.3 us per call; there are 17). The int array starts
    with a header: per array its offset and three dimensions."""
    jparent, jdata, fjoint, fdata = chain_arrays(model)
    ps = model.path_set
    point_frame, point_local, seg_start, seg_muscle, n_muscles, wrap_index, wrap_data, two = ps.kernel_args
    (consts, scalars), (c, d, p) = model.muscles.kernel_consts, model.muscles.kernel_curves
    mu = np.zeros(n_muscles) if ps.sheath_friction is None else ps.sheath_friction
    floats = (jdata, fdata, point_local, wrap_data, two, consts, scalars, c, d, p, model.passive_table, mu)
    ints = (jparent, fjoint, point_frame, seg_start, seg_muscle, wrap_index)
    header_len = 4 * (len(floats) + len(ints)) + 1
    header, fparts, iparts = [], [], []
    offset = 0
    for x in floats:
        header += [offset, *(list(x.shape) + [1, 1])[:3]]
        fparts.append(np.ravel(x).astype(float))
        offset += x.size
    offset = header_len
    for x in ints:
        header += [offset, *(list(x.shape) + [1, 1])[:3]]
        iparts.append(np.ravel(x).astype(np.int64))
        offset += x.size
    header.append(n_muscles)
    return (np.concatenate(fparts), np.concatenate([np.array(header, dtype=np.int64), *iparts]))


@numba.njit(cache=True)
def _f(fb, ib, k):
    o, a, b, c = ib[4 * k], ib[4 * k + 1], ib[4 * k + 2], ib[4 * k + 3]
    return fb[o:o + a * b * c], a, b, c


@numba.njit(cache=True)
def _i(ib, k):
    k = k + len(_FLOATS)
    o, a, b = ib[4 * k], ib[4 * k + 1], ib[4 * k + 2]
    return ib[o:o + a * b], a, b


@numba.njit(cache=True)
def _unpack(fb, ib):
    """The arrays of :func:`pack_model` as :func:`forward_rhs` takes them: (chain, paths, consts,
    curves, passive table, mu)."""
    n_f = len(_FLOATS)
    x, a0, a1, _ = _f(fb, ib, 0)
    jdata = x.reshape(a0, a1)
    x, a0, a1, _ = _f(fb, ib, 1)
    fdata = x.reshape(a0, a1)
    x, a0, a1, _ = _f(fb, ib, 2)
    point_local = x.reshape(a0, a1)
    x, a0, a1, _ = _f(fb, ib, 3)
    wrap_data = x.reshape(a0, a1)
    two = _f(fb, ib, 4)[0]
    x, a0, a1, _ = _f(fb, ib, 5)
    consts = x.reshape(a0, a1)
    scalars = _f(fb, ib, 6)[0]
    x, a0, a1, a2 = _f(fb, ib, 7)
    c = x.reshape(a0, a1, a2)
    x, a0, a1, a2 = _f(fb, ib, 8)
    d = x.reshape(a0, a1, a2)
    x, a0, a1, _ = _f(fb, ib, 9)
    p = x.reshape(a0, a1)
    x, a0, a1, _ = _f(fb, ib, 10)
    passive = x.reshape(a0, a1)
    mu = _f(fb, ib, 11)[0]
    jparent = _i(ib, 0)[0]
    fjoint = _i(ib, 1)[0]
    point_frame = _i(ib, 2)[0]
    seg_start = _i(ib, 3)[0]
    seg_muscle = _i(ib, 4)[0]
    xi, b0, b1 = _i(ib, 5)
    wrap_index = xi.reshape(b0, b1)
    n = ib[4 * (n_f + len(_INTS))]
    return ((jparent, jdata, fjoint, fdata), (point_frame, point_local, seg_start, seg_muscle, n, wrap_index,
                                              wrap_data, two), (consts, scalars), (c, d, p), passive, mu)


@numba.njit(cache=True)
def _packed_row(y, nq, excitation, prescribed_force, tau_extra, flags, model):
    chain, paths, consts, curves, passive, mu = model
    n = paths[4]
    q, v, a, lm = y[:nq], y[nq:2 * nq], y[2 * nq:2 * nq + n], y[2 * nq + n:]
    dadt, dlm, force, tau, lengths, R, A = forward_rhs(
        q, v, a, lm, excitation, flags[0] != 0.0, prescribed_force, flags[1] != 0.0, flags[2], tau_extra,
        chain, paths, consts, curves, passive, mu)
    ydot = np.zeros(y.size)
    ydot[:nq] = v
    ydot[2 * nq:2 * nq + n] = dadt
    ydot[2 * nq + n:] = dlm
    return ydot, force, tau, lengths, R, A


@numba.njit(cache=True)
def packed_rhs(y, nq, excitation, prescribed_force, tau_extra, flags, fb, ib):
    """:func:`forward_rhs` on the state y = [q, v, a, l_M] with the arrays of :func:`pack_model`;
    ``flags`` rows: prescribed, acting, torque mask (as floats). Returns (dy/dt with the
    accelerations left at zero, forces, joint torques, lengths, moment arms, effective arms)."""
    return _packed_row(y, nq, excitation, prescribed_force, tau_extra, flags, _unpack(fb, ib))


@numba.njit(cache=True)
def packed_rhs_rows(Y, nq, excitation, prescribed_force, tau_extra, flags, fb, ib):
    """:func:`packed_rhs` at each row of Y (rows of ``excitation``, ``prescribed_force`` and
    ``tau_extra`` go with them) in one call: (dy/dt rows, force rows, torque rows) and the
    lengths, moment arms and effective arms of the first row. Each row's numbers are
    :func:`packed_rhs`'s."""
    model = _unpack(fb, ib)
    m = Y.shape[0]
    n = model[1][4]
    DY = np.zeros((m, Y.shape[1]))
    F = np.zeros((m, n))
    TAU = np.zeros((m, nq))
    ydot, force, tau, lengths, R, A = _packed_row(Y[0], nq, excitation[0], prescribed_force[0], tau_extra[0],
                                                  flags, model)
    DY[0], F[0], TAU[0] = ydot, force, tau
    for r in range(1, m):
        ydot_r, force_r, tau_r, _, _, _ = _packed_row(Y[r], nq, excitation[r], prescribed_force[r], tau_extra[r],
                                                      flags, model)
        DY[r], F[r], TAU[r] = ydot_r, force_r, tau_r
    return DY, F, TAU, lengths, R, A


def _drop_stale_cache() -> None:
    """Flush the cached code of this module's kernels when a kernel they call has changed."""
    digest = hashlib.sha256()
    for module in (_path_module, _muscle_module, _model_module):
        with open(module.__file__, "rb") as fh:
            digest.update(fh.read())
    dispatchers = (chain_frames, forward_rhs, packed_rhs, packed_rhs_rows, _packed_row, _unpack, _f, _i, _mm, _mv)
    cache = getattr(packed_rhs, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    if path is None:
        return
    stamp = os.path.join(path, "forward_kernel.dependencies")
    try:
        with open(stamp, encoding="ascii") as fh:
            if fh.read() == digest.hexdigest():
                return
    except OSError:
        pass
    for dispatcher in dispatchers:
        dispatcher._cache.flush()
    try:
        with open(stamp, "w", encoding="ascii") as fh:
            fh.write(digest.hexdigest())
    except OSError:   # a read-only cache: the flushed code is recompiled in every process
        pass


_drop_stale_cache()
