"""Free forward dynamics of the finger under muscle excitations or prescribed tendon forces.

State: joint angles q, velocities v, activations a and fibre lengths l_M.
Each right-hand side evaluates the paths (lengths and moment arms R) at q,
the muscles (tendon forces f, fibre velocities from -R v), the joint torques
tau = A^T f + passive + external (A: effective moment arms, = R unless sheath
friction is on; passive includes joint friction and the ligament when on), and
the accelerations with Pinocchio's ``aba``. Finger dynamics are
stiff (light distal segments, stiff tendons), so a stiff scipy integrator is used, with a
structured Jacobian (:func:`_structured_jacobian`). Everything but ``aba`` is one compiled
call (:mod:`mbd.forward_kernel`), sheath friction included.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .drives import resolve_drives
from .forward_kernel import pack_model, packed_rhs, packed_rhs_rows
from .friction import friction_torques
from .isometric import muscle_dynamics
from .ligaments import orl_torques
from .model import FingerData, FingerModel, lengths_and_effective_arms, mt_lengths, passive_joint_torques
from .muscle import equilibrium_fiber_length

__all__ = ["ForwardResult", "simulate_forward"]

log = logging.getLogger(__name__)


@dataclass
class ForwardResult:
    t: np.ndarray
    q: np.ndarray            # (T, nq)
    v: np.ndarray            # (T, nq)
    activation: np.ndarray   # (T, n)
    fiber_length: np.ndarray  # (T, n)
    force: np.ndarray        # (T, n)
    success: bool
    message: str
    info: dict = field(default_factory=dict)


def simulate_forward(model: FingerModel, data: FingerData, q0: np.ndarray, drives_cfg: dict, *,
                     duration: float, external_torque: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
                     | None = None, undriven_act: bool = True, v0: np.ndarray | None = None,
                     initial_activation: np.ndarray | None = None,
                     initial_fiber_length: np.ndarray | None = None, t0: float = 0.0,
                     replace_muscles: tuple[str, ...] = (), jacobian: str = "structured",
                     rhs: str = "compiled", rtol: float | None = None,
                     atol: float | None = None) -> ForwardResult:
    """Integrate the free finger from ``q0`` (at rest unless ``v0``) over [t0, t0 + duration].

    ``external_torque(t, q, v)`` adds joint torques [N m] (for example the FE
    model's apparatus moments in a cosimulation window). ``replace_muscles``
    keep their dynamics and forces (the cosimulation hands those to the FE
    model) but apply no joint torque: the external torque stands in for them.
    Starting at ``t0`` with a given state continues an earlier run (drives are
    functions of absolute time).

    ``jacobian`` is what the stiff integrator gets: ``"structured"`` (default,
    :func:`_structured_jacobian`: finite differences in q and v only, the muscle columns from
    one grouped perturbation each, since a muscle's states act on the others only through its
    force; with ``mbd.integrator.method`` LSODA, run through ``odeint``: no Python per step)
    or ``"finite-difference"`` (``solve_ivp``'s LSODA with its own differences of all
    2 nq + 2 n columns, the former integrator). ``rhs`` is how the right-hand side is evaluated:
    ``"compiled"`` (default, :func:`mbd.forward_kernel.forward_rhs`: one compiled call and
    Pinocchio's ``aba``) or ``"pinocchio"``
    (Pinocchio's kinematics and the compiled path and muscle kernels called apart; with
    ``jacobian="finite-difference"`` bit for bit the former results). ``rtol``/``atol``
    override ``mbd.integrator``. ``info["rhs_evaluations"]`` counts every full right-hand
    side, those inside the Jacobians included; ``info["jacobians"]`` the Jacobians formed.
    """
    if jacobian not in _JACOBIANS:
        raise ValueError(f"jacobian {jacobian!r}: allowed {', '.join(_JACOBIANS)}")
    if rhs not in _RHS:
        raise ValueError(f"rhs {rhs!r}: allowed {', '.join(_RHS)}")
    ms = model.muscles
    n, nq = ms.n, model.nq
    icfg = model.config.integrator
    q0 = np.asarray(q0, float)
    lmt0 = mt_lengths(model, data, q0)
    drives = resolve_drives(ms, drives_cfg, lmt0, undriven_act=undriven_act)
    a0 = (np.full(n, ms.minimum_activation) if initial_activation is None
          else np.asarray(initial_activation, float))
    lm0 = (equilibrium_fiber_length(ms, a0, lmt0) if initial_fiber_length is None
           else np.asarray(initial_fiber_length, float))
    y0 = np.concatenate([q0, np.zeros(nq) if v0 is None else v0, a0, lm0])
    torque_mask = np.array([nm not in replace_muscles for nm in ms.names], float)
    system = _System(model, data, drives, torque_mask, external_torque, rhs)
    ydot, counter = system.ydot, system.counter
    jac = system.jacobian

    t_eval = np.arange(0.0, duration + 0.5 * icfg.output_interval, icfg.output_interval)
    t_eval = t0 + np.append(t_eval[t_eval < duration - 1e-12], duration)
    tol = {"rtol": icfg.rtol if rtol is None else rtol, "atol": icfg.atol if atol is None else atol}
    if jacobian == "structured" and icfg.method == "LSODA":
        t_out, Y, success, message = _lsoda(ydot, jac, y0, t_eval, max_step=icfg.max_step, **tol)
    else:
        sol = solve_ivp(ydot, (t0, t0 + duration), y0, method=icfg.method, max_step=icfg.max_step, t_eval=t_eval,
                        jac=jac if jacobian == "structured" else None, **tol)
        t_out, Y, success, message = sol.t, sol.y.T, bool(sol.success), str(sol.message)
    forces = system.forces(t_out, Y).reshape(len(t_out), n)
    log.info("forward dynamics: %s after %d rhs evaluations (%d Jacobians)", message, counter["rhs"],
             counter["jac"])
    return ForwardResult(t=t_out, q=Y[:, :nq], v=Y[:, nq:2 * nq], activation=Y[:, 2 * nq:2 * nq + n],
                         fiber_length=Y[:, 2 * nq + n:], force=forces, success=success, message=message,
                         info={"rhs_evaluations": counter["rhs"], "jacobians": counter["jac"]})


def _lsoda(ydot, jac, y0: np.ndarray, t_eval: np.ndarray, *, rtol: float, atol: float, max_step: float):
    """LSODA (ODEPACK, as solve_ivp's) through ``odeint``, which runs the whole interval in Fortran
    and so has no Python overhead per step; the output at ``t_eval`` is LSODA's own
    interpolation. Returns (times reached, states, success, message)."""
    import warnings

    from scipy.integrate import ODEintWarning, odeint
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ODEintWarning)   # the message is returned instead
        Y, info = odeint(ydot, y0, t_eval, Dfun=jac, tfirst=True, rtol=rtol, atol=atol, hmax=max_step,
                         mxstep=1_000_000, full_output=True)
    success = info["message"] == "Integration successful."
    if success:
        return t_eval, Y, True, "The solver successfully reached the end of the integration interval."
    reached = int(np.searchsorted(t_eval, float(np.max(info["tcur"])), side="right"))
    reached = max(reached, 1)
    return t_eval[:reached], Y[:reached], False, str(info["message"])


_JACOBIANS = ("structured", "finite-difference")
_RHS = ("compiled", "pinocchio")
_SQRT_EPS = float(np.sqrt(np.finfo(float).eps))
_MUSCLE_STEP = 1e-6


class _System:
    """The right-hand side of one free-dynamics run, its structured Jacobian and their counts.

    ``evaluate(t, y)`` gives (dy/dt less the accelerations, forces, joint torques, lengths,
    moment arms, effective arms); ``rhs_of`` completes dy/dt with ``aba`` and returns the path
    quantities too; ``ydot`` and ``jacobian`` are what the integrator calls.
    """

    def __init__(self, model: FingerModel, data: FingerData, drives, torque_mask: np.ndarray,
                 external_torque, rhs: str) -> None:
        self.model, self.data, self.drives, self.torque_mask = model, data, drives, torque_mask
        self.external_torque = external_torque
        self.counter = {"rhs": 0, "jac": 0}
        self.compiled = rhs == "compiled"
        if self.compiled:
            self.blobs = pack_model(model)
            self.flags = np.array([drives.prescribed, drives.acting, torque_mask], dtype=float)
            self.no_force = np.zeros(model.muscles.n)

    def evaluate(self, t: float, y: np.ndarray):
        model, drives, nq, n = self.model, self.drives, self.model.nq, self.model.muscles.n
        q, v = y[:nq], y[nq:2 * nq]
        if self.compiled:
            tau_extra = _extra_torques(model, self.external_torque, t, q, v)
            force = drives.force(t) if drives.prescribed.any() else self.no_force
            return packed_rhs(y, nq, drives.excitation(t), force, tau_extra, self.flags, *self.blobs)
        a, lm = y[2 * nq:2 * nq + n], y[2 * nq + n:]
        lmt, R, A = lengths_and_effective_arms(model, self.data, q)
        dadt, dlm, f = muscle_dynamics(model.muscles, drives, t, a, lm, lmt, -R @ v)
        tau = A.T @ (f * self.torque_mask) + passive_joint_torques(model, q, v)
        if self.external_torque is not None:
            tau = tau + self.external_torque(t, q, v)
        return np.concatenate([v, np.zeros(nq), dadt, dlm]), f, tau, lmt, R, A

    def rhs_of(self, t: float, y: np.ndarray):
        self.counter["rhs"] += 1
        nq = self.model.nq
        dy, _, tau, *path = self.evaluate(t, y)
        dy[nq:2 * nq] = pin.aba(self.model.pin_model, self.data.pin_data, y[:nq], y[nq:2 * nq], tau)
        return dy, path

    def ydot(self, t: float, y: np.ndarray) -> np.ndarray:
        return self.rhs_of(t, y)[0]

    def rhs_rows(self, t: float, Y: np.ndarray):
        """:meth:`rhs_of` at each row of Y (one compiled call): the dy/dt rows and the path
        quantities of the first row."""
        if not self.compiled:
            out = [self.rhs_of(t, y) for y in Y]
            return np.array([o[0] for o in out]), out[0][1]
        self.counter["rhs"] += len(Y)
        model, nq = self.model, self.model.nq
        DY, _, tau, *path = self._rows(t, Y, torques=True)
        for r in range(len(Y)):
            DY[r, nq:2 * nq] = pin.aba(model.pin_model, self.data.pin_data, Y[r, :nq], Y[r, nq:2 * nq], tau[r])
        return DY, path

    def forces(self, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Tendon forces at the states Y (rows) at times t; they do not depend on joint torques."""
        if len(t) == 0:
            return np.empty((0, self.model.muscles.n))
        if not self.compiled:
            return np.array([self.evaluate(ti, y)[1] for ti, y in zip(t, Y)])
        return self._rows(t, np.ascontiguousarray(Y), torques=False)[1]

    def _rows(self, t: float | np.ndarray, Y: np.ndarray, torques: bool):
        """:func:`packed_rhs_rows` at the states Y (rows) at time t (one for all rows, or one per
        row); the extra joint torques are left at zero unless ``torques`` (forces do not need them)."""
        model, drives, nq, m = self.model, self.drives, self.model.nq, len(Y)
        excitation = _per_row(drives.excitation, t, m, model.muscles.n)
        force = (_per_row(drives.force, t, m, model.muscles.n) if drives.prescribed.any()
                 else np.zeros((m, model.muscles.n)))
        if torques and (model.friction is not None or model.orl is not None or self.external_torque is not None):
            ts = np.full(m, t) if np.ndim(t) == 0 else t
            extra = np.array([_extra_torques(model, self.external_torque, ti, y[:nq], y[nq:2 * nq])
                              for ti, y in zip(ts, Y)])
        else:
            extra = np.zeros((m, nq))
        return packed_rhs_rows(Y, nq, excitation, force, extra, self.flags, *self.blobs)

    def jacobian(self, t: float, y: np.ndarray) -> np.ndarray:
        self.counter["jac"] += 1
        return _structured_jacobian(self.model, self.data, self.model.muscles, self.drives, self.rhs_rows, t, y,
                                    self.torque_mask)


def _per_row(fn: Callable[[float], np.ndarray], t: float | np.ndarray, m: int, n: int) -> np.ndarray:
    """(m, n) rows of ``fn`` at t: one evaluation repeated for a single time, else one per row."""
    if np.ndim(t) == 0:
        out = np.empty((m, n))
        out[:] = fn(t)
        return out
    return np.array([fn(ti) for ti in t]).reshape(m, n)


def _extra_torques(model: FingerModel, external_torque, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Joint torques besides the muscles' and the passive joints': friction, ligament, external."""
    tau = np.zeros(model.nq)
    if model.friction is not None:
        tau = tau + friction_torques(model.friction, v)
    if model.orl is not None:
        tau = tau + orl_torques(model.orl, q)
    if external_torque is not None:
        tau = tau + external_torque(t, q, v)
    return tau


def _structured_jacobian(model: FingerModel, data: FingerData, ms, drives, rhs_rows, t: float,
                         y: np.ndarray, torque_mask: np.ndarray) -> np.ndarray:
    """d(rhs)/dy of the state [q, v, a, l_M] from 2 nq right-hand sides and two muscle passes.

    Columns q and v: forward differences of the whole right-hand side. Columns a and l_M: a
    muscle's activation and fibre length change only its own da/dt, dl_M/dt and force f_i
    (the paths depend on q alone), so one perturbation of all activations at once, and one of
    all fibre lengths, gives every diagonal; the accelerations then follow exactly from
    d(qddot)/df = M^-1 A^T (``aba`` is linear in the joint torques), with Pinocchio's
    ``computeMinverse``. The Jacobian only steers the integrator's Newton iterations: its
    error changes the step sequence, not the accuracy the tolerances demand.
    """
    nq, n = model.nq, ms.n
    cols = np.arange(2 * nq)
    h_qv = _SQRT_EPS * np.maximum(np.abs(y[:2 * nq]), 1e-2)
    Y = np.tile(y, (2 * nq + 1, 1))     # y, then y with one q or v stepped per row
    Y[1 + cols, cols] += h_qv
    DY, (lmt, R, A) = rhs_rows(t, Y)
    J = np.zeros((y.size, y.size))
    J[:, :2 * nq] = ((DY[1:] - DY[0]) / h_qv[:, None]).T
    q, v = y[:nq], y[nq:2 * nq]
    a, lm = y[2 * nq:2 * nq + n], y[2 * nq + n:]
    vmt = -R @ v
    base = muscle_dynamics(ms, drives, t, a, lm, lmt, vmt)
    minv = pin.computeMinverse(model.pin_model, data.pin_data, q)
    lower = np.tril_indices(nq, -1)
    minv[lower] = minv.T[lower]                  # Pinocchio fills the upper triangle
    gain = minv @ (A.T * torque_mask)            # d(qddot)/df, (nq, n)
    rows = np.arange(n)
    for block, x in ((0, a), (1, lm)):
        # a larger step than sqrt(eps): the fibre velocity is an iterative solution (residual
        # 1e-12), whose noise would dominate a difference over sqrt(eps)
        h = _MUSCLE_STEP * np.maximum(np.abs(x), 1e-2 if block == 0 else 1e-4)
        xp = x + h
        pert = muscle_dynamics(ms, drives, t, *((xp, lm) if block == 0 else (a, xp)), lmt, vmt)
        col = 2 * nq + block * n + rows
        J[2 * nq + rows, col] = (pert[0] - base[0]) / h
        J[2 * nq + n + rows, col] = (pert[1] - base[1]) / h
        J[nq:2 * nq, col] = gain * ((pert[2] - base[2]) / h)
    return J
