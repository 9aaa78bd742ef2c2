"""Sweep reports: summary.json, CSV tables and the findings the reference study reports.

Findings (Jadelis et al. 2023, sections 3.1-3.2): slip-strain ranges per posture across the
modulus levels; the ranges of the load-induced TS : CS slip force ratio per posture (the
trade against Lee et al. 2008's ratio, about 1.7); the largest fingertip-force magnitude and
direction changes with modulus per muscle; the effect of each adhesion configuration relative to
the reference one (all adhesions); and each axis's influence (tornado).
Result keys are read by dotted path (``report:`` in the spec), so any study
type whose records carry those keys is reported.
"""
from __future__ import annotations

import hashlib
import json
import os
from typing import Any

from ..results import versions, write_csv, write_json
from .cases import Case
from .spec import SweepSpec

__all__ = ["rows", "findings", "write_reports", "sweep_hash", "warm_start_saving"]

_STRAINS = ("CS", "TS")
_RATIO = "slip_force_ratio"


def _get(record: dict, dotted: str) -> Any:
    node: Any = record
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _angle_diff(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0


def sweep_hash(cases: list[Case]) -> str:
    """Hash of the sweep: its base config hashes and case ids (order-free)."""
    text = json.dumps(sorted((c.base_hash, c.id) for c in cases), separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def rows(spec: SweepSpec, records: list[dict]) -> list[dict]:
    """One flat row per (sweep case, study record): labels and the reported quantities."""
    keys = spec.report
    out = []
    for rec in records:
        labels = rec.get("labels", {})
        for name, r in rec.get("results", {}).items():
            strain = _get(r, keys.strain) or {}
            out.append({"case_id": rec["id"], "base": rec.get("base"), "configuration": labels.get("configuration", ""),
                        "axis": labels.get("axis") or "", "factor": labels.get("factor"),
                        "value": labels.get("value"), "record": name, "status": rec.get("status"),
                        "CS": strain.get("CS"), "TS": strain.get("TS"), "slip_force_ratio": _get(r, keys.ratio),
                        "magnitude": _get(r, keys.magnitude), "direction": _get(r, keys.direction),
                        "newton_iterations": r.get("newton_iterations"), "same_as": rec.get("same_as") or ""})
    return out


def _nominal(rs: list[dict], reference: str) -> dict[str, dict]:
    """Record name -> the nominal row (no axis moved) of the reference configuration."""
    return {r["record"]: r for r in rs if not r["axis"] and r["configuration"] == reference and r["status"] == "ok"}


def findings(spec: SweepSpec, rs: list[dict]) -> dict:
    """Strain ranges, force changes with the axes, configuration effects, axis influence."""
    configs = list(spec.configurations)
    reference = spec.report.reference_configuration or (configs[0] if configs else "")
    ok = [r for r in rs if r["status"] == "ok"]
    nominal = _nominal(ok, reference)
    swept = [r for r in ok if r["configuration"] == reference]
    out: dict[str, Any] = {"reference_configuration": reference}

    strain = _ranges(swept, nominal, _STRAINS)
    if strain:
        out["strain_ranges_percent"] = strain
        out["strain_range_all_postures_percent"] = {
            key: [min(p[key]["min"] for p in strain.values() if key in p),
                  max(p[key]["max"] for p in strain.values() if key in p)]
            for key in _STRAINS if any(key in p for p in strain.values())}
    ratio = {name: per[_RATIO] for name, per in _ranges(swept, nominal, (_RATIO,)).items()}
    if ratio:
        out["slip_force_ratio_ranges"] = ratio
        out["slip_force_ratio_range_all_postures"] = [min(p["min"] for p in ratio.values()),
                                                      max(p["max"] for p in ratio.values())]

    forces: dict[str, dict] = {}
    for r in swept:
        if r["magnitude"] is None:
            continue
        f = forces.setdefault(r["record"], {"magnitude_min": r["magnitude"], "magnitude_max": r["magnitude"],
                                            "direction_min": r["direction"], "direction_max": r["direction"]})
        f["magnitude_min"], f["magnitude_max"] = min(f["magnitude_min"], r["magnitude"]), max(f["magnitude_max"], r["magnitude"])
        if r["direction"] is not None:
            f["direction_min"] = min(f["direction_min"], r["direction"])
            f["direction_max"] = max(f["direction_max"], r["direction"])
        base = nominal.get(r["record"])
        if base is not None:
            f["nominal_magnitude"], f["nominal_direction"] = base["magnitude"], base["direction"]
            f["largest_magnitude_change"] = max(f.get("largest_magnitude_change", 0.0),
                                                abs(r["magnitude"] - base["magnitude"]))
            if r["direction"] is not None and base["direction"] is not None:
                f["largest_direction_change_deg"] = max(f.get("largest_direction_change_deg", 0.0),
                                                        abs(_angle_diff(r["direction"], base["direction"])))
    if forces:
        out["fingertip_forces"] = forces

    effects: dict[str, dict] = {}
    for r in ok:
        base = nominal.get(r["record"])
        if r["axis"] or r["configuration"] == reference or base is None or r["magnitude"] is None:
            continue
        e = {"magnitude": r["magnitude"], "direction": r["direction"],
             "magnitude_change": r["magnitude"] - base["magnitude"]}
        if r["direction"] is not None and base["direction"] is not None:
            e["direction_change_deg"] = _angle_diff(r["direction"], base["direction"])
        effects.setdefault(r["configuration"], {})[r["record"]] = e
    if effects:
        out["configuration_effects"] = effects
    if spec.mode == "one_at_a_time" and spec.axes:
        out["influence"] = _influence(swept, nominal)
    return out


def _ranges(swept: list[dict], nominal: dict[str, dict], keys: tuple[str, ...]) -> dict[str, dict]:
    """Record name -> key -> {min, max, nominal} of the rows' values over the sweep."""
    out: dict[str, dict] = {}
    for r in swept:
        for key in keys:
            if r[key] is not None:
                s = out.setdefault(r["record"], {}).setdefault(key, {"min": r[key], "max": r[key]})
                s["min"], s["max"] = min(s["min"], r[key]), max(s["max"], r[key])
    for name, per in out.items():
        for key, s in per.items():
            s["nominal"] = nominal.get(name, {}).get(key)
    return out


def _metrics(group: list[dict]) -> dict[str, float]:
    """The tornado's metrics for one axis point: posture-mean strains, per-record forces."""
    m: dict[str, float] = {}
    for key in _STRAINS:
        values = [r[key] for r in group if r[key] is not None]
        if values:
            m[f"{key} strain, mean over postures [%]"] = sum(values) / len(values)
    ratios = [r[_RATIO] for r in group if r[_RATIO] is not None]
    if ratios:
        m["TS : CS slip force ratio, mean over postures [-]"] = sum(ratios) / len(ratios)
    for r in group:
        if r["magnitude"] is not None:
            m[f"{r['record']} fingertip force [N]"] = r["magnitude"]
    return m


def _influence(swept: list[dict], nominal: dict[str, dict]) -> dict[str, dict]:
    """Metric -> axis -> change from nominal at the lowest and the highest level."""
    base = _metrics(list(nominal.values()))
    points: dict[tuple[str, float], list[dict]] = {}
    for r in swept:
        if r["axis"]:
            points.setdefault((r["axis"], r["factor"] if r["factor"] is not None else r["value"]), []).append(r)
    out: dict[str, dict] = {}
    for axis in sorted({a for a, _ in points}):
        levels = sorted(level for a, level in points if a == axis)
        lo, hi = _metrics(points[(axis, levels[0])]), _metrics(points[(axis, levels[-1])])
        for metric, nominal_value in base.items():
            if metric in lo and metric in hi:
                out.setdefault(metric, {})[axis] = {"low_level": levels[0], "high_level": levels[-1],
                                                    "low": lo[metric] - nominal_value,
                                                    "high": hi[metric] - nominal_value}
    return out


def warm_start_saving(records: list[dict]) -> dict:
    """Per base: Newton iterations and wall time of the cold and the warm-started cases.

    In a warm-started sweep the cold cases are the first nominal case of each
    posture family (solved from rest, :func:`cosim.sweep.cases.plan`); every other
    case starts from a neighbour (the other nominal cases of a family too: another
    muscle). A case repeating another's computation (``same_as``) is in neither group.
    ``saving`` is 1 - warm/cold mean Newton iterations.
    """
    out: dict[str, dict] = {}
    for base in sorted({r.get("base") for r in records if r.get("base")}):
        mine = [r for r in records if r.get("base") == base and r.get("status") == "ok"
                and r.get("newton_iterations") is not None and not r.get("same_as")]
        entry: dict[str, Any] = {}
        for kind, group in (("cold", [r for r in mine if not r.get("warm_start")]),
                            ("warm", [r for r in mine if r.get("warm_start")])):
            if group:
                entry[f"{kind}_cases"] = len(group)
                entry[f"{kind}_mean_newton_iterations"] = sum(r["newton_iterations"] for r in group) / len(group)
                entry[f"{kind}_mean_wall_time_s"] = sum(r.get("wall_time_s", 0.0) for r in group) / len(group)
        if "cold_cases" in entry and "warm_cases" in entry and entry["cold_mean_newton_iterations"] > 0:
            entry["saving"] = 1.0 - entry["warm_mean_newton_iterations"] / entry["cold_mean_newton_iterations"]
        if entry.get("warm_cases"):
            out[base] = entry
    return out


_COLUMNS = ("case_id", "base", "configuration", "axis", "factor", "value", "record", "status", "CS", "TS",
            "slip_force_ratio", "magnitude", "direction", "newton_iterations", "same_as")


def write_reports(spec: SweepSpec, cases: list[Case], records: list[dict], out_dir: str,
                  extra: dict | None = None, plots: bool = True) -> dict:
    """Write the CSV tables, the plots and, last, summary.json; return the summary."""
    rs = rows(spec, records)
    found = findings(spec, rs)
    failed = [{"id": r["id"], "labels": r.get("labels", {}), "status": r.get("status"), "reason": r.get("reason")}
              for r in records if r.get("status") != "ok"]
    summary = {"config_hash": sweep_hash(cases), "versions": versions(), "n_cases": len(cases),
               "n_failed": len(failed), "failed": failed,
               "cases": [{"id": r["id"], "labels": r.get("labels", {}), "overrides": r.get("overrides", {}),
                          "status": r.get("status"), "newton_iterations": r.get("newton_iterations"),
                          "warm_start": r.get("warm_start", False), "wall_time_s": r.get("wall_time_s"),
                          "results": r.get("results", {}), **({"same_as": r["same_as"]} if r.get("same_as") else {})}
                         for r in records],
               "findings": found, "warm_start": warm_start_saving(records),
               "warnings": [{"id": r["id"], "labels": r.get("labels", {}), "warning": w}
                            for r in records for w in r.get("warnings", ())], **(extra or {})}
    write_csv(os.path.join(out_dir, "cases.csv"), _COLUMNS, ([r[c] if r[c] is not None else "" for c in _COLUMNS]
                                                            for r in rs))
    write_csv(os.path.join(out_dir, "failed.csv"), ("id", "status", "reason"),
              ([f["id"], f["status"], f["reason"]] for f in failed))
    _write_findings_tables(found, out_dir)
    if plots:
        from . import plots as p
        p.plot_all(found, out_dir)
    write_json(os.path.join(out_dir, "summary.json"), summary)   # last: a summary means the reports are done
    return summary


def _write_findings_tables(found: dict, out_dir: str) -> None:
    if "strain_ranges_percent" in found:
        ratio = found.get("slip_force_ratio_ranges", {})
        write_csv(os.path.join(out_dir, "strain_ranges.csv"),
                  ("posture", "CS_min", "CS_nominal", "CS_max", "TS_min", "TS_nominal", "TS_max",
                   "ratio_min", "ratio_nominal", "ratio_max"),
                  ([name, *(per.get(k, {}).get(q, "") for k in _STRAINS for q in ("min", "nominal", "max")),
                    *(ratio.get(name, {}).get(q, "") for q in ("min", "nominal", "max"))]
                   for name, per in found["strain_ranges_percent"].items()))
    if "fingertip_forces" in found:
        cols = ("nominal_magnitude", "magnitude_min", "magnitude_max", "largest_magnitude_change",
                "nominal_direction", "direction_min", "direction_max", "largest_direction_change_deg")
        write_csv(os.path.join(out_dir, "force_ranges.csv"), ("record", *cols),
                  ([name, *(f.get(c, "") for c in cols)] for name, f in found["fingertip_forces"].items()))
    if "configuration_effects" in found:
        write_csv(os.path.join(out_dir, "configuration_effects.csv"),
                  ("configuration", "record", "magnitude", "direction", "magnitude_change", "direction_change_deg"),
                  ([c, name, e["magnitude"], e["direction"], e["magnitude_change"], e.get("direction_change_deg", "")]
                   for c, per in found["configuration_effects"].items() for name, e in per.items()))
    if "influence" in found:
        write_csv(os.path.join(out_dir, "influence.csv"), ("metric", "axis", "low_level", "high_level", "low", "high"),
                  ([m, a, v["low_level"], v["high_level"], v["low"], v["high"]]
                   for m, per in found["influence"].items() for a, v in per.items()))
