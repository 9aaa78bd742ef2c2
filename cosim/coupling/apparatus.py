"""What stands in for the represented muscles: the apparatus protocol and the FE implementation.

The protocol is the whole contract of a custom coupling partner. Each
evaluation receives

* ``posture``: joint angles [rad] by joint name (the shared anatomy's free joints),
* ``tendon_forces``: forces [N] at the apparatus's tendon ends by tendon name
  (``EDC``, ``FPI``, ``LUM``; the EI pulls on the EDC end),

and returns the joint moments [N m] the apparatus exerts about each joint
axis on the bones distal to it (flexion positive), with the moments of the
same posture at zero tendon force subtracted (the reference study's passive
run). :class:`FeApparatus` answers with the FE model; anything with a
``joint_moments`` method of that signature can replace it (see the README).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Protocol, runtime_checkable

import numpy as np

from ..core.errors import ConvergenceError

__all__ = ["Apparatus", "FeApparatus", "SolveRecord", "SolverStats", "solves_of", "tendon_forces_of"]


@runtime_checkable
class Apparatus(Protocol):
    """A coupling partner. Optionally it also has ``solves() -> Sequence[SolveRecord]``: every
    solve so far, oldest first, which the studies report as its solver statistics."""

    def joint_moments(self, posture: Mapping[str, float],
                      tendon_forces: Mapping[str, float]) -> Mapping[str, float]:
        """Joint moments [N m] (flexion positive) for joint angles [rad] and tendon forces [N]."""
        ...


def solves_of(apparatus: Any) -> tuple[SolveRecord, ...]:
    """The solves a partner reports (none for a partner without ``solves``)."""
    report = getattr(apparatus, "solves", None)
    return tuple(report()) if callable(report) else ()


def tendon_forces_of(muscle_forces: Mapping[str, float], fe_tendon: Mapping[str, str]) -> dict[str, float]:
    """Forces at the apparatus's tendon ends from muscle forces (muscles sharing an end add up)."""
    out: dict[str, float] = {}
    for muscle, force in muscle_forces.items():
        end = fe_tendon[muscle]
        out[end] = out.get(end, 0.0) + float(force)
    return out


@dataclass(frozen=True)
class SolveRecord:
    """One FE solve of a coupling partner: where, under what load, how it went."""

    posture_deg: Mapping[str, float]
    tendon_forces_N: Mapping[str, float]
    converged: bool
    newton_iterations: int
    wall_time_s: float
    warm_start: bool

    def as_dict(self) -> dict[str, Any]:
        return {"posture_deg": dict(self.posture_deg), "tendon_forces_N": dict(self.tendon_forces_N),
                "converged": self.converged, "newton_iterations": self.newton_iterations,
                "wall_time_s": self.wall_time_s, "warm_start": self.warm_start}


@dataclass(frozen=True)
class SolverStats:
    """Totals over FE solves: count, Newton iterations, wall time [s], whether any was warm-started."""

    solves: int
    newton_iterations: int
    wall_time_s: float
    warm_start: bool

    @classmethod
    def of(cls, records: Iterable[SolveRecord]) -> SolverStats:
        records = list(records)
        return cls(solves=len(records), newton_iterations=sum(r.newton_iterations for r in records),
                   wall_time_s=sum(r.wall_time_s for r in records),
                   warm_start=any(r.warm_start for r in records))

    def as_dict(self) -> dict[str, Any]:
        return {"solves": self.solves, "newton_iterations": self.newton_iterations,
                "wall_time_s": self.wall_time_s, "warm_start": self.warm_start}


class FeApparatus:
    """The FE extensor apparatus as a coupling partner (one FE solve per evaluation).

    Each evaluation solves the posture ramp and then the force ramp
    (:func:`fem.solve.solve_posture`); the moments of the unloaded state at the
    end of the posture ramp are the passive run that is subtracted. Consecutive
    evaluations at the same posture (the cases of a held-finger study) reuse the
    posture ramp and its passive moments. A solve that does not converge raises
    :class:`cosim.core.errors.ConvergenceError` with the solver's message (step,
    posture, residual). With ``subtract_passive=False`` the moments include the
    passive ones (the apparatus resisting a movement). ``warm_start`` (a sweep's
    :class:`cosim.sweep.warm.WarmStart`) offers each new posture a neighbouring
    case's solution to start from.
    """

    def __init__(self, model, keep_last_solution: bool = False, subtract_passive: bool = True,
                 warm_start=None):
        self.model = model
        self.warm_start = warm_start
        self.subtract_passive = subtract_passive
        self.keep_last_solution = keep_last_solution
        self._records: list[SolveRecord] = []
        self._last = None       # the last solution, when keep_last_solution
        self._unloaded = None   # (solution, its passive moments) of the last posture solved

    def solves(self) -> tuple[SolveRecord, ...]:
        """Every FE solve so far, oldest first."""
        return tuple(self._records)

    def take_last_solution(self):
        """The last solution (:class:`fem.solve.FESolution`) kept since the last call, or None."""
        last, self._last = self._last, None
        return last

    def joint_moments(self, posture: Mapping[str, float],
                      tendon_forces: Mapping[str, float]) -> dict[str, float]:
        from fem.outputs import state_report
        from fem.solve import solve_posture
        joints = self.model.joints
        forces = {k: float(v) for k, v in tendon_forces.items() if abs(v) > 0.0}
        if not forces and self.subtract_passive:
            return {j: 0.0 for j in joints}
        start = time.perf_counter()
        at = {j: float(posture.get(j, 0.0)) for j in joints}
        reuse = self._unloaded if self._unloaded is not None and self._unloaded[0].posture == at else None
        guess = self.warm_start.guess(self.model, at, forces) if self.warm_start is not None else None
        sol = solve_posture(self.model, at, forces, unloaded=reuse[0] if reuse else None, warm=guess)
        if self.warm_start is not None:
            self.warm_start.solved(self.model, sol)
        elapsed = time.perf_counter() - start
        self._records.append(SolveRecord(posture_deg={j: float(np.degrees(a)) for j, a in at.items()},
                                         tendon_forces_N=forces, converged=sol.converged,
                                         newton_iterations=sol.newton_iterations, wall_time_s=elapsed,
                                         warm_start=guess is not None))
        if not sol.converged:
            raise ConvergenceError(f"FE apparatus: {sol.message}")
        if reuse is None:
            passive = state_report(self.model, sol.u_unloaded, at)["joint_moments_Nm"]
            self._unloaded = reuse = (sol, passive)
        if self.keep_last_solution:
            self._last = sol
        loaded = state_report(self.model, sol.u_loaded, at)["joint_moments_Nm"]
        if not self.subtract_passive:
            return dict(loaded)
        return {j: loaded[j] - reuse[1][j] for j in joints}
