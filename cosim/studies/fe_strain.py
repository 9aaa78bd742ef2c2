"""Study ``fe_strain``: the FE apparatus in prescribed postures under tendon force (Jadelis et al. 2023, 2.2).

Per posture: ramp the joints from rest, then the tendon forces; report the
slip strains of Eq. 1, the joint moments (loaded and unloaded), spring-group
forces, the slip forces (loaded minus unloaded, as Lee et al. 2008 measured
them), contact and convergence. A posture listed again (the same joint angles) is
not solved again: its record is the first one's, with ``same_as`` naming it and no
Newton iterations of its own. Each posture's record is written as soon as
it is solved, so an interrupted run keeps what it finished. Lee et al. 2008's
findings on the slip forces are checked on the converged postures
(:mod:`cosim.studies.transmission`).
"""
from __future__ import annotations

import copy
import logging
import os

import numpy as np

from fem.outputs import region_strains, slip_forces, slip_strains, state_report, write_fields
from fem.solve import solve_posture
from ..datasets import load_measured_strains, load_published
from ..core.errors import ConvergenceError
from ..outdir import inside
from ..results import write_csv, write_json
from ..study_config import DEFAULT_FE_TENDONS, FeStrainStudy
from .fe_build import fe_model_of
from .registry import RunOptions, register_study
from .result import CaseResult, StudyResult
from .transmission import evaluate, has_slip_forces
from .validity import force_warnings, max_forces, strain_warnings

__all__ = ["run", "posture_record"]

log = logging.getLogger(__name__)


def posture_record(model, sol, name: str) -> dict:
    """The public per-posture record of summary.json."""
    rec = {"name": name,
           "posture_deg": {j: round(float(np.degrees(a)), 9) for j, a in sol.posture.items()},
           "converged": sol.converged, "newton_iterations": sol.newton_iterations,
           "message": sol.message}
    if not sol.converged:
        return rec
    strains = slip_strains(model, sol)
    loaded = state_report(model, sol.u_loaded, sol.posture)
    unloaded = state_report(model, sol.u_unloaded, sol.posture)
    rec.update({
        "strain_percent": {k: 100.0 * v for k, v in strains.items()},
        "joint_moments_Nm": loaded["joint_moments_Nm"],
        "passive_joint_moments_Nm": unloaded["joint_moments_Nm"],
        "spring_forces_N": {g: v["total_tension_N"] for g, v in loaded["spring_groups"].items()},
        "spring_groups": loaded["spring_groups"],
        **slip_forces(model, sol).as_dict(),
        "contact": loaded["contact"],
        "max_penetration_mm": 1e3 * loaded["max_penetration_m"],
        "region_strains": region_strains(model, sol.u_loaded),
        "steps": len(sol.steps),
    })
    return rec


#: Quantities of a posture record that measured data may address (cosim.studies.quantities).
QUANTITIES = ("strain_percent.<slip>", "joint_moments_Nm|passive_joint_moments_Nm.<joint>", "spring_forces_N.*",
              "spring_groups.*.total_tension_N|max_tension_N", "spring_groups.*.resultant_N[<xyz>]",
              "slip_forces_N.<slip>", "slip_force_totals_N.loaded|unloaded.<slip>", "slip_force_ratio",
              "contact.*.magnitude_N", "contact.*.resultant_N[<xyz>]", "max_penetration_mm",
              "region_strains.*.mean|max", "newton_iterations")


@register_study("fe_strain", FeStrainStudy, warm_start=True, quantities=QUANTITIES)
def run(cfg, out_dir: str, options: RunOptions = RunOptions()) -> StudyResult:
    """Solve every posture; ``options.warm_start`` (used by sweeps) supplies initial guesses.

    ``warm_start.guess(model, posture, tendon_forces)`` returns a
    :class:`fem.solve.WarmGuess` (or None: start from rest), and
    ``warm_start.solved(model, solution)`` is told each result
    (:class:`cosim.sweep.warm.WarmStart`).
    """
    study: FeStrainStudy = cfg.study
    warm_start = options.warm_start
    model = fe_model_of(cfg)
    reference = load_published("jadelis2023_strain", study.reference_file)
    measured = load_measured_strains(study.measured_file) if study.measured_file else {}
    forces = dict(study.tendon_forces)
    f0 = max_forces(cfg)   # a tendon end can carry what its muscles develop (EDC: EDC and EI)
    capacity = {end: sum(f0.get(m, 0.0) for m, e in DEFAULT_FE_TENDONS.items() if e == end) for end in forces}
    warnings = force_warnings("tendon_forces_N", forces, capacity, what="tendon force")
    cases = []
    solved: dict[tuple, tuple] = {}   # joint angles -> (solution, record) of the first posture with them
    for i, named in enumerate(study.postures):
        angles = tuple(sorted(named.posture.items()))
        guess = None
        if angles in solved:  # a repeated posture (Table 2 lists two twice): the same solve, so its solution
            sol, first = solved[angles]
            rec = {**copy.deepcopy(first), "name": named.name, "newton_iterations": 0, "same_as": first["name"]}
        else:
            guess = warm_start.guess(model, dict(named.posture), forces) if warm_start else None
            sol = solve_posture(model, dict(named.posture), forces, warm=guess)
            if warm_start:
                warm_start.solved(model, sol)
            rec = posture_record(model, sol, named.name)
            solved[angles] = (sol, copy.deepcopy(rec))
        if named.name in measured:
            rec["measured_percent"] = {k: {"mean": m, "sd": s} for k, (m, s) in measured[named.name].items()}
        if guess is not None:
            rec["warm_start"] = True
        write_json(inside(out_dir, "cases", f"{named.name}.json"), rec)
        if study.write_fields:
            write_fields(model, sol, os.path.dirname(inside(out_dir, "fields", f"{named.name}.pvd")), named.name)
        warnings += strain_warnings(named.name, rec.get("strain_percent", {}), rec.get("region_strains", {}))
        cases.append(rec)
        options.report(i + 1, len(study.postures), named.name)
        if not sol.converged:
            log.error("posture %s: %s", named.name, sol.message)
            if study.on_nonconvergence == "raise":
                raise ConvergenceError(f"posture {named.name}: {sol.message}")
    ok = [c for c in cases if c["converged"]]
    _write_table(os.path.join(out_dir, "strains.csv"), cases)
    published = reference.get("simulated_range_percent", {})
    comparison = {}
    for key in ("CS", "TS"):
        values = [c["strain_percent"][key] for c in ok]
        if values:
            comparison[key] = {"ours_min": min(values), "ours_max": max(values),
                               "published_range": published.get(key)}
    transmission = None
    if has_slip_forces(cases):
        lee = load_published("lee2008_transmission")
        transmission = evaluate(cases, lee)
    if options.plots:
        from .plots import plot_slip_forces, plot_slip_strains
        plot_slip_strains(os.path.join(out_dir, "slip_strains.png"), cases, published, measured)
        if transmission is not None:
            plot_slip_forces(os.path.join(out_dir, "slip_forces.png"), ok, transmission.ratio.band,
                             transmission.ratio.measured)
    fields = {"n_elements": int(model.mesh.hexes.shape[0]), "n_nodes": int(model.mesh.points.shape[0]),
              "strain_range_vs_published": comparison,
              "published": {"source": reference.get("source"), "trend": reference.get("trend"),
                            "measured_note": reference.get("measured")},
              "transmission_checks": transmission.as_dict() if transmission is not None else None}
    results = tuple(CaseResult(c["name"], c, converged=c["converged"], message=c["message"],
                               newton_iterations=c["newton_iterations"]) for c in cases)
    headline = [f"{c['name']}: central slip {c['strain_percent']['CS']:.3g} %, terminal slip "
                f"{c['strain_percent']['TS']:.3g} %" + _slip_force_text(c) for c in ok]
    for key, word in (("CS", "central"), ("TS", "terminal")):
        if key in comparison and comparison[key]["published_range"]:
            lo, hi = comparison[key]["published_range"]
            headline.append(f"{word}-slip strain {comparison[key]['ours_min']:.3g}-{comparison[key]['ours_max']:.3g} % "
                            f"over the postures; the reference study's simulated range {lo:g}-{hi:g} %")
    if transmission is not None:
        headline += transmission.headline()
    return StudyResult("fe_strain", results, fields, warnings=tuple(warnings), headline=tuple(headline))


def _slip_force_text(c: dict) -> str:
    """The load-induced slip forces and their ratio, for a posture's headline ('' without them)."""
    f, ratio = c.get("slip_forces_N") or {}, c.get("slip_force_ratio")
    if f.get("CS") is None or f.get("TS") is None:
        return ""
    loaded = c["slip_force_totals_N"]["loaded"]
    return (f"; slip forces (load-induced) CS {f['CS']:.3g} N, TS {f['TS']:.3g} N, TS:CS "
            f"{'n/a' if ratio is None else f'{ratio:.2f}'} (loaded totals {loaded['CS']:.3g} N, {loaded['TS']:.3g} N)")


def _write_table(path: str, cases: list[dict]) -> None:
    header = ["posture", "mcp_deg", "pip_deg", "dip_deg", "converged", "newton_iterations", "CS_percent",
              "TS_percent", "CS_force_N", "TS_force_N", "TS_CS_force_ratio", "M_mcp_Nm", "M_pip_Nm", "M_dip_Nm",
              "max_penetration_mm"]
    rows = []
    for c in cases:
        p = c["posture_deg"]
        s = c.get("strain_percent", {})
        m = c.get("joint_moments_Nm", {})
        f = {k: ("" if v is None else v) for k, v in (c.get("slip_forces_N") or {}).items()}
        ratio = c.get("slip_force_ratio")
        rows.append([c["name"], p.get("mcp", 0), p.get("pip", 0), p.get("dip", 0), c["converged"],
                     c["newton_iterations"], s.get("CS", ""), s.get("TS", ""), f.get("CS", ""), f.get("TS", ""),
                     "" if ratio is None else ratio, m.get("mcp", ""),
                     m.get("pip", ""), m.get("dip", ""), c.get("max_penetration_mm", "")])
    write_csv(path, header, rows)
