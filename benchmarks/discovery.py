"""Discovery benchmark: does ``cosim.discover`` name a hidden library effect, and only then?

Datasets are generated from the effect library itself
(``cosim.discovery.library.candidates("all", muscles)``): every effect of the layer
at a random location and a random amplitude from its ``plausible`` range, with the
base parameters jittered by +-30 %, at three noise levels (fingertip magnitude
2/5/10 % of the value, direction 1/3/5 deg, joint angles 0.5/1/2 deg, strain
0.1/0.2/0.4 %), ``--seeds`` replicates each; beside them no-effect controls (base
parameters anywhere in their range) and out-of-library controls (a middle-phalanx
length +-8 % or a flexion axis tilted 5-10 deg; FE: the length or the central-slip
thickness +-25 %). The workflow gets only each dataset's ``data.csv`` and
``spec.yaml`` (effects: all; its thresholds calibrated on its own simulated
no-effect datasets, with a spec seed from a block no dataset is drawn from); the
truth is written apart, under ``truth/``. Two naive baselines answer on the same
datasets from the workflow's candidate table: A1 names the candidate with the
largest ``delta_chi2`` (no gates), A2 the one whose refit lowers
BIC = chi2 + k ln n most, if it lowers it at all (``delta_chi2 > ln n``, one
parameter).

Measured: the confusion matrix (true effect -> named effect or none), top-1
accuracy by effect, by noise level and by effect-to-noise ratio (ENR: norm of the
whitened change of the training rows caused by the hidden change at its true
amplitude, projected off the base Jacobian, both at the true base; bins <1.5,
1.5-3, 3-5, >=5), location accuracy, the false-discovery rate on no-effect data
per noise level, the "none" rate on out-of-library data, the median relative
error of the named amplitude and the coverage of its interval, the median
held-out gap closed (for the target: effect datasets at ENR >= 3 whose held-out
chi2/dof before correction exceeds 1 by more than 2 sqrt(2/n), since with a gap
within noise the ratio is noise over noise; an effect the grid cannot see, such as
joint friction, leaves the 36 held-out grid rows at noise), and on no-effect data
the held-out misfit after against before. Targets are printed beside the
measured values; every rate with k/n (95 % Wilson intervals in summary.json).

Layers: ``mbd`` (default): ``configs/fingertip_grid.yaml`` (54 static fingertip
cases, magnitude and direction; the 18 at MCP 60 held out) and
``configs/movements.yaml`` (4 movements: joint angles at 30 and 60 % of the
movement and the final posture; ``fdp_large_flexion`` held out): 99 training and
45 held-out rows, base parameters the PIP and MCP passive stiffness, relative
[0.5, 2]. ``--quick`` runs the grid alone on 6 datasets (one seed, the middle
noise level: each effect, one no-effect and one out-of-library control); the
static grid with its passive baseline subtracted cannot see joint friction, the
ORL or the passive stiffness (ENR 0), so quick tests only sheath friction and
pulley laxity for naming. ``fe``: FE slip strains (``configs/validate_strain.yaml``,
postures 8 and 9 held out) and a cosimulated fingertip grid (4 muscles x 3
postures, MCP 60 held out), base parameters the central-band and lateral-band
moduli, 3 seeds by default. Cost with 2 workers (2 cores): quick about 1 min in
all, full mbd 30-45 s per dataset (about 190 study runs, the movements the costly
ones), fe quick (strains alone) about 4 min per dataset, fe with the cosimulated grid
4.3-9 min per dataset (FE points continue from the anchor's and each other's solutions,
:mod:`cosim.discovery.evaluate`).
``--grid-only``: the mbd layer's grid alone at every seed and noise level (about 10 s per
dataset). ``--only GLOB`` runs a subset of the datasets (by id) of the same plan.

Outputs under ``--out``: ``results.jsonl`` (one line per dataset, written as it
finishes; ``--resume`` continues an interrupted run, with the same settings),
``summary.json`` (the numbers of the table), ``datasets/ID/`` (data, spec and the
discovery's outputs), ``truth/ID.json`` and one shared evaluation cache ``cache/``
(keyed by config hash, not by code version: use a new ``--out`` after a change of
the models).

Run from the repository root::

    python benchmarks/discovery.py --quick
    python benchmarks/discovery.py --grid-only --seeds 10 --workers 2 --out out/bench_grid
    python benchmarks/discovery.py --layer mbd --seeds 10 --workers 2 --out out/bench_discovery
    python benchmarks/discovery.py --layer mbd --seeds 10 --workers 2 --out out/bench_discovery --resume
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import logging
import math
import os
import sys
import time
import traceback
from collections import Counter, defaultdict

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import cosim  # noqa: E402
from cosim.pool import keep_freed_memory  # noqa: E402
from cosim.discovery.evaluate import Evaluator  # noqa: E402

import _discovery_data as dd  # noqa: E402

ENR_BINS = ((0.0, 1.5, "<1.5"), (1.5, 3.0, "1.5-3"), (3.0, 5.0, "3-5"), (5.0, math.inf, ">=5"))
SNR_TARGET = 3.0
TARGETS = {"effect_at_snr3": 0.90, "location_at_snr3": 0.85, "false_discovery": 0.05,
           "out_of_library_none": 0.80, "gap_closed_median": 0.70, "no_effect_holdout_worse": 0.02}
METHODS = ("workflow", "A1", "A2")
NONE = "none"


# -- running one dataset -------------------------------------------------------------------

def baselines(found: dict) -> dict[str, dict]:
    """A1 (largest delta_chi2, always named) and A2 (BIC forward step: delta_chi2 > ln n, one parameter)."""
    scored = [c for c in found["candidates"] if c.get("delta_chi2") is not None]
    if not scored:
        return {"A1": _answer(None), "A2": _answer(None)}
    best = max(scored, key=lambda c: c["delta_chi2"])
    n = max(int(found["fit"]["rows"]), 2)
    a2 = best if best["delta_chi2"] > math.log(n) else None
    return {"A1": _answer(best), "A2": _answer(a2)}


def _answer(c: dict | None) -> dict:
    if c is None:
        return {"effect": None, "path": None, "delta_chi2": None}
    return {"effect": c["name"], "path": c["location"][0], "delta_chi2": c["delta_chi2"]}


def _chi2(metrics: dict) -> float | None:
    return (metrics or {}).get("all", {}).get("chi2_per_dof")


def workflow_answer(found: dict) -> dict:
    path = found["location"][0] if found["location"] else None
    h = found["holdout"]
    return {"effect": found["named_effect"], "path": path, "cluster": found["cluster"],
            "value": found["effect_parameters"].get(path) if path else None,
            "interval": found["effect_parameter_intervals"].get(path) if path else None,
            "interval_methods": found.get("effect_parameter_interval_methods", {}).get(path) if path else None,
            "reason": found["decision"]["reason"], "gap_closed": h["gap_closed_fraction"],
            "holdout_chi2_before": _chi2(h["before"]), "holdout_chi2_after": _chi2(h["after"]),
            "train_chi2_before": _chi2(found["fit"]["before"]), "train_chi2_after": _chi2(found["fit"]["after"]),
            "log_bf_threshold": found["thresholds"]["log_bf"], "null_pass_rate": found["thresholds"]["null_pass_rate"],
            "null_p_value": found["decision"]["gates"].get("null_p_value"), "verdict": found.get("verdict"),
            "failed_evaluations": len(found["failed_evaluations"]), "notes": found["notes"],
            "base_parameters": found["base_parameters"], "compensation": [c["path"] for c in found["compensation"]],
            "identifiable": sum(bool(c["identifiable"]) for c in found["candidates"])}


def top_candidates(found: dict, k: int = 3) -> list[dict]:
    return [{key: c[key] for key in ("candidate", "inclusion_probability", "evidence", "delta_chi2", "amplitude")}
            for c in found["candidates"][:k]]


def run_dataset(ctx: dict, ds: dd.Dataset) -> dict:
    """Generate one dataset, run the workflow on it, return its result line."""
    start = time.perf_counter()
    truth = dd.draw_truth(ctx["layer"], ds, ctx["cands"], ctx["nominal"])
    folder = os.path.join(ctx["out"], "datasets", ds.id)
    info = dd.generate(ctx["layer"], ds, truth, ctx["configs"], ctx["evaluator"], folder,
                       os.path.join(ctx["out"], "truth"), ctx["null_runs"], ctx["cache"])
    line = {"id": ds.id, "kind": ds.kind, "noise": ds.noise, "seed": ds.seed, "truth": info,
            "enr": info.get("enr"), "error": info.get("error")}
    if line["error"]:
        return {**line, "stage": "generate", "wall_s": time.perf_counter() - start}
    try:
        found = cosim.discover(os.path.join(folder, "spec.yaml"), os.path.join(folder, "discovery"),
                               workers=ctx["workers"], plots=False)
    except Exception as exc:   # a crash of the workflow is a result of the benchmark, not its end
        line.update(error=f"{type(exc).__name__}: {exc}", stage="discover",
                    traceback=traceback.format_exc(limit=8))
        return {**line, "wall_s": time.perf_counter() - start}
    line.update(workflow=workflow_answer(found), top=top_candidates(found), evaluations=found["evaluations"],
                signature_z={c["candidate"]: c["signature_z"] for c in found["candidates"]
                             if c.get("signature_z") is not None},
                cache_hits=found["cache_hits"], **baselines(found))
    line["wall_s"] = time.perf_counter() - start
    return line


# -- scoring ---------------------------------------------------------------------------------

def true_label(r: dict) -> str:
    return r["truth"]["effect"] if r["kind"] == "effect" else ("out_of_library" if r["kind"] == "out_of_library"
                                                               else "no_effect")


def named(r: dict, method: str) -> str:
    return (r.get(method) or {}).get("effect") or NONE


def named_path(r: dict, method: str) -> str | None:
    return (r.get(method) or {}).get("path")


def right_effect(r: dict, m: str) -> bool:
    return named(r, m) == r["truth"]["effect"]


def right_location(r: dict, m: str) -> bool:
    return right_effect(r, m) and named_path(r, m) == r["truth"]["path"]


def enr_bin(enr: float) -> str:
    return next(label for lo, hi, label in ENR_BINS if lo <= enr < hi)


def rate(flags) -> dict:
    flags = [bool(f) for f in flags]
    k, n = sum(flags), len(flags)
    lo, hi = wilson(k, n)
    return {"k": k, "n": n, "rate": k / n if n else None, "ci95": [lo, hi]}


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float | None, float | None]:
    """95 % Wilson interval of a proportion (honest about few datasets)."""
    if n == 0:
        return None, None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    w = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - w), min(1.0, c + w)


def confusion(results: list[dict], method: str) -> dict[str, dict[str, int]]:
    table: dict[str, Counter] = defaultdict(Counter)
    for r in results:
        table[true_label(r)][named(r, method)] += 1
    return {t: dict(c) for t, c in table.items()}


def method_scores(results: list[dict], method: str, levels) -> dict:
    eff = [r for r in results if r["kind"] == "effect"]
    strong = [r for r in eff if r["enr"] >= SNR_TARGET]
    none = [r for r in results if r["kind"] == "none"]
    ool = [r for r in results if r["kind"] == "out_of_library"]
    effects = sorted({r["truth"]["effect"] for r in eff})
    return {
        "confusion": confusion(results, method),
        "top1_all": rate(right_effect(r, method) for r in eff),
        "top1_at_snr3": rate(right_effect(r, method) for r in strong),
        "location_at_snr3": rate(right_location(r, method) for r in strong),
        "location_all": rate(right_location(r, method) for r in eff),
        "top1_by_effect": {e: rate(right_effect(r, method) for r in eff if r["truth"]["effect"] == e) for e in effects},
        "top1_by_effect_at_snr3": {e: rate(right_effect(r, method) for r in strong if r["truth"]["effect"] == e)
                                   for e in effects},
        "top1_by_noise": {str(n): rate(right_effect(r, method) for r in eff if r["noise"] == n) for n in levels},
        "top1_by_enr": {b: rate(right_effect(r, method) for r in eff if enr_bin(r["enr"]) == b)
                        for _, _, b in ENR_BINS},
        "location_by_enr": {b: rate(right_location(r, method) for r in eff if enr_bin(r["enr"]) == b)
                            for _, _, b in ENR_BINS},
        "false_discovery_by_noise": {str(n): rate(named(r, method) != NONE for r in none if r["noise"] == n)
                                     for n in levels},
        "false_discovery_all": rate(named(r, method) != NONE for r in none),
        "out_of_library_none": rate(named(r, method) == NONE for r in ool),
    }


def _median(xs) -> float | None:
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.median(xs)) if xs else None


def visible_gap(r: dict) -> bool:
    """Whether the held-out misfit before correction is beyond noise: chi2/dof - 1 > 2 sqrt(2 / n)
    (else the gap closed, a ratio to that excess, is noise over noise)."""
    before, n = r["workflow"]["holdout_chi2_before"], r["truth"]["rows"]["holdout"]
    return before is not None and n > 0 and before - 1.0 > 2.0 * math.sqrt(2.0 / n)


def null_p_check(ps) -> dict:
    """On no-effect data the best candidate's p-value against its dataset's simulated null is
    uniform if the null is right: its share at or below 0.04 (the calibrated pass rate) and a
    Kolmogorov-Smirnov test of uniformity."""
    from scipy.stats import kstest
    ps = [float(p) for p in ps if p is not None]
    if not ps:
        return {"n": 0}
    return {"n": len(ps), "at_most_0.04": rate(p <= 0.04 for p in ps), "median": float(np.median(ps)),
            "ks_uniform_p": float(kstest(ps, "uniform").pvalue)}


def signature_noise(results: list[dict]) -> dict:
    """On the no-effect datasets, the variance of the data's coordinate along each candidate's signature
    (N(0, 1) draws: variance 1) and the chance of one as large (chi^2 upper tail; Bonferroni over the
    candidates for the largest): whether the benchmark's own noise draws are typical along the
    directions the workflow tests, apart from whether the workflow's null is right."""
    from scipy.stats import chi2
    zs = defaultdict(list)
    for r in results:
        for name, z in (r.get("signature_z") or {}).items():
            zs[name].append(z)
    per = {name: {"n": len(v), "variance": float(np.mean(np.square(v))),
                  "p_upper": float(chi2.sf(np.sum(np.square(v)), len(v)))} for name, v in zs.items() if v}
    if not per:
        return {"per_candidate": {}, "largest": None}
    worst = max(per, key=lambda k: per[k]["variance"])
    return {"per_candidate": per, "largest": {"candidate": worst, **per[worst],
                                              "p_bonferroni": min(1.0, len(per) * per[worst]["p_upper"])}}


def _inside(interval, value: float) -> bool:
    return interval is not None and interval[0] <= value <= interval[1]


def _spread(xs) -> dict:
    xs = [float(x) for x in xs if x is not None]
    if not xs:
        return {"n": 0}
    return {"n": len(xs), "min": min(xs), "median": float(np.median(xs)), "max": max(xs),
            "not_finite": sum(not np.isfinite(x) for x in xs)}


def workflow_extras(results: list[dict]) -> dict:
    eff = [r for r in results if r["kind"] == "effect"]
    hit = [r for r in eff if right_location(r, "workflow")]
    rel = [abs(r["workflow"]["value"] - r["truth"]["amplitude"]) / abs(r["truth"]["amplitude"]) for r in hit
           if r["workflow"]["value"] is not None]
    covered = [_inside(r["workflow"]["interval"], r["truth"]["amplitude"]) for r in hit]
    by_method = {m: rate(_inside((r["workflow"].get("interval_methods") or {}).get(m), r["truth"]["amplitude"])
                         for r in hit if r["workflow"].get("interval_methods"))
                 for m in ("gauss_newton", "profile")}
    strong = [r for r in eff if r["enr"] >= SNR_TARGET]
    gaps_strong = [r["workflow"]["gap_closed"] for r in strong if visible_gap(r)]
    none = [r for r in results if r["kind"] == "none"]
    worse = []
    for r in none:
        b, a = r["workflow"]["holdout_chi2_before"], r["workflow"]["holdout_chi2_after"]
        if b is not None and a is not None and b > 0:
            worse.append(a / b - 1.0)
    ool = [r for r in results if r["kind"] == "out_of_library"]
    return {
        "verdicts": {kind: dict(Counter(r["workflow"].get("verdict") for r in group))
                     for kind, group in (("effect", eff), ("none", none), ("out_of_library", ool))},
        "null_p_values": null_p_check([r["workflow"].get("null_p_value") for r in none]),
        "signature_noise": signature_noise(none),
        "parameter_error_median_relative": _median(rel), "parameter_error_n": len(rel),
        "interval_coverage": rate(covered),
        "interval_coverage_by_method": by_method,
        "gap_closed_median_at_snr3": _median(gaps_strong),
        "gap_closed_n_at_snr3": sum(g is not None for g in gaps_strong),
        "gap_closed_median_at_snr3_any_gap": _median(r["workflow"]["gap_closed"] for r in strong),
        "gap_closed_median_all_effects": _median(r["workflow"]["gap_closed"] for r in eff),
        "gap_closed_median_named_correct": _median(r["workflow"]["gap_closed"] for r in hit),
        "no_effect_holdout_worse_max": max(worse) if worse else None,
        "no_effect_holdout_worse_n": sum(w > TARGETS["no_effect_holdout_worse"] for w in worse),
        "no_effect_holdout_n": len(worse),
        "log_bf_threshold": _spread(r["workflow"]["log_bf_threshold"] for r in results),
        "null_pass_rate": _spread(r["workflow"]["null_pass_rate"] for r in results),
        "cluster_contains_truth_at_snr3": rate(right_effect(r, "workflow") or r["truth"]["effect"] in
                                               (r["workflow"]["cluster"] or []) for r in strong),
    }


def summarise(results: list[dict], levels) -> dict:
    ok = [r for r in results if not r.get("error")]
    return {"datasets": len(results), "scored": len(ok),
            "errors": [{"id": r["id"], "stage": r.get("stage"), "error": r["error"]}
                       for r in results if r.get("error")],
            "methods": {m: method_scores(ok, m, levels) for m in METHODS},
            "workflow": workflow_extras(ok) if ok else {},
            "enr": {b: sum(enr_bin(r["enr"]) == b for r in ok if r["kind"] == "effect") for _, _, b in ENR_BINS},
            "targets": TARGETS, "snr_target": SNR_TARGET,
            "wall_s_median": _median(r.get("wall_s") for r in results)}


# -- printing ----------------------------------------------------------------------------------

def fmt(x: dict | float | None, pct: bool = True) -> str:
    if isinstance(x, dict):
        if not x["n"]:
            return "-"
        return f"{100 * x['rate']:.0f} % ({x['k']}/{x['n']})"
    if x is None:
        return "-"
    return f"{100 * x:.0f} %" if pct else f"{x:.3g}"


def print_confusion(conf: dict, method: str) -> None:
    cols = sorted({c for row in conf.values() for c in row} - {NONE}) + [NONE]
    rows = sorted(conf, key=lambda t: (t in ("no_effect", "out_of_library"), t))
    width = max([len(r) for r in rows] + [10])
    print(f"\nConfusion ({method}): true -> named")
    print(" " * (width + 2) + " ".join(f"{c[:16]:>16}" for c in cols))
    for t in rows:
        print(f"  {t:<{width}}" + " ".join(f"{conf[t].get(c, 0):>16}" for c in cols))


def _verdict(value, target, better: str) -> str:
    if value is None:
        return "n/a"
    ok = value >= target if better == "high" else value <= target
    return "met" if ok else "MISSED"


def print_targets(s: dict) -> None:
    w, x = s["methods"]["workflow"], s["workflow"]
    T = TARGETS
    fd_worst = max((v["rate"] for v in w["false_discovery_by_noise"].values() if v["n"]), default=None)
    rows = [
        (f"right effect at ENR >= {SNR_TARGET:g}", f">= {100 * T['effect_at_snr3']:.0f} %", fmt(w["top1_at_snr3"]),
         _verdict(w["top1_at_snr3"]["rate"], T["effect_at_snr3"], "high")),
        (f"right location at ENR >= {SNR_TARGET:g}", f">= {100 * T['location_at_snr3']:.0f} %",
         fmt(w["location_at_snr3"]), _verdict(w["location_at_snr3"]["rate"], T["location_at_snr3"], "high")),
        ("false discovery, worst noise level", f"<= {100 * T['false_discovery']:.0f} %",
         " / ".join(fmt(v) for v in w["false_discovery_by_noise"].values()),
         _verdict(fd_worst, T["false_discovery"], "low")),
        ("out-of-library -> none", f">= {100 * T['out_of_library_none']:.0f} %", fmt(w["out_of_library_none"]),
         _verdict(w["out_of_library_none"]["rate"], T["out_of_library_none"], "high")),
        (f"median held-out gap closed (ENR >= {SNR_TARGET:g}, gap > noise)",
         f">= {100 * T['gap_closed_median']:.0f} %",
         fmt(x.get("gap_closed_median_at_snr3")) + f" (n={x.get('gap_closed_n_at_snr3', 0)})",
         _verdict(x.get("gap_closed_median_at_snr3"), T["gap_closed_median"], "high")),
        ("no-effect held-out chi2 after/before - 1, max", f"<= {100 * T['no_effect_holdout_worse']:.0f} %",
         fmt(x.get("no_effect_holdout_worse_max")) + f" ({x.get('no_effect_holdout_worse_n', 0)}/"
         f"{x.get('no_effect_holdout_n', 0)} worse)",
         _verdict(x.get("no_effect_holdout_worse_max"), T["no_effect_holdout_worse"], "low")),
    ]
    print("\nTargets (workflow)")
    print(f"  {'measure':<54} {'target':>8}  {'measured':<30} verdict")
    for name, target, value, verdict in rows:
        print(f"  {name:<54} {target:>8}  {value:<30} {verdict}")


def print_table(s: dict, levels) -> None:
    print(f"\n== Discovery benchmark: {s['scored']} datasets scored of {s['datasets']}"
          f" ({len(s['errors'])} errors); effect datasets by ENR: "
          + ", ".join(f"{b}: {n}" for b, n in s["enr"].items()))
    print_targets(s)
    M = s["methods"]
    print(f"\n  {'top-1 accuracy':<34}" + "".join(f"{m:>22}" for m in METHODS))

    def line(label, get):
        print(f"  {label:<34}" + "".join(f"{fmt(get(M[m])):>22}" for m in METHODS))
    line("all effect datasets", lambda m: m["top1_all"])
    line(f"effect, ENR >= {SNR_TARGET:g}", lambda m: m["top1_at_snr3"])
    line(f"location, ENR >= {SNR_TARGET:g}", lambda m: m["location_at_snr3"])
    line("location, all", lambda m: m["location_all"])
    for e in M["workflow"]["top1_by_effect"]:
        line(f"  {e}", lambda m, e=e: m["top1_by_effect"][e])
    for n in levels:
        line(f"  noise level {n}", lambda m, n=n: m["top1_by_noise"][str(n)])
    for _, _, b in ENR_BINS:
        line(f"  ENR {b}", lambda m, b=b: m["top1_by_enr"][b])
    for n in levels:
        line(f"false discovery, noise {n}", lambda m, n=n: m["false_discovery_by_noise"][str(n)])
    line("out-of-library -> none", lambda m: m["out_of_library_none"])
    x = s["workflow"]
    if x:
        pc = x["null_p_values"]
        if pc["n"]:
            print(f"\n  no-effect data, the best candidate's p-value against its own null: at most 0.04 in "
                  f"{fmt(pc['at_most_0.04'])} (4 % if calibrated), median {pc['median']:.2f}, "
                  f"uniformity (KS) p = {pc['ks_uniform_p']:.2f}")
        print(f"\n  workflow: amplitude error (median relative, right candidate): "
              f"{fmt(x['parameter_error_median_relative'])} (n={x['parameter_error_n']}); interval coverage "
              f"{fmt(x['interval_coverage'])} (Gauss-Newton alone {fmt(x['interval_coverage_by_method']['gauss_newton'])}, "
              f"profile alone {fmt(x['interval_coverage_by_method']['profile'])}); held-out gap closed, median: all effects "
              f"{fmt(x['gap_closed_median_all_effects'])}, right candidate "
              f"{fmt(x['gap_closed_median_named_correct'])}, ENR >= 3 with any gap "
              f"{fmt(x['gap_closed_median_at_snr3_any_gap'])}; "
              f"truth in named effect or its cluster (ENR >= 3): {fmt(x['cluster_contains_truth_at_snr3'])}")
        big = x["signature_noise"]["largest"]
        if big:
            print(f"  no-effect data along the signatures: largest variance {big['variance']:.2f} "
                  f"({big['candidate']}, n={big['n']}; 1 for N(0, 1) draws), chance of one as large "
                  f"{big['p_bonferroni']:.3f} (Bonferroni over {len(x['signature_noise']['per_candidate'])})")
        print("  verdicts: " + "; ".join(f"{kind} " + ", ".join(f"{v} {n}" for v, n in sorted(c.items(), key=str))
                                         for kind, c in x["verdicts"].items() if c))
        t, p = x["log_bf_threshold"], x["null_pass_rate"]
        print(f"  calibrated log BF threshold: min {t['min']:.2f}, median {t['median']:.2f}, max {t['max']:.2f}"
              f" ({t['not_finite']} not finite); null pass rate {100 * p['min']:.1f}-{100 * p['max']:.1f} %")
    for m in METHODS:
        print_confusion(M[m]["confusion"], m)
    for e in s["errors"]:
        print(f"  ERROR {e['id']} ({e['stage']}): {e['error']}")
    print("\n(rates with k/n; with few datasets they are noisy: see ci95 in summary.json)")


# -- driver ---------------------------------------------------------------------------------------

def load_results(path: str) -> list[dict]:
    if not os.path.isfile(path):
        return []
    out = []
    with open(path, encoding="utf-8") as fh:
        for text in fh:
            text = text.strip()
            if text:
                try:
                    out.append(json.loads(text))
                except json.JSONDecodeError:   # a line cut by an interrupt
                    pass
    return out


def describe(r: dict) -> str:
    t = r["truth"]
    hidden = (f"{t['candidate']}={t['amplitude']:.3g}" if r["kind"] == "effect"
              else t["change"] if r["kind"] == "out_of_library" else "no effect")
    if r.get("error"):
        return f"{hidden}: ERROR ({r.get('stage')}) {r['error'][:200]}"
    w = r["workflow"]
    got = f"{w['effect']} ({w['path']})" if w["effect"] else NONE
    if r["kind"] != "effect":
        mark = "ok" if w["effect"] is None else "FALSE DISCOVERY"
    elif right_location(r, "workflow"):
        mark = "ok"
    elif right_effect(r, "workflow"):
        mark = "right effect, wrong location"
    else:
        mark = "wrong" + (", ENR < 1.5" if r["enr"] < ENR_BINS[0][1] else "")
    return (f"{hidden}, ENR {r['enr']:.2f} -> {got} ({mark}); A1 {named(r, 'A1')}, A2 {named(r, 'A2')}; "
            f"{r['evaluations']} evaluations, {r['wall_s']:.0f} s")


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--layer", choices=dd.LAYERS, default="mbd")
    p.add_argument("--seeds", type=int, default=None, help="replicates per effect and noise level "
                   "(default: 10 for mbd, 3 for fe)")
    p.add_argument("--controls", type=int, default=1,
                   help="no-effect and out-of-library datasets per seed and noise level")
    p.add_argument("--quick", action="store_true", help="6 datasets, one seed, middle noise, no movements")
    p.add_argument("--grid-only", action="store_true", help="mbd layer without the movements, at every seed "
                   "and noise level (the static grid: joint friction and the ORL are invisible there)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--null-runs", type=int, default=4000, help="spec null_runs (simulated no-effect datasets)")
    p.add_argument("--out", default=os.path.join("out", "bench_discovery"))
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--only", default=None, metavar="GLOB",
                   help="run only the datasets whose id matches (e.g. 'mbd-s00-n1-*'); the others are skipped")
    return p.parse_args(argv)


def settings_of(args) -> dict:
    seeds = 1 if args.quick else (args.seeds or (10 if args.layer == "mbd" else 3))
    return {"layer": args.layer, "quick": args.quick, "grid_only": args.grid_only, "seeds": seeds,
            "controls": args.controls,
            "noise_levels": [1] if args.quick else [0, 1, 2], "null_runs": args.null_runs}


def prepare(args, out: str) -> tuple[dict, list[dd.Dataset], dict]:
    settings = settings_of(args)
    layer = dd.make_layer(args.layer, args.quick or args.grid_only)
    configs = dd.study_configs(layer)
    cache = os.path.join(out, "cache")
    ctx = {"layer": layer, "configs": configs, "cands": dd.layer_candidates(layer, configs),
           "nominal": dd.nominal_values(layer, configs), "out": out, "cache": cache,
           "null_runs": args.null_runs, "workers": args.workers,
           "evaluator": Evaluator(dd.study_refs(layer, configs), cache, workers=args.workers)}
    datasets = dd.plan(layer, settings["seeds"], settings["noise_levels"], settings["controls"])
    return ctx, datasets, settings


def check_settings(out: str, settings: dict, resume: bool) -> None:
    path = os.path.join(out, "settings.json")
    results = os.path.join(out, "results.jsonl")
    if os.path.isfile(results) and os.path.getsize(results) and not resume:
        sys.exit(f"{results} exists: pass --resume to continue that run, or another --out")
    if resume and os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            old = json.load(fh)
        if old != settings:
            sys.exit(f"--resume with other settings than the run in {out}: {old}")
    os.makedirs(out, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(settings, fh, indent=1)


def main(argv=None) -> int:
    args = parse_args(argv)
    keep_freed_memory()   # as the command line runs
    logging.basicConfig(level=logging.WARNING, format="  [%(name)s] %(message)s")
    out = os.path.abspath(args.out)
    ctx, datasets, settings = prepare(args, out)
    check_settings(out, settings, args.resume)
    results_path = os.path.join(out, "results.jsonl")
    results = {r["id"]: r for r in load_results(results_path)} if args.resume else {}
    chosen = sum(fnmatch.fnmatchcase(d.id, args.only) for d in datasets) if args.only else len(datasets)
    print(f"Discovery benchmark, layer {args.layer}: {len(datasets)} datasets "
          f"({len(results)} done, {chosen} selected), noise levels {settings['noise_levels']}, "
          f"{args.workers} worker(s), out {out}")
    for level in settings["noise_levels"]:
        print(f"  noise level {level}: {dd.noise_label(level)}")
    with ctx["evaluator"]:   # its process pool closes with the run
        for i, ds in enumerate(datasets):
            if ds.id in results or (args.only and not fnmatch.fnmatchcase(ds.id, args.only)):
                continue
            r = run_dataset(ctx, ds)
            results[ds.id] = r
            with open(results_path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(r, default=float) + "\n")
            print(f"[{i + 1}/{len(datasets)}] {ds.id}: {describe(r)}", flush=True)
    ordered = [results[d.id] for d in datasets if d.id in results]
    summary = {"settings": settings, **summarise(ordered, settings["noise_levels"])}
    with open(os.path.join(out, "summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, default=float)
    print_table(summary, settings["noise_levels"])
    print(f"\nNumbers: {os.path.join(out, 'summary.json')}; per dataset: {results_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
