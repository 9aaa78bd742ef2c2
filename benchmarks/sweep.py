"""Sweep benchmark: cases per second with 1 and 2 workers, and what warm starts save.

A small modulus sweep over ``configs/validate_strain.yaml`` (the lateral bands'
modulus at 50, 75, 100, 125, 150 % of nominal; postures 1, 5 and 8) runs cold
with 1 and with 2 workers, then warm-started with 1 worker (the nominal level
solved first, then each level from the nearest finished level's solution, see
cosim.sweep.warm.WarmStart and cosim.sweep.cases.plan).
The Newton iterations are summed over the FE solves; the results of every run
are compared with the cold 1-worker run. A multibody sweep over
``configs/mbd_isometric.yaml`` gives the rate for fast cases.

Run from the repository root::

    python benchmarks/sweep.py [--postures 1,5,8] [--workers 1,2] [--no-warm]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile

import numpy as np
import yaml

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from cosim.pool import keep_freed_memory  # noqa: E402
from cosim.sweep import run_sweep  # noqa: E402

STRAIN = os.path.abspath(os.path.join(ROOT, "configs", "validate_strain.yaml"))
ISO = os.path.abspath(os.path.join(ROOT, "configs", "mbd_isometric.yaml"))


def fe_spec(postures: list[int], warm: bool) -> dict:
    entries = [p for p in yaml.safe_load(open(STRAIN))["study"]["postures"]
               if int(p["name"].split("_")[1]) in postures]
    return {"bases": {"strain": {"config": STRAIN, "overrides": {"study.write_fields": False,
                                                                 "study.postures": entries}}},
            "warm_start": warm,
            "axes": [{"path": "fem.regions.lateral_bands.modulus_MPa", "relative": True,
                      "values": [0.5, 0.75, 1.0, 1.25, 1.5]}]}


def mbd_spec() -> dict:
    return {"base": ISO, "axes": [{"path": "mbd.muscles.EDC.max_isometric_force_N", "relative": True,
                                   "range": {"start": 0.5, "stop": 1.5, "step": 0.1}}]}


def run(spec: dict, folder: str, name: str, workers: int) -> dict:
    path = os.path.join(folder, f"{name}.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(spec, fh)
    return run_sweep(path, os.path.join(folder, f"{name}_w{workers}"), workers=workers, plots=False)


def strains(summary: dict) -> dict:
    return {(tuple(sorted(c["labels"].items(), key=str)), n): r.get("strain_percent")
            for c in summary["cases"] for n, r in c["results"].items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--postures", default="1,5,8")
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--no-warm", action="store_true")
    args = parser.parse_args()
    keep_freed_memory()   # as the command line runs
    postures = [int(p) for p in args.postures.split(",")]
    workers = [int(w) for w in args.workers.split(",")]
    with tempfile.TemporaryDirectory() as folder:
        print(f"{'sweep':<28} {'workers':>7} {'cases':>5} {'wall s':>7} {'cases/s':>8} {'newton':>7}")
        cold = None
        for kind, spec in (("mbd_isometric (EDC F0)", mbd_spec()), ("fe_strain cold", fe_spec(postures, False))):
            rates = {}
            for w in workers:
                s = run(spec, folder, kind.split()[0], w)
                rates[w] = s["cases_per_s"]
                print(f"{kind:<28} {w:>7} {s['n_cases']:>5} {s['wall_time_s']:>7.1f} {s['cases_per_s']:>8.3f} "
                      f"{s['newton_iterations']:>7}")
                if kind.startswith("fe") and w == workers[0]:
                    cold = s
            if len(rates) > 1:
                print(f"{'':<28} speed-up {workers[-1]} vs {workers[0]} workers: "
                      f"{rates[workers[-1]] / rates[workers[0]]:.2f}x")
        if args.no_warm or cold is None:
            return
        warm = run(fe_spec(postures, True), folder, "fe_warm", workers[0])
        print(f"{'fe_strain warm-started':<28} {workers[0]:>7} {warm['n_cases']:>5} {warm['wall_time_s']:>7.1f} "
              f"{warm['cases_per_s']:>8.3f} {warm['newton_iterations']:>7}")
        saving = 1 - warm["newton_iterations"] / cold["newton_iterations"]
        a, b = strains(cold), strains(warm)
        diff = max(abs(a[k][q] - b[k][q]) for k in a if a[k] and b.get(k) for q in a[k])
        print(f"warm starts: Newton iterations {cold['newton_iterations']} -> {warm['newton_iterations']} "
              f"({100 * saving:+.1f} % saved), wall {cold['wall_time_s']:.1f} -> {warm['wall_time_s']:.1f} s; "
              f"largest slip-strain difference from cold: {diff:.2e} % strain")
        for name in sorted({n for _, n in a}):
            d = max((abs(a[k][q] - b[k][q]) for k in a if k[1] == name and a[k] and b.get(k) for q in a[k]),
                    default=float("nan"))
            print(f"  {name}: largest slip-strain difference warm vs cold {d:.2e} % strain")
        print("  (at MCP 30/60 deg a cold solve of a variant may reach another equilibrium of the hood than the "
              "nominal one; the warm chain continues the nominal equilibrium)")
        print(f"failed: cold {cold['n_failed']}, warm {warm['n_failed']}; "
              f"finite: {all(np.isfinite(v) for r in b.values() if r for v in r.values())}")


if __name__ == "__main__":
    main()
