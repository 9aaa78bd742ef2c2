"""Cosimulated fingertip grid: cold, and warm-started from a neighbouring model's solutions.

The discovery (``cosim discover``) and the sweeps evaluate the same 36-case grid
(``configs/cosim_fingertip_grid.yaml``) at neighbouring parameter values. This script runs

1. the grid cold at the nominal model (each posture ramped from rest; the cases of a
   posture share its ramp), recording every FE solution;
2. the same with ``--workers 2``, and with ``study.warm_start: neighbour`` (each posture
   from the one before at the same MCP angle; opt-in);
3. the grid at a neighbouring model (``--set``, default the lateral bands' modulus +10 %)
   cold;
4. the same neighbouring grid warm-started, each FE solve from the nominal solution of its
   case (:class:`cosim.sweep.warm.WarmStart`, as a sweep chain does),

and prints wall time, Newton iterations and the ratios, with the largest difference of the
cosimulated fingertip forces from the cold run of the same model (the same equilibrium to
solver tolerance). Run from the repository root::

    python benchmarks/cosim_grid.py [--set fem.regions.lateral_bands.modulus_MPa=...] [--cases N]

The process pool of the two-worker run needs the ``__main__`` guard below (spawned workers).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

import cosim  # noqa: E402
from cosim.pool import keep_freed_memory  # noqa: E402
from cosim.studies import STUDIES, RunOptions  # noqa: E402
from cosim.sweep.warm import WarmStart  # noqa: E402

GRID = os.path.abspath(os.path.join(ROOT, "configs", "cosim_fingertip_grid.yaml"))


class Gated(WarmStart):
    """A warm start that keeps every solution but offers them only once ``offer`` is set:
    cold while it records the nominal run, warm for the neighbour's."""

    offer = False

    def guess(self, model, posture, tendon_forces):
        return super().guess(model, posture, tendon_forces) if self.offer else None


def run(overrides: list[str], folder: str, warm: WarmStart | None, workers: int = 1) -> tuple[float, dict]:
    cfg = cosim.load_config(GRID, ["study.write_fields=false", "study.warm_start=none", *overrides])
    start = time.perf_counter()
    result = STUDIES["cosim_isometric"].run(cfg, folder, RunOptions(warm_start=warm, plots=False, workers=workers))
    wall = time.perf_counter() - start
    if not result.ok:
        raise SystemExit(f"{folder}: failed cases {[c.name for c in result.failures()]}")
    return wall, result.summary()


def _first(n: int) -> str:
    """The override that keeps the grid's first ``n`` cases."""
    import yaml
    with open(GRID) as fh:
        raw = yaml.safe_load(fh)["study"]["cases"][:n]
    return f"study.cases={yaml.safe_dump(raw, default_flow_style=True).strip()}"


def forces(summary: dict) -> np.ndarray:
    return np.array([c["cosimulated"]["force_distal_N"] for c in summary["cases"]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--set", default="fem.regions.lateral_bands.modulus_MPa=",
                        help="the neighbouring model, KEY=VALUE (default: lateral bands +10 %%)")
    parser.add_argument("--cases", type=int, default=None, help="only the first N cases")
    args = parser.parse_args()
    keep_freed_memory()   # as the command line runs
    base = cosim.load_config(GRID)
    if args.set.endswith("="):
        args.set += repr(1.1 * base.fem.regions["lateral_bands"].modulus / 1e6)
    cases = [_first(args.cases)] if args.cases else []
    neighbour = [*cases, "study.warm_start=neighbour"]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        run([_first(1)], os.path.join(tmp, "warm-up"), None)   # one-time costs: kernels, mesh
        warm = Gated()
        rows["nominal, from rest"] = run(cases, os.path.join(tmp, "nominal"), warm)
        rows["nominal, from rest, 2 workers"] = run(cases, os.path.join(tmp, "nominal2"), None, 2)
        rows["nominal, neighbour postures"] = run(neighbour, os.path.join(tmp, "neighbour"), None)
        rows["neighbour model, from rest"] = run([*cases, args.set], os.path.join(tmp, "cold"), None)
        warm.offer = True
        rows["neighbour model, warm from nominal"] = run([*cases, args.set], os.path.join(tmp, "warm"), warm)
    n = len(rows["nominal, from rest"][1]["cases"])
    print(f"cosimulated grid, {n} cases; neighbour model: {args.set}")
    print(f"{'run':<42}{'wall s':>9}{'Newton it':>11}{'vs from rest':>14}{'max dF N':>11}")
    for label, (wall, summary) in rows.items():
        ref_wall, ref = rows["neighbour model, from rest" if label.startswith("neighbour") else "nominal, from rest"]
        diff = float(np.abs(forces(summary) - forces(ref)).max())
        print(f"{label:<42}{wall:9.1f}{summary['fe']['newton_iterations']:11d}{ref_wall / wall:13.2f}x{diff:11.1e}")
    print(f"largest cosimulated fingertip force: {float(np.abs(forces(ref)).max()):.3f} N")

if __name__ == "__main__":
    main()
