"""The sweep spec: which base studies, which axes and configurations, how to combine them.

A sweep file is YAML validated by the project's schema language, so a mistake
is reported like any config mistake: file, dotted key path, value, what is
allowed. Every override path is also tried on its base config, so a typo in
``fem.regions.central_band.modulus_MPa`` is caught (with a suggestion) before
any case runs.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Iterator

from .. import yamlio
from ..config import _at_or_below, _override_key, _split_path, apply_overrides, load_raw, validate
from ..core.errors import ConfigError, ConfigProblem
from ..study_config import NAME_RULE, is_safe_name
from ..core.schema import (AnyValue, Boolean, FilePath, Mapping, Nested, Number, Reading, Sequence, Text, build,
                           setting)

__all__ = ["SweepSpec", "Axis", "Base", "Range", "load_spec", "base_value"]

MODES = ("one_at_a_time", "factorial")


@dataclass(frozen=True, kw_only=True)
class Range:
    """Inclusive arithmetic range: start, start + step, ..., stop."""

    start: float = setting(Number(), doc="first level")
    stop: float = setting(Number(), doc="last level (included)")
    step: float = setting(Number(gt=0), doc="spacing of the levels")

    def _check(self) -> Iterator[tuple]:
        if self.stop < self.start:
            yield ("stop", self.stop, f"must not be below start ({self.start:g})", f">= {self.start:g}")

    def levels(self) -> list[float]:
        n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
        return [round(self.start + i * self.step, 12) for i in range(n)]


@dataclass(frozen=True, kw_only=True)
class Axis:
    """One swept config value: a dotted path and its levels (values or a range)."""

    path: str = setting(Text(), doc="dotted config path, e.g. fem.regions.central_band.modulus_MPa")
    values: tuple | None = setting(Sequence(AnyValue(), min_len=1), None, optional=True, doc="the levels")
    range: Range | None = setting(Nested(Range), None, optional=True, doc="the levels as a range")
    relative: bool = setting(Boolean(), False, doc="levels are factors of the base config's value "
                             "(0.5 = 50 % of nominal)")
    name: str = setting(Text(), "", doc="label in reports; default: the path's second-last part")

    def _check(self) -> Iterator[tuple]:
        if (self.values is None) == (self.range is None):
            yield ("", self.path, "give exactly one of values and range", "values | range")
        if self.relative and self.values is not None and not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values):
            yield ("values", list(self.values), "relative levels must be numbers", "list of factors")

    @property
    def levels(self) -> list:
        return list(self.values) if self.values is not None else self.range.levels()

    @property
    def label(self) -> str:
        parts = self.path.split(".")
        return self.name or (parts[-2] if len(parts) > 1 else parts[0])


@dataclass(frozen=True, kw_only=True)
class Base:
    """A base study config and the overrides every case of it gets."""

    config: str = setting(FilePath(), doc="study config (relative to the sweep file)")
    overrides: object = setting(Mapping(AnyValue()), factory=dict, doc="dotted path -> value, applied to every "
                                "case of this base (e.g. study.write_fields: false)")


@dataclass(frozen=True, kw_only=True)
class ReportKeys:
    """Where the report finds its numbers in a case's results (dotted keys into a record)."""

    strain: str = setting(Text(), "strain_percent", doc="slip strains (a mapping with CS and TS) [%]")
    magnitude: str = setting(Text(), "cosimulated.magnitude_N", doc="fingertip force magnitude [N]")
    direction: str = setting(Text(), "cosimulated.direction_deg", doc="fingertip force direction "
                             "in the sagittal plane [deg]")
    ratio: str = setting(Text(), "slip_force_ratio", doc="load-induced terminal : central slip force "
                         "ratio [-] (Lee et al. 2008, J Biomech Eng, report about 1.7)")
    reference_configuration: str = setting(Text(), "", doc="configuration the others are compared "
                                           "with; default: the first")


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """A sensitivity sweep: bases x configurations x axis levels, split into independent cases."""

    description: str = setting(Text(), "", doc="free text")
    base: str | None = setting(FilePath(), None, optional=True, doc="one base study config "
                               "(shorthand for bases with one entry named after the file)")
    bases: object = setting(Mapping(Nested(Base)), factory=dict, doc="several named base studies")
    mode: str = setting(Text(MODES), "one_at_a_time", doc="one_at_a_time: each axis alone, the "
                        "others nominal (the nominal case once); factorial: every combination")
    axes: tuple = setting(Sequence(Nested(Axis)), (), doc="swept config values")
    configurations: object = setting(Mapping(Mapping(AnyValue())), factory=dict, doc="named override sets "
                                     "(e.g. adhesion configurations), crossed with the axes")
    split: bool = setting(Boolean(), True, doc="split a study's postures (study.postures) or cases "
                          "(study.cases) into one sweep case each, so they run in parallel")
    warm_start: bool = setting(Boolean(), False, doc="start each FE solve from a neighbour's solution: "
                               "per FE posture the nominal cases first (from rest), then each axis's levels "
                               "outward from nominal, each from the nearest finished level (the cases of one "
                               "axis and posture then run in sequence; cosim.sweep.cases.plan)")
    report: ReportKeys = setting(Nested(ReportKeys), factory=ReportKeys, doc="result keys the report reads")

    def _check(self) -> Iterator[tuple]:
        if (self.base is None) == (not self.bases):
            yield ("", None, "give exactly one of base and bases", "base: FILE | bases: {NAME: {config: FILE}}")
        for name in self.configurations:   # plots are named after configurations
            if not is_safe_name(name):
                yield (f"configurations.{name}", name, "not a safe file name (the name is used in output "
                       "file names)", NAME_RULE)

    @property
    def all_bases(self) -> dict[str, Base]:
        if self.base is not None:
            return {os.path.splitext(os.path.basename(self.base))[0]: Base(config=self.base, overrides={})}
        return dict(self.bases)


def base_value(raw: dict, dotted: str) -> Any:
    """The value at ``dotted`` in a raw config; KeyError if absent."""
    node: Any = raw
    for part in _split_path(dotted):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise KeyError(dotted)
        elif not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def load_spec(path: str) -> SweepSpec:
    """Read and validate a sweep file; raise :class:`ConfigError` listing every problem."""
    source = os.path.basename(path)
    if not os.path.isfile(path):
        raise ConfigError(ConfigProblem("", path, "sweep file not found"))
    raw = yamlio.read(path, source)
    if raw is None:
        raw = {}
    reading = Reading(base_dir=os.path.dirname(os.path.abspath(path)))
    spec = build(SweepSpec, raw, "", reading)
    problems = reading.problems
    if not problems:
        problems += _check_paths(spec)
    if problems:
        for p in problems:
            p.source = p.source or source
        raise ConfigError(problems)
    return spec


def _check_paths(spec: SweepSpec) -> list[ConfigProblem]:
    """Try every override on every base config, so bad paths and values fail before running."""
    problems: list[ConfigProblem] = []
    for name, base in spec.all_bases.items():
        raw = load_raw(base.config)
        folder = os.path.dirname(base.config)
        trials: list[tuple[str, list[tuple[str, Any]]]] = [
            (f"bases.{name}.overrides", list(base.overrides.items()))]
        trials += [(f"configurations.{c}", list(o.items())) for c, o in spec.configurations.items()]
        for i, axis in enumerate(spec.axes):
            where = f"axes[{i}]"
            if axis.relative:
                try:
                    nominal = base_value(raw, axis.path)
                except KeyError:
                    problems.append(ConfigProblem(f"{where}.path", axis.path, f"relative axis: no value "
                                                  f"at this path in {os.path.basename(base.config)}"))
                    continue
                if not isinstance(nominal, (int, float)) or isinstance(nominal, bool):
                    problems.append(ConfigProblem(f"{where}.path", nominal, "relative axis: the base "
                                                  "value is not a number"))
                    continue
                trials += [(where, [(axis.path, nominal * f)]) for f in (min(axis.levels), max(axis.levels))]
            else:
                trials += [(where, [(axis.path, v)]) for v in axis.levels]
        found: dict[tuple, list] = {}   # one problem per entry of the spec, however many levels share it
        for where, overrides in trials:
            try:
                validate(apply_overrides(raw, overrides), source=os.path.basename(base.config), base_dir=folder)
            except ConfigError as exc:
                keys = [_override_key(item) for item in overrides]
                for p in exc.problems:
                    if p.source.startswith("override ") or any(k and _at_or_below(p.path, k) for k in keys):
                        p.source = ""   # the sweep's own value: the entry ``where`` names it
                    seen = found.setdefault((where, p.path, p.problem), [p, 0])
                    seen[1] += seen[0] is not p
        for (where, _, _), (p, more) in found.items():
            extra = f" (and at {more} more level{'s' if more > 1 else ''})" if more else ""
            problems.append(ConfigProblem(where, ConfigProblem.MISSING,  # type: ignore[attr-defined]
                                          f"on base {name!r}: {p}{extra}"))
    return problems
