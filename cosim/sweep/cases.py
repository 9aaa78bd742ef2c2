"""Expanding a sweep spec into cases: (base, overrides) pairs that run independently.

A case id is derived from the base config's hash and the case's overrides, so
it names the computation, not its position in the sweep: a resumed or edited
sweep finds the cases it already has.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..config import apply_overrides, config_hash, load_config, load_raw
from .spec import Axis, SweepSpec, base_value

__all__ = ["Case", "expand", "case_id", "plan", "point_of", "distance", "repeats"]

_SPLITTABLE = ("postures", "cases")


@dataclass(frozen=True)
class Case:
    """One unit of work: a base config file plus the overrides that make this case.

    ``labels`` say where the case sits in the sweep (configuration, axis, level,
    factor, split entry), for the reports; they do not enter the id.
    """

    id: str
    base: str
    config: str
    base_hash: str
    overrides: dict
    labels: dict = field(default_factory=dict)


def case_id(base_hash: str, overrides: dict) -> str:
    text = json.dumps({"base": base_hash, "overrides": overrides}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _levels(axis: Axis, raw: dict) -> list[tuple[Any, float | None]]:
    """(value, factor) per level; factor is None for absolute levels."""
    if axis.relative:
        nominal = base_value(raw, axis.path)
        return [(round(nominal * f, 12), f) for f in axis.levels]
    return [(v, None) for v in axis.levels]


_ABSENT = object()


def _base_or_absent(raw: dict, path: str) -> Any:
    try:
        return base_value(raw, path)
    except KeyError:
        return _ABSENT


def _points(spec: SweepSpec, raw: dict) -> list[tuple[dict, dict]]:
    """(overrides, labels) per axis point; one-at-a-time keeps the nominal point once."""
    if not spec.axes:
        return [({}, {})]
    levels = [_levels(a, raw) for a in spec.axes]
    out: list[tuple[dict, dict]] = []
    if spec.mode == "factorial":
        for combo in itertools.product(*levels):
            over = {a.path: v for a, (v, _) in zip(spec.axes, combo)}
            labels = {"levels": {a.label: (f if f is not None else v) for a, (v, f) in zip(spec.axes, combo)}}
            out.append((over, labels))
        return out
    out.append(({}, {"axis": None, "factor": 1.0 if all(a.relative for a in spec.axes) else None}))
    for axis, lv in zip(spec.axes, levels):
        nominal = _base_or_absent(raw, axis.path)
        for value, factor in lv:
            if (abs(factor - 1.0) < 1e-12) if factor is not None else (value == nominal):
                continue   # the nominal point, run once above
            labels = {"axis": axis.label, "path": axis.path, "value": value, "factor": factor}
            if factor is None and nominal is not _ABSENT:  # an absolute level: its distance from nominal
                labels["nominal"] = nominal
            out.append(({axis.path: value}, labels))
    return out


def _splits(spec: SweepSpec, raw: dict) -> list[tuple[dict, dict]]:
    """One override per posture / case entry of the study, or no split."""
    study = raw.get("study", {})
    if spec.split and isinstance(study, dict):
        for key in _SPLITTABLE:
            entries = study.get(key)
            if isinstance(entries, list) and len(entries) > 1:
                return [({f"study.{key}": [entry]}, {"split": entry.get("name", str(i)) if isinstance(entry, dict)
                                                      else str(i)}) for i, entry in enumerate(entries)]
    return [({}, {})]


def expand(spec: SweepSpec) -> list[Case]:
    """Every case of the sweep, in a fixed order: base, configuration, axis point, split."""
    cases: list[Case] = []
    configurations = dict(spec.configurations) or {"": {}}
    for name, base in spec.all_bases.items():
        raw = apply_overrides(load_raw(base.config), list(base.overrides.items()))
        bhash = config_hash(load_config(base.config))
        points, splits = _points(spec, raw), _splits(spec, raw)
        for (cname, cover), (pover, plabels), (sover, slabels) in itertools.product(
                configurations.items(), points, splits):
            overrides = {**dict(base.overrides), **dict(cover), **pover, **sover}
            labels = {"base": name, **({"configuration": cname} if cname else {}), **plabels, **slabels}
            cases.append(Case(case_id(bhash, overrides), name, base.config, bhash, overrides, labels))
    return cases


def _posture_override(case: Case) -> dict | None:
    """The case's (first) overridden posture entry without its name (what it computes), else None."""
    entry = case.overrides.get("study.postures")
    if isinstance(entry, list) and entry and isinstance(entry[0], dict):
        return {k: v for k, v in entry[0].items() if k != "name"}
    return None


def _names_measured_data(case: Case, raw_of: dict) -> bool:
    """Whether the case's study reads measured data, which it matches by posture name."""
    if "study.measured_file" in case.overrides:
        return bool(case.overrides["study.measured_file"])
    if case.config not in raw_of:
        study = load_raw(case.config).get("study")
        raw_of[case.config] = bool(study.get("measured_file")) if isinstance(study, dict) else False
    return raw_of[case.config]


def repeats(cases: list[Case]) -> dict[str, Case]:
    """Cases that repeat an earlier case's computation: id -> the first case that makes it.

    A posture split keys on the posture, not its name (the reference study lists postures 5/6
    and 8/9 twice): such a case is not solved again, its record is its twin's
    (:func:`cosim.sweep.run.repeated_record`), as a study solves a repeated posture once.
    Not when the study reads measured data (matched by posture name, so the records differ).
    """
    first: dict[str, Case] = {}
    out: dict[str, Case] = {}
    measured: dict[str, bool] = {}
    for c in cases:
        posture = _posture_override(c)
        if posture is None or len(c.overrides["study.postures"]) != 1 or _names_measured_data(c, measured):
            continue
        over = {**c.overrides, "study.postures": [posture]}
        key = json.dumps({"base": c.base_hash, "config": c.config, "overrides": over}, sort_keys=True, default=str)
        twin = first.setdefault(key, c)
        if twin is not c and twin.id != c.id:   # (equal ids: one computation listed twice, solved as before)
            out[c.id] = twin
    return out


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


def _family(case: Case) -> tuple:
    """Cases that solve the same FE posture: same base and configuration, same split posture.

    A posture split keys on the posture itself, not its name (the reference
    study's postures 5/6 and 8/9 are the same), a case split (the muscles of a
    held-finger study) shares the study's one posture.
    """
    posture = _posture_override(case)
    shape = json.dumps(posture, sort_keys=True, default=str) if posture is not None else None
    return (case.base, case.labels.get("configuration"), shape)


def plan(cases: list[Case], warm_start: bool) -> list[tuple[list[Case], int | None]]:
    """Chains of cases, each with the index of the chain whose warm-start carrier seeds it.

    Without warm starts every case is its own chain. With them, each family of
    cases at one FE posture (:func:`_family`) is a tree: its nominal cases first
    (the first of them solved from rest), then one chain per axis seeded by the nominal chain, its
    levels ordered outward from nominal (1.1, 0.9, 1.2, 0.8, ...) so that each
    level starts from the solution of the level next to it
    (:class:`cosim.sweep.warm.WarmStart` picks the nearest). The chains of a
    family run in parallel once its nominal chain has finished.
    """
    if not warm_start:
        return [([c], None) for c in cases]
    families: dict[tuple, list[Case]] = {}
    for c in cases:
        families.setdefault(_family(c), []).append(c)
    out: list[tuple[list[Case], int | None]] = []
    for members in families.values():
        nominal = [c for c in members if not point_of(c.labels)]
        root = None
        if nominal:
            root = len(out)
            out.append((nominal, None))
        branches: dict[Any, list[Case]] = {}
        for c in members:
            if point_of(c.labels):
                branches.setdefault(c.labels.get("axis"), []).append(c)
        for branch in branches.values():  # stable: equally far levels keep the expansion order
            branch.sort(key=lambda c: round(distance(point_of(c.labels), {}), 9))
            out.append((branch, root))
    return out
