"""Static solve of one posture: ramp the joints from rest, then ramp the tendon forces.

Both ramps use adaptive load stepping: a step that does not converge is
halved (up to ``solver.max_cuts`` times in a row), a step that converges
easily lets the next one grow. The unloaded state at the target posture
(end of the posture ramp) is kept: the slip strains of Eq. 1 of the
reference study compare it with the loaded state, and the cosimulation
subtracts its joint moments as the study's passive run. A failed solve is
returned with ``converged = False`` and a message naming the ramp, the
fraction reached, the posture and the residual; it never passes silently.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from .model import FEModel, Potential, potential, tendon_load_vector
from .newton import minimize

__all__ = ["StepRecord", "FESolution", "solve_posture", "kinematic_guess"]

log = logging.getLogger(__name__)


@dataclass
class StepRecord:
    phase: str
    fraction: float
    iterations: int
    residual: float
    converged: bool


@dataclass
class FESolution:
    posture: dict
    tendon_forces: dict
    u_unloaded: np.ndarray
    u_loaded: np.ndarray
    converged: bool
    message: str
    steps: list = field(default_factory=list)
    snapshots: list = field(default_factory=list)   # (phase, fraction, u) per accepted step

    @property
    def newton_iterations(self) -> int:
        return sum(s.iterations for s in self.steps)


def kinematic_guess(model: FEModel, posture: dict) -> np.ndarray:
    """Displacement that carries each node rigidly with the bone it lies over (by rest x).

    A predictor for the first posture step: bonded insertions then start
    near their anchors instead of millimetres away.
    """
    from cosim.anatomy import SEGMENTS, segment_poses
    poses = segment_poses(model.anatomy, posture)
    rest = segment_poses(model.anatomy, {})
    X = model.mesh.points
    starts = np.array([rest[s][1][0] for s in SEGMENTS[1:]])
    bone = np.searchsorted(starts, model.mesh.pattern[:, 0], side="right")
    u = np.zeros_like(X)
    for b, seg in enumerate(SEGMENTS):
        sel = bone == b
        R, p = poses[seg]
        R0, p0 = rest[seg]
        u[sel] = (X[sel] - p0) @ (R @ R0.T).T + p - X[sel]
    out = np.zeros(model.ndofs)
    out[model.dofs] = u
    return out


def _ramp(model: FEModel, u: np.ndarray, state_at, phase: str, steps: int, out: FESolution,
          describe, first_guess=None) -> tuple[np.ndarray, bool, str]:
    """Take ``state_at(fraction) -> (posture, load)`` from fraction 0 to 1 adaptively.

    Each step starts from a secant extrapolation of the last two accepted states
    (or ``first_guess(fraction)`` for the first step), which keeps the starting
    residual small when bones move under bonded insertions.
    """
    cfg = model.config.solver
    done, delta, cuts = 0.0, 1.0 / steps, 0
    history = [(0.0, u)]
    while done < 1.0 - 1e-12:
        target = min(1.0, done + delta)
        posture, load = state_at(target)
        scale = max(float(np.linalg.norm(load)), 1.0)
        if len(history) >= 2:
            (f0, u0), (f1, u1) = history[-2], history[-1]
            guess = u1 + (u1 - u0) * (target - f1) / (f1 - f0)
        elif first_guess is not None:
            guess = u + first_guess(target)
        else:
            guess = u
        report = minimize(lambda x: _energy_residual_tangent(model, x, posture, load), guess,
                          atol=cfg.tolerance * scale, max_iter=cfg.max_iterations)
        last = report.residual_norms[-1] if report.residual_norms else float("nan")
        out.steps.append(StepRecord(phase, target, report.iterations, float(last), report.converged))
        if report.converged:
            u, done, cuts = report.x, target, 0
            history.append((done, u))
            if cfg.write_steps:
                out.snapshots.append((phase, target, u.copy()))
            if report.iterations <= 4:  # an easy step: try a longer one next
                delta *= 2.0
            continue
        cuts += 1
        if cuts > cfg.max_cuts:
            return u, False, (f"{phase} ramp failed at {100 * done:.1f} % (step to {100 * target:.1f} %, "
                              f"{describe(target)}): residual {last:.3g} N after {report.iterations} "
                              f"Newton iterations ({report.message}); {cfg.max_cuts} step cuts used")
        delta *= 0.5
        log.info("%s step to %.4f did not converge (%s); halving the step", phase, target, report.message)
    return u, True, ""


def _energy_residual_tangent(model: FEModel, u: np.ndarray, posture: dict, load: np.ndarray):
    pot: Potential = potential(model, u, posture, load)
    return pot.energy, pot.residual, pot.tangent


def solve_posture(model: FEModel, posture: dict, tendon_forces: dict,
                  u0: np.ndarray | None = None) -> FESolution:
    """Equilibrium of the apparatus at joint angles ``posture`` [rad] under ``tendon_forces`` [N].

    Starts from rest (or from ``u0``, a solution at rest posture), ramps the joint
    angles, then the tendon forces.
    """
    u = np.zeros(model.ndofs) if u0 is None else np.array(u0, float)
    zero = np.zeros(model.ndofs)
    full_load = tendon_load_vector(model, tendon_forces)
    out = FESolution(posture=dict(posture), tendon_forces=dict(tendon_forces), u_unloaded=u,
                     u_loaded=u, converged=False, message="")
    deg = lambda f: ", ".join(f"{j} {np.degrees(f * a):.1f}" for j, a in posture.items()) + " deg"  # noqa: E731
    at = lambda f: {j: f * a for j, a in posture.items()}  # noqa: E731
    u, ok, msg = _ramp(model, u, lambda f: (at(f), zero), "posture", model.config.solver.rotation_steps,
                       out, lambda f: "posture " + deg(f),
                       first_guess=(lambda f: kinematic_guess(model, at(f))) if u0 is None else None)
    out.u_unloaded = u
    if not ok:
        out.message = msg
        return out
    forces = ", ".join(f"{k} {v:.3g} N" for k, v in tendon_forces.items())
    if np.any(full_load):
        u, ok, msg = _ramp(model, u, lambda f: (posture, f * full_load), "force",
                           model.config.solver.force_steps, out,
                           lambda f: f"posture {deg(1.0)}, {100 * f:.0f} % of {forces}")
    out.u_loaded = u
    out.converged = ok
    out.message = msg or "converged"
    return out
