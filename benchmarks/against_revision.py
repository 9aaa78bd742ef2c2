"""Revision benchmark: one ``cosim`` command with this checkout and with an earlier revision.

The peer is the previous solver itself: the earlier revision is checked out beside the
repository (``git worktree``, removed afterwards) and the same command runs in it (its code
and its shipped configs), one run after the other on the same machine. Both runs are timed by the wall clock of the
whole command (interpreter start included) and by the ``wall_time_s`` their
``summary.json`` records; their results are compared number by number (the records'
own times and iteration counts left out) and the largest differences printed, so a
speed-up that changes results shows. Each side first runs a short multibody study once,
untimed, so that neither pays for compiling its numba kernels in the timed run.

Goals of the speed issue it measures (2 cores)::

    python benchmarks/against_revision.py --rev e8aa090 -- sweep configs/sweep_modulus.yaml --workers 2
    python benchmarks/against_revision.py --rev e8aa090 -- run configs/cosim_free_extension.yaml

``--repeat N`` runs each side N times and reports the best.
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
WARM_UP = ("run", os.path.join("configs", "mbd_free_extension.yaml"))
_SKIP = ("time", "iteration", "worker", "versions", "hash", "path", "factorisation")


def _cosim(source: str, args: list[str], out: str) -> float:
    """Run ``cosim ARGS -o OUT`` in the checkout ``source`` (its package and its configs); wall time [s]."""
    env = {**os.environ, "PYTHONPATH": source + os.pathsep + os.environ.get("PYTHONPATH", "")}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", *args, "-o", out], cwd=source, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"cosim {' '.join(args)} failed with {source}:\n{done.stderr[-2000:]}")
    return wall


def _numbers(value, path: str = "") -> dict[str, float]:
    """Numeric leaves of a JSON value by dotted path, without times, counts and provenance."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not any(word in str(k) for word in _SKIP):
                out.update(_numbers(v, f"{path}.{k}" if path else str(k)))
        return out
    if isinstance(value, list):
        out = {}
        for i, v in enumerate(value):
            out.update(_numbers(v, f"{path}[{i}]"))
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return {path: float(value)}
    return {}


def _load(path: str):
    """The JSON value in the file ``path``."""
    with open(path) as fh:
        return json.load(fh)


def _results(out: str) -> dict[str, float]:
    """A sweep's case results by where the case sits in the sweep (its labels: a case id hashes
    the whole config, so a new config key with its default renames every case), or a run's
    summary and its case records (``cases/NAME.json``, by name)."""
    records = {os.path.splitext(os.path.basename(p))[0]: _load(p)
               for p in sorted(glob.glob(os.path.join(out, "cases", "*.json")))}
    if any("results" in r for r in records.values()):   # a sweep's
        merged = {}
        for record in records.values():
            labels = record.get("labels")
            where = ",".join(f"{k}={v}" for k, v in sorted(labels.items())) if labels else record["id"]
            merged.update(_numbers(record.get("results", {}), where))
        return merged
    merged = _numbers(_load(os.path.join(out, "summary.json")))
    for name, record in records.items():
        merged.update(_numbers(record, name))
    return merged


def _family(key: str) -> str:
    """The kind of a result (its last name without indices), for the table of differences."""
    return key.rsplit(".", 1)[-1].split("[")[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", required=True, help="the earlier revision (commit, tag or branch)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--show", type=int, default=8, help="kinds of results with the largest differences")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- then a cosim command without -o")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command or "-o" in command or "--output" in command:
        parser.error("give the cosim command after --, without -o (each side writes its own folder)")
    with tempfile.TemporaryDirectory() as tmp:
        peer = os.path.join(tmp, "peer")
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", "-q", peer, args.rev], check=True)
        try:
            sides = {"this checkout": ROOT, f"revision {args.rev}": peer}
            times, summaries, results = {}, {}, {}
            for name, source in sides.items():
                _cosim(source, list(WARM_UP), os.path.join(tmp, f"warm_{len(times)}"))
                best, recorded = math.inf, math.inf
                for k in range(args.repeat):
                    out = os.path.join(tmp, f"out_{len(times)}_{k}")
                    best = min(best, _cosim(source, command, out))
                    summary = _load(os.path.join(out, "summary.json"))
                    recorded = min(recorded, float(summary.get("wall_time_s", math.nan)))
                times[name], summaries[name], results[name] = best, recorded, _results(out)
                print(f"{name:<24} {best:8.1f} s wall ({recorded:.1f} s in summary.json)", flush=True)
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", peer], check=False)
    ours, theirs = (results[n] for n in sides)
    (a, b) = (times[n] for n in sides)
    print(f"ratio (revision / this checkout): {b / a:.2f}x wall, "
          f"{list(summaries.values())[1] / list(summaries.values())[0]:.2f}x in summary.json")
    shared = sorted(set(ours) & set(theirs))
    print(f"{len(shared)} numbers compared ({len(set(ours) ^ set(theirs))} only on one side)")
    if not shared:
        print("  nothing to compare: the two runs share no result (a sweep's cases are matched by"
              " their labels, a run's by its summary's and case records' keys)")
    worst: dict[str, tuple[float, str]] = {}
    for key in shared:
        d = abs(ours[key] - theirs[key])
        kind = _family(key)
        if d > worst.get(kind, (-1.0, ""))[0]:
            worst[kind] = (d, key)
    for kind, (d, key) in sorted(worst.items(), key=lambda kv: -kv[1][0])[:args.show]:
        print(f"  largest difference in {kind:<28} {d:.3e}  ({key})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
