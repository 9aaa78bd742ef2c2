"""Warm starts: each FE solve of a sweep starts from the nearest finished neighbour's solution.

A :class:`WarmStart` travels along a chain of cases (:func:`cosim.sweep.cases.plan`)
from worker to worker with the case records. It keeps the solutions of the
chain (one per case and tendons: the latest of a coupling loop) as
:class:`fem.solve.WarmGuess` (node deviations from the bones' rigid motion) by
mesh and posture; a new solve at that posture starts from the solution whose
sweep point (axis factors) is nearest to its own, extrapolated along the chain's
line when the level before it lies on that line (:func:`_secant`), so a chain that
branches from the nominal case continues the nominal equilibrium level by level. The loaded
state is offered only for the same tendons (the force ramp of another muscle
would start from the wrong side).

Why this matters beyond speed: at MCP 60 deg the hood has more than one
equilibrium (README, path dependence). Continued from the nominal solution, a
modulus variant stays on the nominal branch, so the sweep measures the effect
of the modulus, not of a jump between branches.
"""
from __future__ import annotations

import hashlib
import json
from typing import Any, Mapping, NamedTuple

import numpy as np

from fem.solve import WarmGuess, warm_guess
from .cases import distance

__all__ = ["WarmStart"]


class _Entry(NamedTuple):
    point: dict          # sweep point of the case that solved it (cosim.sweep.cases.point_of)
    tendons: frozenset   # tendons under load
    guess: WarmGuess
    case: str | None     # case id


def _tendons(forces: Mapping[str, float]) -> frozenset:
    return frozenset(k for k, v in forces.items() if v)


def _fingerprint(model) -> str:
    """Which mesh a solution belongs to (an axis may change the mesh: size, geometry)."""
    mesh = model.mesh
    return hashlib.sha1(np.ascontiguousarray(mesh.points).tobytes()
                        + np.ascontiguousarray(mesh.hexes).tobytes()).hexdigest()[:16]


def _posture_key(posture: Mapping[str, float]) -> tuple:
    return tuple(sorted((j, round(float(a), 9)) for j, a in posture.items()))


def _log_point(point: Mapping[str, Any], keys) -> np.ndarray | None:
    """log factors of ``point`` over ``keys`` (missing: nominal, 1), None if a level is not a positive number."""
    out = []
    for k in keys:
        x = point.get(k, 1.0)
        if not isinstance(x, (int, float)) or isinstance(x, bool) or x <= 0:
            return None
        out.append(np.log(x))
    return np.array(out)


def _extrapolation(ahead: np.ndarray, backs: list[np.ndarray], min_cos: float) -> tuple[int, float] | None:
    """(index, factor) of the nearest step ``backs[i]`` (from an earlier state to the nearest one)
    that lies on the line of ``ahead`` (from the nearest state to the target, the cosine of the two
    at least ``min_cos``) and is 0.5-2 times as long; the state at the target is then
    ``s1 + factor (s1 - s_i)``. None if there is no such step."""
    h = float(np.linalg.norm(ahead))
    best, best_gap = None, np.inf
    for i, back in enumerate(backs):
        g = float(np.linalg.norm(back))
        if 0.5 * h <= g <= 2.0 * h and float(ahead @ back) >= min_cos * h * g and g < best_gap:
            best, best_gap = i, g
    if best is None:
        return None
    return best, float(ahead @ backs[best]) / (best_gap * best_gap)


def _secant(entries: list[_Entry], target: Mapping[str, Any], state) -> np.ndarray:
    """``state`` of the entry nearest to ``target``, extrapolated linearly to ``target`` from the
    nearest entry behind it on the line through both (a chain walking outward from nominal:
    levels 1 and 0.9 predict 0.8); the nearest entry's state when there is none.

    Why: the secant starts Newton nearer the equilibrium than the neighbour's state does, on
    the branch the chain follows (a quadratic predictor from three levels saved nothing more).
    """
    nearest = min(entries, key=lambda e: distance(e.point, target))
    keys = sorted({*target, *nearest.point})
    t, p1 = _log_point(target, keys), _log_point(nearest.point, keys)
    if t is None or p1 is None or not np.any(t != p1):
        return state(nearest)
    earlier = [(e, p) for e in entries if e is not nearest and not set(e.point) - set(keys)
               for p in [_log_point(e.point, keys)] if p is not None]
    found = _extrapolation(t - p1, [p1 - p for _, p in earlier], 1.0 - 1e-9)   # on the line itself
    if found is None:
        return state(nearest)
    s1 = state(nearest)
    return s1 + (s1 - state(earlier[found[0]][0])) * found[1]


class WarmStart:
    """Solutions of the chain so far, by posture; answers :meth:`guess` for the next solve.

    The worker tells it the case it runs (:meth:`at`); the study runners call
    :meth:`guess` before and :meth:`solved` after each FE solve. :meth:`export`
    and :meth:`restore` move one case's solutions through the result store, so a
    resumed sweep rebuilds the carrier of its unfinished chains exactly.
    """

    def __init__(self, across_postures: float = 0.0, same_joints: tuple[str, ...] = (), *,
                 offer: bool = True) -> None:
        self._point: dict[str, Any] = {}
        self.offer = offer   # False: collect the solutions only, every solve from rest
        self._case: str | None = None
        self._entries: dict[tuple, list[_Entry]] = {}   # (mesh fingerprint, posture key) -> oldest first
        self.across_postures, self.same_joints = float(across_postures), tuple(same_joints)
        self.used = 0

    def at(self, point: Mapping[str, Any], case_id: str | None = None) -> None:
        self._point, self._case = dict(point), case_id

    def guess(self, model, posture: Mapping[str, float], tendon_forces: Mapping[str, float]) -> WarmGuess | None:
        """The nearest solution at this posture on this mesh, or None (ties: the latest).

        With ``across_postures`` > 0 [rad], a posture solved for the first time starts from the
        solutions of the nearest posture solved before (largest joint-angle difference at most
        that, the ``same_joints`` at equal angles): its deviations from the bones' rigid motion
        carried to this posture.
        """
        if not self.offer:
            return None
        mesh = _fingerprint(model)
        entries = self._entries.get((mesh, _posture_key(posture)), [])[::-1]
        carried = None
        if not entries and self.across_postures > 0:
            carried = self._nearest_posture(mesh, posture)
            entries = self._entries[carried][::-1] if carried is not None else []
        if not entries:
            return None
        tendons = _tendons(tendon_forces)
        same = [e for e in entries if e.tendons == tendons and e.guess.loaded is not None]
        self.used += 1
        unloaded = _secant(entries, self._point, lambda e: e.guess.unloaded)
        loaded = _secant(same, self._point, lambda e: e.guess.loaded) if same else None
        if carried is not None:   # the loaded state moves with the unloaded one (its load increment kept)
            moved = self._along_postures(mesh, posture, carried, unloaded)
            unloaded, loaded = moved, None if loaded is None else loaded + (moved - unloaded)
        return WarmGuess(unloaded, loaded)

    def _reachable(self, posture: Mapping[str, float], key: tuple) -> float:
        """Largest joint-angle difference between ``posture`` and a solved posture key (inf when a
        ``same_joints`` angle differs)."""
        other = dict(key[1])
        if any(abs(float(posture.get(j, 0.0)) - other.get(j, 0.0)) > 1e-9 for j in self.same_joints):
            return np.inf
        return max(abs(float(posture.get(j, 0.0)) - other.get(j, 0.0)) for j in {*posture, *other})

    def _nearest_posture(self, mesh: str, posture: Mapping[str, float]) -> tuple | None:
        """The key of the nearest posture solved before within ``across_postures``, or None."""
        near = [(self._reachable(posture, k), i, k) for i, k in enumerate(self._entries) if k[0] == mesh]
        best = min((n for n in near if n[0] <= self.across_postures), default=None)
        return best[2] if best is not None else None

    def _along_postures(self, mesh: str, posture: Mapping[str, float], nearest: tuple,
                        state: np.ndarray) -> np.ndarray:
        """``state`` (the unloaded deviations carried from the solved posture ``nearest``)
        extrapolated to ``posture`` from a posture solved before it on nearly the same line (the
        path of a movement), at most twice as far back as the step ahead and itself within
        ``across_postures`` of ``posture`` (a coarse grid's postures are not extrapolated across
        its spacing); unchanged if none. At each posture the solution of the sweep point nearest
        to this one is used, as for the nearest posture."""
        joints = sorted({*posture, *dict(nearest[1])})
        at = lambda key: np.array([dict(key[1]).get(j, 0.0) for j in joints])  # noqa: E731
        q1 = at(nearest)
        earlier = [k for k in self._entries if k[0] == mesh and k != nearest
                   and self._reachable(posture, k) <= self.across_postures]
        found = _extrapolation(np.array([float(posture.get(j, 0.0)) for j in joints]) - q1,
                               [q1 - at(k) for k in earlier], 0.95)
        if found is None:
            return state
        behind = _secant(self._entries[earlier[found[0]]][::-1], self._point, lambda e: e.guess.unloaded)
        return state + (state - behind) * found[1]

    def solved(self, model, sol) -> None:
        """Keep a converged solution (one per case, point and tendons: the latest of a coupling loop)."""
        if sol.converged:
            self._add((_fingerprint(model), _posture_key(sol.posture)),
                      _Entry(dict(self._point), _tendons(sol.tendon_forces), warm_guess(model, sol), self._case))

    def _add(self, key: tuple, entry: _Entry) -> None:
        same = lambda e: (e.point, e.tendons, e.case) == (entry.point, entry.tendons, entry.case)  # noqa: E731
        self._entries[key] = [e for e in self._entries.get(key, []) if not same(e)] + [entry]

    def export(self, case_id: str) -> dict[str, np.ndarray]:
        """The solutions case ``case_id`` added, as named arrays (``meta``: JSON of their keys)."""
        meta, arrays = [], {}
        for (mesh, posture), entries in self._entries.items():
            for e in entries:
                if e.case != case_id:
                    continue
                i = len(meta)
                arrays[f"unloaded_{i}"] = e.guess.unloaded
                if e.guess.loaded is not None:
                    arrays[f"loaded_{i}"] = e.guess.loaded
                meta.append({"mesh": mesh, "posture": [list(k) for k in posture], "point": e.point,
                             "tendons": sorted(e.tendons)})
        return {"meta": np.array(json.dumps(meta)), **arrays}

    def restore(self, arrays: Mapping[str, np.ndarray], case_id: str | None = None) -> None:
        """Add the solutions :meth:`export` wrote for a case finished before a resume."""
        for i, m in enumerate(json.loads(str(arrays["meta"]))):
            key = (m["mesh"], tuple((j, a) for j, a in m["posture"]))
            loaded = arrays.get(f"loaded_{i}")
            guess = WarmGuess(np.asarray(arrays[f"unloaded_{i}"]), None if loaded is None else np.asarray(loaded))
            self._add(key, _Entry(m["point"], frozenset(m["tendons"]), guess, case_id))
