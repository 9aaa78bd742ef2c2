"""Cosimulation benchmark: wall time of the whole fingertip-force validation study.

Runs ``configs/validate_fingertip.yaml`` (four muscles, each: MBD isometric
simulation, one FE solve from rest, MBD fingertip solve) in-process, ``--repeat``
times, and reports the best wall time, the FE share, per-case FE times, and the
ratio to the reference study's workflow (about 15 min per muscle case, Jadelis et al. 2023, section 4,
so 60 min for the four). Target: <= 30 s on a 2-core machine.

Run from the repository root::

    python benchmarks/cosim_validation.py [--set KEY=VALUE ...] [--repeat 2]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import cosim  # noqa: E402
from cosim.pool import keep_freed_memory  # noqa: E402

REFERENCE_S = 4 * 15 * 60.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/validate_fingertip.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv)
    keep_freed_memory()   # as the command line runs
    overrides = ["study.write_fields=false", *args.set]
    best = None
    for k in range(args.repeat):
        cfg = cosim.load_config(args.config, overrides=overrides)
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            summary = cosim.run(cfg, out).summary()
            wall = time.perf_counter() - start
        print(f"run {k + 1}: {wall:.2f} s (FE {summary['fe']['wall_time_s']:.2f} s in "
              f"{summary['fe']['solves']} solves, {summary['fe']['newton_iterations']} Newton iterations)")
        if best is None or wall < best[0]:
            best = (wall, summary)
    wall, summary = best
    print(f"{'case':<6} {'FE_s':>6} {'newton':>7} {'cosim_N':>8} {'error_%':>8}")
    for c in summary["cases"]:
        fe = c.get("fe", {})
        print(f"{c['name']:<6} {fe.get('wall_time_s', 0):6.2f} {fe.get('newton_iterations', 0):7d} "
              f"{c['cosimulated']['magnitude_N']:8.3f} {c.get('percent_error', {}).get('cosimulated', float('nan')):8.1f}")
    print(f"best wall time {wall:.2f} s; reference workflow ~{REFERENCE_S / 60:.0f} min: ratio "
          f"{REFERENCE_S / wall:.0f}x; target 30 s: {'met' if wall <= 30 else 'not met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
