"""Warm starts: each FE solve of a sweep starts from the nearest finished neighbour's solution.

A :class:`WarmStart` travels along a chain of cases (:func:`cosim.sweep.cases.plan`)
from worker to worker with the case records. It keeps every solution of the
chain as a :class:`fem.solve.WarmGuess` (node deviations from the bones' rigid
motion) by posture; a new solve at that posture starts from the solution whose
sweep point (axis factors) is nearest to its own, so a chain that branches from
the nominal case continues the nominal equilibrium level by level. The loaded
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
import math
from typing import Any, Mapping

import numpy as np

from fem.solve import WarmGuess, warm_guess

__all__ = ["WarmStart", "point_of", "distance"]


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def point_of(labels: Mapping[str, Any]) -> dict[str, Any]:
    """The sweep point of a case from its labels: {axis: factor of the nominal value} (empty: nominal).

    An absolute level becomes the factor value / nominal when both are positive numbers
    (the labels carry the base config's value as ``nominal``), so every axis is measured
    from its nominal value; other levels stay as they are (compared as equal or not).
    """
    if "levels" in labels:
        return dict(labels["levels"])
    axis = labels.get("axis")
    if axis is None:
        return {}
    if labels.get("factor") is not None:
        return {axis: labels["factor"]}
    value, nominal = labels.get("value"), labels.get("nominal")
    if _number(value) and _number(nominal) and value > 0 and nominal > 0:
        return {axis: value / nominal}
    return {axis: value}


def distance(a: Mapping[str, Any], b: Mapping[str, Any]) -> float:
    """Sum over axes of |log f_a - log f_b| (missing: nominal, factor 1); other numbers
    |x - y|; anything else 0 if equal, else 1."""
    total = 0.0
    for key in set(a) | set(b):
        x, y = a.get(key, 1.0), b.get(key, 1.0)
        if _number(x) and _number(y):
            total += abs(math.log(x) - math.log(y)) if x > 0 and y > 0 else abs(x - y)
        else:
            total += 0.0 if x == y else 1.0
    return total


def _fingerprint(model) -> str:
    """Which mesh a solution belongs to (an axis may change the mesh: size, geometry)."""
    mesh = model.mesh
    return hashlib.sha1(np.ascontiguousarray(mesh.points).tobytes()
                        + np.ascontiguousarray(mesh.hexes).tobytes()).hexdigest()[:16]


def _posture_key(posture: Mapping[str, float]) -> tuple:
    return tuple(sorted((j, round(float(a), 9)) for j, a in posture.items()))


class WarmStart:
    """Solutions of the chain so far, by posture; answers :meth:`guess` for the next solve.

    The worker tells it the case it runs (:meth:`at`); the study runners call
    :meth:`guess` before and :meth:`solved` after each FE solve. :meth:`export`
    and :meth:`restore` move one case's solutions through the result store, so a
    resumed sweep rebuilds the carrier of its unfinished chains exactly.
    """

    def __init__(self) -> None:
        self._point: dict[str, Any] = {}
        self._case: str | None = None
        # (mesh fingerprint, posture key) -> [(point, tendons, WarmGuess, case id)], oldest first
        self._entries: dict[tuple, list] = {}
        self.used = 0

    def at(self, point: Mapping[str, Any], case_id: str | None = None) -> None:
        self._point, self._case = dict(point), case_id

    def guess(self, model, posture: Mapping[str, float], tendon_forces: Mapping[str, float]) -> WarmGuess | None:
        """The nearest solution at this posture on this mesh, or None (ties: the latest)."""
        entries = self._entries.get((_fingerprint(model), _posture_key(posture)))
        if not entries:
            return None
        tendons = frozenset(k for k, v in tendon_forces.items() if v)
        latest_first = entries[::-1]
        near = min(latest_first, key=lambda e: distance(e[0], self._point))
        same = [e for e in latest_first if e[1] == tendons and e[2].loaded is not None]
        loaded = min(same, key=lambda e: distance(e[0], self._point))[2].loaded if same else None
        self.used += 1
        return WarmGuess(near[2].unloaded, loaded)

    def solved(self, model, sol) -> None:
        """Keep a converged solution (one per case, point and tendons: the latest of a coupling loop)."""
        if not sol.converged:
            return
        tendons = frozenset(k for k, v in sol.tendon_forces.items() if v)
        self._add((_fingerprint(model), _posture_key(sol.posture)),
                  (dict(self._point), tendons, warm_guess(model, sol), self._case))

    def _add(self, key: tuple, entry: tuple) -> None:
        entries = [e for e in self._entries.get(key, []) if (e[0], e[1], e[3]) != (entry[0], entry[1], entry[3])]
        self._entries[key] = entries + [entry]

    def export(self, case_id: str) -> dict[str, np.ndarray]:
        """The solutions case ``case_id`` added, as named arrays (``meta``: JSON of their keys)."""
        meta, arrays = [], {}
        for (mesh, posture), entries in self._entries.items():
            for point, tendons, guess, case in entries:
                if case != case_id:
                    continue
                i = len(meta)
                arrays[f"unloaded_{i}"] = guess.unloaded
                if guess.loaded is not None:
                    arrays[f"loaded_{i}"] = guess.loaded
                meta.append({"mesh": mesh, "posture": [list(k) for k in posture], "point": point,
                             "tendons": sorted(tendons)})
        return {"meta": np.array(json.dumps(meta)), **arrays}

    def restore(self, arrays: Mapping[str, np.ndarray], case_id: str | None = None) -> None:
        """Add the solutions :meth:`export` wrote for a case finished before a resume."""
        for i, m in enumerate(json.loads(str(arrays["meta"]))):
            key = (m["mesh"], tuple((j, a) for j, a in m["posture"]))
            loaded = arrays.get(f"loaded_{i}")
            guess = WarmGuess(np.asarray(arrays[f"unloaded_{i}"]), None if loaded is None else np.asarray(loaded))
            self._add(key, (m["point"], frozenset(m["tendons"]), guess, case_id))
