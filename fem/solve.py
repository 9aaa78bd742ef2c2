"""Static solve of one posture: ramp the joints from rest, then ramp the tendon forces.

Both ramps use adaptive load stepping: a step that does not converge is
halved (up to ``solver.max_cuts`` times in a row), a step that converges
easily lets the next one grow. The unloaded state at the target posture
(end of the posture ramp) is kept: the slip strains of Eq. 1 of the
reference study compare it with the loaded state, and the cosimulation
subtracts its joint moments as the study's passive run. A failed solve is
returned with ``converged = False`` and a message naming the ramp, the
fraction reached, the posture, the residual and why it stopped (step cuts used
up, twice as many failed steps in the ramp, a step below ``solver.min_step``, or
a Newton solve whose residual stalled, :func:`fem.newton.minimize`); it never
passes silently.

Progress is logged through this module's logger: one INFO line when each step
starts (ramp, fraction, posture and load, residual limit) and one when it ends
(outcome, Newton iterations, residual, factorisations, seconds); the Newton
iterations themselves are DEBUG lines of :mod:`fem.newton`.

What makes the posture ramp robust and cheap (the measured history is in docs/validation.md):

* :func:`_skin` blends the rigid motions of the bones smoothly across each joint
  (rotation about the joint centre by a C2 fraction of the joint angle), so the
  predictor does not shear apart the elements that straddle a joint.
* The predictor is a secant of the deviations from that blended rigid motion, in
  its rotating frames (:func:`_ramp`): a plain secant on u shortens rotated chords.
  The carried state is used instead when its energy is lower.
* Many short posture steps (``solver.rotation_steps``, 12), whose intermediate states
  only define the path and stop at a loose residual (``solver.posture_step_tolerance``,
  3 N): the skinned predictor stretches the sheet over each joint by the tendon
  excursion (at MCP 60 deg in three steps it starts Newton from 15 times the
  equilibrium energy), and long steps spend 50-60 Newton iterations each sliding it
  back. The strains are those of a 24-step ramp to 1e-6 %; the last step of each ramp
  meets ``solver.tolerance``.
* :func:`_project_out` puts predicted nodes back on the bone (or bed) surface,
  so that the closing rest gap is not extrapolated into the bones; a guess whose
  nodes lie only within the penalty's smoothing band (a neighbour's equilibrium)
  is offered unprojected as well, and the lower energy is taken.
* The first Newton iterations of a posture step start with a Levenberg shift
  (``solver.initial_shift``), raised after short steps: soft modes (free tendon
  flaps, band edges lifting off) would otherwise make full steps overshoot.
* The contact penalty is smoothed at zero gap (:mod:`fem.contact`) so that grazing
  nodes do not chatter.
* Per iteration: an LDL^T factorisation with its symbolic analysis reused
  (``solver.linear_solver``, :mod:`fem.linear`), spring/contact/guide blocks added into the
  solid's CSR data (one pattern, no sparse additions), and energy-only line-search
  trials (:func:`fem.model.potential_energy`).
* Optionally (``solver.retract_steps``) each Newton step is retracted onto the bones
  (:func:`_retraction`).
"""
from __future__ import annotations

import logging
import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from cosim.core.anatomy import joint_axes, segment_poses

from .cache import Recent
from .contact import axis_offset
from .model import FEModel, Potential, potential, potential_energy, tendon_load_vector
from .linear import LinearSolver, linear_solver
from .newton import minimize

__all__ = ["StepRecord", "FESolution", "WarmGuess", "solve_posture", "kinematic_guess", "warm_guess"]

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
    linear_fallbacks: int = 0   # Newton solves the LDL^T handed to SuperLU (fem.linear.LDLSolver)

    @property
    def newton_iterations(self) -> int:
        return sum(s.iterations for s in self.steps)


@dataclass(frozen=True)
class WarmGuess:
    """A neighbouring solution at the same posture, as node deviations (N, 3) from the bones' rigid motion.

    Deviations in the bone-following frames (:func:`_pull`) rather than
    displacements: pushed forward with the target posture's frames they are
    exactly the neighbour's equilibrium, so a sweep over a material value can
    start each solve there. ``loaded`` (optional) is the neighbour's loaded
    state under the same tendons: the force ramp's step to the full load starts
    from it when its energy is lower than the ramp's own predictor's.
    """

    unloaded: np.ndarray
    loaded: np.ndarray | None = None


def warm_guess(model: "FEModel", sol: "FESolution") -> WarmGuess:
    """The :class:`WarmGuess` a converged solution offers its neighbours."""
    skin = _skin(model, sol.posture)
    loaded = _pull(model, sol.u_loaded, skin) if any(sol.tendon_forces.values()) else None
    return WarmGuess(_pull(model, sol.u_unloaded, skin), loaded)


def _blend(v: np.ndarray) -> np.ndarray:
    """C2 smoothstep from 0 (v <= 0) to 1 (v >= 1)."""
    v = np.clip(v, 0.0, 1.0)
    return v * v * v * (10.0 - 15.0 * v + 6.0 * v * v)


def _skin(model: FEModel, posture: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motion (R (N, 3, 3), t (N, 3)) that carries each node with the bones, blended across joints.

    A node at rest x follows joint j by the fraction w_j(x) of its angle, a C2
    step from 0 to 1 over ``solver.predictor_blend`` either side of the joint
    centre: the node is posed as a point of the distal phalanx in the chain
    with angles w_j(x) q_j. Far from a joint this is the rigid motion of the
    bone under the node; across a joint it rotates the node about the joint
    centre by part of the joint angle, so the sheet is wrapped around the joint
    smoothly instead of sheared apart at the joint centre (the old predictor
    switched bone at the centre: at MCP 15 deg it started Newton from a strain
    energy 200 times the equilibrium one, with centimetre first increments).
    """
    half = model.config.solver.predictor_blend
    x = model.mesh.pattern[:, 0]
    names = [j for j in model.joints if posture.get(j, 0.0) != 0.0]
    if not names:
        N = len(x)
        return np.broadcast_to(np.eye(3), (N, 3, 3)), np.broadcast_to(np.zeros(3), (N, 3))
    # a ramp and its neighbours ask for the same posture several times: the skin of the last few is kept
    key = (id(model.mesh), model.anatomy, half, tuple(sorted((j, float(posture[j])) for j in names)))
    kept = _SKINS.get(key)
    if kept is not None and kept[0]() is model.mesh:
        return kept[1]
    centres = joint_axes(model.anatomy, {})
    W = np.column_stack([_blend((x - centres[j][0][0] + half) / (2 * half)) if half > 0
                         else (x >= centres[j][0][0]).astype(float) for j in names])
    rows, inverse = np.unique(np.round(W, 12), axis=0, return_inverse=True)
    R0, p0 = segment_poses(model.anatomy, {})["distal"]
    Rs, ts = np.empty((len(rows), 3, 3)), np.empty((len(rows), 3))
    for i, w in enumerate(rows):
        R, p = segment_poses(model.anatomy, {j: wj * posture[j] for j, wj in zip(names, w)})["distal"]
        Rs[i] = R @ R0.T
        ts[i] = p - Rs[i] @ p0
    inverse = inverse.ravel()
    skin = (Rs[inverse], ts[inverse])
    for a in skin:
        a.setflags(write=False)
    _SKINS.put(key, (weakref.ref(model.mesh), skin))
    return skin


_SKINS = Recent(16)   # (mesh id, anatomy, blend, joint angles) -> (weak reference to the mesh, skin)


def _pull(model: FEModel, u: np.ndarray, skin) -> np.ndarray:
    """Node deviations (N, 3) from the skinned rest shape, in the skinned (bone-following) frames."""
    R, t = skin
    X = model.mesh.points
    return np.einsum("nji,nj->ni", R, X + u[model.dofs] - t) - X


def _push(model: FEModel, d: np.ndarray, skin) -> np.ndarray:
    """Displacement vector of the deviations ``d`` carried by the skinning ``skin``."""
    R, t = skin
    X = model.mesh.points
    out = np.zeros(model.ndofs)
    out[model.dofs] = np.einsum("nij,nj->ni", R, X + d) + t - X
    return out


def _project_out(model: FEModel, u: np.ndarray, posture: dict) -> np.ndarray:
    """``u`` with every contact node that a predictor pushed into a bone moved back onto its surface
    (the surface of its bed, ``FEModel.contact_standoff``, where it has one).

    The correction (along the capsule's outward normal, by the penetration) is
    applied to the node's whole column through the thickness, so the elements
    keep their shape. An extrapolated state can put nodes a few tenths of a
    millimetre inside a bone, where the penalty (5e7 N/m per node) makes forces
    of 10 N and a tangent that sends the first Newton step far off.

    Returns ``u`` itself (not a copy) when no node is inside a bone.
    """
    if not model.config.contact.enabled:
        return u
    mesh = model.mesh
    cn = model.contact_nodes
    n2 = int(np.sum(mesh.layer == 0))
    columns = cn[:, None] + n2 * np.arange(int(mesh.layer.max()) + 1)[None, :]   # (M, layers + 1)
    x = mesh.points[cn] + u[model.dofs[cn]]
    shift = np.zeros_like(x)
    poses = segment_poses(model.anatomy, posture)
    for cap in model.capsules:
        R = poses[cap.segment][0]
        _, rel, d = axis_offset(x + shift, poses[cap.segment], cap)
        g = cap.radius + model.contact_standoff - d
        hit = (g > 0) & (d > 1e-12)
        if np.any(hit):
            shift[hit] += (g[hit] / d[hit])[:, None] * (rel[hit] @ R.T)
    moved = np.flatnonzero(np.any(shift != 0.0, axis=1))
    if moved.size == 0:
        return u
    out = u.copy()
    for k in range(columns.shape[1]):
        out[model.dofs[columns[moved, k]]] += shift[moved]
    return out


def _within_penalty_band(model: FEModel, guess: np.ndarray, projected: np.ndarray) -> bool:
    """Whether :func:`_project_out` moved ``guess``, but no node deeper than half the contact's
    smoothing band: penetrations an equilibrium has (a neighbour's solution), which the
    projection would undo, so the guess as it is is a candidate too."""
    if projected is guess:
        return False
    shift = (projected - guess)[model.dofs]   # (N, 3) per node
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", shift, shift)))) <= 0.5 * model.config.contact.smoothing


def _retraction(model: FEModel, posture: dict):
    """``retract(u, du)`` for :func:`fem.newton.minimize`: ``u + du`` with every contact node near a bone
    moved along the bone's normal so that its gap is the one the linearised step predicts.

    Why: a Newton step is a straight line, and a node sliding by s over a bone of radius R
    leaves its surface by s^2 / (2 R): 0.02 mm for a 0.4 mm slide over the proximal phalanx,
    against a penalty of about 3e5 N/m per node. The quadratic model of the potential knows
    nothing of that (its error is of third and fourth order in the step, with the penalty as
    coefficient), so sliding steps overshoot and the line search cuts them to a tenth. The
    retraction moves the step back onto the (offset) capsule, as an optimisation step on a
    manifold is retracted onto it; each node's column through the thickness moves with it.
    The 150 deg band over a cylinder (tests/test_fem_verification.py) takes 5 Newton
    iterations with it, 41 without.
    """
    if not model.config.contact.enabled:
        return None
    mesh = model.mesh
    cn = model.contact_nodes
    n2 = int(np.sum(mesh.layer == 0))
    columns = cn[:, None] + n2 * np.arange(int(mesh.layer.max()) + 1)[None, :]
    col_dofs = [model.dofs[columns[:, k]] for k in range(columns.shape[1])]
    poses = segment_poses(model.anatomy, posture)
    near = -3.0 * max(model.config.contact.smoothing, 1e-6)
    X = mesh.points[cn]
    standoff = model.contact_standoff

    def gaps(x):
        best = np.full(len(x), -np.inf)
        which = np.zeros(len(x), int)
        for i, cap in enumerate(model.capsules):
            _, _, d = axis_offset(x, poses[cap.segment], cap)
            g = cap.radius + standoff - d
            better = g > best
            best[better], which[better] = g[better], i
        return best, which

    def retract(u: np.ndarray, du: np.ndarray) -> np.ndarray:
        out = u + du
        x0 = X + u[model.dofs[cn]]
        g0, which = gaps(x0)
        on = g0 > near
        if not np.any(on):
            return out
        x1 = X + out[model.dofs[cn]]
        shift = np.zeros_like(x0)
        for i, cap in enumerate(model.capsules):
            sel = on & (which == i)
            if not np.any(sel):
                continue
            R = poses[cap.segment][0]
            _, rel0, d0 = axis_offset(x0[sel], poses[cap.segment], cap)
            _, rel1, d1 = axis_offset(x1[sel], poses[cap.segment], cap)
            ok = (d0 > 1e-12) & (d1 > 1e-12)
            n0 = (rel0 / np.maximum(d0, 1e-12)[:, None]) @ R.T
            n1 = (rel1 / np.maximum(d1, 1e-12)[:, None]) @ R.T
            g_lin = g0[sel] - np.einsum("ij,ij->i", n0, x1[sel] - x0[sel])
            g1 = cap.radius + standoff[sel] - d1
            shift[sel] = np.where(ok, g1 - g_lin, 0.0)[:, None] * n1
        for d in col_dofs:
            out[d] += shift
        return out

    return retract


def kinematic_guess(model: FEModel, posture: dict) -> np.ndarray:
    """Displacement that carries each node with the bones, blended smoothly across each joint.

    A predictor for the first posture step (see :func:`_skin`): bonded insertions
    then start near their anchors instead of millimetres away, and the sheet is
    wrapped over each joint instead of sheared apart at its centre.
    """
    return _push(model, np.zeros_like(model.mesh.points), _skin(model, posture))


def _ramp(model: FEModel, u: np.ndarray, state_at, phase: str, steps: int, out: FESolution,
          describe, solver: LinearSolver | None = None,
          end_guesses: tuple = (), initial_shift: float = 0.0) -> tuple[np.ndarray, bool, str]:
    """Take ``state_at(fraction) -> (posture, load)`` from fraction 0 to 1 adaptively.

    Predictor (co-rotational secant): every accepted state is pulled back into
    the bone-following frames of its posture (:func:`_skin`); the deviations of
    the last two states are extrapolated linearly to the target fraction and
    pushed forward with the target posture's frames. Large joint rotations are
    thus carried exactly (a plain secant on u would shorten the rotated chords
    and push nodes into the bones), and the slow trends (the sheet sliding over
    the bones, the bands stretching) are extrapolated. With one state only
    (the first step) the deviations are carried unchanged: from rest that is
    :func:`kinematic_guess`. With a fixed posture (the force ramp) it is the
    ordinary secant. ``end_guesses`` (deviations, as the history's) are more
    candidates for the step to the full fraction (a neighbour's solution there).
    ``initial_shift``: the Levenberg shift each step's Newton solve starts with.
    """
    cfg = model.config.solver
    done, delta, cuts, failures = 0.0, 1.0 / steps, 0, 0
    posture0, _ = state_at(0.0)
    solver = solver if solver is not None else linear_solver(cfg.linear_solver)
    history = [(0.0, _pull(model, u, _skin(model, posture0)))]
    while done < 1.0 - 1e-12:
        target = min(1.0, done + delta)
        if target > 1.0 - 1e-9:
            target = 1.0
        posture, load = state_at(target)
        scale = max(float(np.linalg.norm(load)), 1.0)
        skin = _skin(model, posture)
        candidates = [history[-1][1]]
        if len(history) >= 2 and history[-1][0] > history[-2][0]:
            (f0, d0), (f1, d1) = history[-2], history[-1]
            candidates.append(d1 + (d1 - d0) * (target - f1) / (f1 - f0))
        if target == 1.0:
            candidates.extend(end_guesses)
        guesses = [_push(model, d, skin) for d in candidates]
        if cfg.project_predictor:
            projected = [_project_out(model, g, posture) for g in guesses]
            guesses = projected + [g for g, p in zip(guesses, projected) if _within_penalty_band(model, g, p)]
        if len(guesses) > 1:  # carried, extrapolated, a neighbour's, each projected or not: the lowest energy
            energies = [potential_energy(model, g, posture, load) for g in guesses]
            guess = guesses[int(np.nanargmin(energies))]
        else:
            guess = guesses[0]
        final = target == 1.0
        loose = cfg.posture_step_tolerance if phase == "posture" else cfg.step_tolerance
        atol = (cfg.tolerance if final else max(cfg.tolerance, loose)) * scale
        log.info("%s step to %.1f %% (%s), residual limit %.3e N", phase, 100 * target, describe(target), atol)
        t0 = time.perf_counter()
        report = minimize(lambda x: _energy_residual_tangent(model, x, posture, load), guess,
                          atol=atol, max_iter=cfg.max_iterations,
                          energy=lambda x: potential_energy(model, x, posture, load),
                          damp_short_steps=cfg.damp_short_steps,
                          initial_shift=initial_shift,
                          damping=cfg.damping, linear_solver=solver,
                          stall_iterations=cfg.stall_iterations,
                          retract=_retraction(model, posture) if cfg.retract_steps else None)
        last = report.residual_norms[-1] if report.residual_norms else float("nan")
        out.steps.append(StepRecord(phase, target, report.iterations, float(last), report.converged))
        log.info("%s step to %.1f %%: %s from |r| %.3e N (%d factorisations, %.2f s)", phase, 100 * target,
                 report.message, report.residual_norms[0] if report.residual_norms else float("nan"),
                 report.factorisations, time.perf_counter() - t0)
        if report.converged:
            u, done, cuts = report.x, target, 0
            history.append((done, _pull(model, u, skin)))
            if cfg.write_steps:
                out.snapshots.append((phase, target, u.copy()))
            if report.iterations <= cfg.easy_iterations:  # an easy step: try a longer one next
                delta *= 2.0
            continue
        cuts, failures = cuts + 1, failures + 1
        why = None
        if cuts > cfg.max_cuts:
            why = f"{cfg.max_cuts} step cuts used"
        elif failures > 2 * cfg.max_cuts:
            why = f"{failures} failed steps in this ramp (twice solver.max_cuts)"
        elif final and report.stalled and last <= max(cfg.tolerance, loose) * scale:
            why = ("the residual stalled in the final step, within the intermediate steps' tolerance: "
                   "shorter steps cannot help")
        elif 0.5 * min(delta, 1.0 - done) < cfg.min_step:
            why = (f"the next step ({0.5 * min(delta, 1.0 - done):.2e}) would be below the floor "
                   f"solver.min_step = {cfg.min_step:.2e}")
        if why is not None:
            return u, False, (f"{phase} ramp failed at {100 * done:.1f} % (step to {100 * target:.1f} %, "
                              f"{describe(target)}): residual {last:.3g} N after {report.iterations} "
                              f"Newton iterations ({report.message}); {why}")
        delta = 0.5 * min(delta, 1.0 - done)   # (halving a step longer than what remains would repeat it)
        log.info("%s step to %.1f %% did not converge; halving the step", phase, 100 * target)
    return u, True, ""


def _energy_residual_tangent(model: FEModel, u: np.ndarray, posture: dict, load: np.ndarray):
    pot: Potential = potential(model, u, posture, load)
    return pot.energy, pot.residual, pot.tangent


def solve_posture(model: FEModel, posture: dict, tendon_forces: dict,
                  u0: np.ndarray | None = None, unloaded: FESolution | None = None,
                  warm: WarmGuess | None = None) -> FESolution:
    """Equilibrium of the apparatus at joint angles ``posture`` [rad] under ``tendon_forces`` [N].

    Starts from rest (or from ``u0``, a solution at rest posture), ramps the joint
    angles, then the tendon forces. ``unloaded``: an earlier solution at the same
    posture whose posture ramp converged; its unloaded state is reused and only the
    force ramp runs (the path from rest is the same, so is the result). ``warm``: a
    neighbour's solution at this posture (:func:`warm_guess`, e.g. another modulus; it
    replaces ``u0``): the posture ramp goes to it in one step (halved if Newton fails
    from there; Newton starts with ``solver.warm_initial_shift``), and the step of the force
    ramp to the full load starts from the lowest-energy of: this posture's unloaded state, the
    neighbour's loaded state, and the unloaded state plus the neighbour's load-induced
    deviations (which fit a neighbouring posture where its loaded state does not); the
    equilibrium reached is the one next to the neighbour's, to solver tolerance. The force
    steps start unshifted.
    """
    shape = model.mesh.points.shape
    if warm is not None and any(a is not None and a.shape != shape for a in (warm.unloaded, warm.loaded)):
        raise ValueError("the warm guess is of another mesh")
    if unloaded is not None:
        if unloaded.posture != dict(posture) or unloaded.u_unloaded is None:
            raise ValueError("the reused unloaded state is of another posture")
        return _force_ramp(model, dict(posture), tendon_forces, np.array(unloaded.u_unloaded, float),
                           linear_solver(model.config.solver.linear_solver), reused=True, warm=warm)
    if warm is not None:  # a deviation at rest is a displacement (the frames are the identity there)
        u0 = np.zeros(model.ndofs)
        u0[model.dofs] = warm.unloaded
    u = np.zeros(model.ndofs) if u0 is None else np.array(u0, float)
    zero = np.zeros(model.ndofs)
    solver = linear_solver(model.config.solver.linear_solver)  # one symbolic analysis for every Newton step
    out = FESolution(posture=dict(posture), tendon_forces=dict(tendon_forces), u_unloaded=u,
                     u_loaded=u, converged=False, message="")
    at = lambda f: {j: f * a for j, a in posture.items()}  # noqa: E731
    cfg = model.config.solver
    steps = 1 if warm is not None else cfg.rotation_steps
    log.info("solving posture %s under %s (%d dofs)", _degrees(posture),
             ", ".join(f"{k} {v:.3g} N" for k, v in tendon_forces.items()) or "no tendon force", model.ndofs)
    u, ok, msg = _ramp(model, u, lambda f: (at(f), zero), "posture", steps,
                       out, lambda f: "posture " + _degrees(at(f)), solver,
                       initial_shift=cfg.warm_initial_shift if warm is not None else cfg.initial_shift)
    out.u_unloaded = u
    if not ok:
        out.message, out.linear_fallbacks = msg, solver.fallbacks
        return out
    return _force_ramp(model, posture, tendon_forces, u, solver, out=out, warm=warm)


def _degrees(posture: dict) -> str:
    return ", ".join(f"{j} {np.degrees(a):.1f}" for j, a in posture.items()) + " deg"


def _loaded_guesses(model: FEModel, posture: dict, u: np.ndarray, warm: WarmGuess | None) -> tuple:
    """Deviations to start the full load from, besides the force ramp's own: the neighbour's loaded
    state, and this unloaded state plus the neighbour's load increment when the two unloaded states
    differ (across postures the neighbour's loaded state does not fit; at its own posture, as in a
    coupling loop, the sum would be the neighbour's loaded state again)."""
    if warm is None or warm.loaded is None:
        return ()
    here = _pull(model, u, _skin(model, posture))
    if np.max(np.abs(here - warm.unloaded)) <= _SAME_STATE_M:
        return (warm.loaded,)
    return warm.loaded, here + (warm.loaded - warm.unloaded)


_SAME_STATE_M = 1e-9   # [m] node deviations closer than this are one state for a predictor


def _force_ramp(model: FEModel, posture: dict, tendon_forces: dict, u: np.ndarray, solver,
                out: FESolution | None = None, reused: bool = False,
                warm: WarmGuess | None = None) -> FESolution:
    """The tendon-force ramp from the unloaded state ``u`` at ``posture``; its step to the full load
    also tries the neighbour's loaded state of ``warm`` and, where ``u`` is not the neighbour's
    unloaded state, ``u``'s deviations plus the neighbour's load-induced ones (lowest energy first)."""
    if out is None:
        out = FESolution(posture=dict(posture), tendon_forces=dict(tendon_forces), u_unloaded=u,
                         u_loaded=u, converged=False, message="")
    full_load = tendon_load_vector(model, tendon_forces)
    forces = ", ".join(f"{k} {v:.3g} N" for k, v in tendon_forces.items())
    ok, msg = True, ""
    if np.any(full_load):
        u, ok, msg = _ramp(model, u, lambda f: (posture, f * full_load), "force",
                           model.config.solver.force_steps, out,
                           lambda f: f"posture {_degrees(posture)}, {100 * f:.0f} % of {forces}", solver,
                           _loaded_guesses(model, posture, u, warm))
    out.u_loaded = u
    out.converged = ok
    out.linear_fallbacks = solver.fallbacks
    out.message = (msg or "converged") + (" (posture ramp reused)" if reused else "")
    return out
