"""FE posture benchmark: wall time and Newton iterations per posture, and the cost of one
Newton iteration relative to one sparse factorisation of the same tangent matrix.

For each posture of a ``fe_strain`` config (default: configs/validate_strain.yaml) the
apparatus is solved from rest (posture ramp, then tendon-force ramp). The ratio
``time per Newton iteration / time of one splu factorisation`` says how much of an
iteration is spent outside the linear algebra (assembly, contact, springs, line search).
``cpu_s`` is the process CPU time of the solve: on a shared machine it shows the cost
without the time spent waiting for a core.

Run from the repository root::

    python benchmarks/fe_posture.py [--config CFG] [--set KEY=VALUE ...] [--postures 1,3,8]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import scipy.sparse.linalg as spl

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import cosim  # noqa: E402
from fem.model import build_fe_model, potential, tendon_load_vector  # noqa: E402
from fem.solve import solve_posture  # noqa: E402


def factorisation_time(model, u, posture, forces, repeat: int = 3) -> float:
    pot = potential(model, u, posture, tendon_load_vector(model, forces))
    K = pot.tangent.tocsc()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        spl.splu(K)
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/validate_strain.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--postures", default="", help="1-based indices, comma separated (default all)")
    args = parser.parse_args(argv)
    cfg = cosim.load_config(args.config, overrides=args.set)
    t = time.perf_counter()
    model = build_fe_model(cfg.anatomy, cfg.fem)
    print(f"model: {model.mesh.hexes.shape[0]} hexes, {model.ndofs} dofs, built in "
          f"{time.perf_counter() - t:.3f} s")
    forces = dict(cfg.study.tendon_forces)
    chosen = [int(i) - 1 for i in args.postures.split(",") if i] or range(len(cfg.study.postures))
    print(f"{'posture':<10} {'conv':>5} {'time_s':>8} {'cpu_s':>7} {'newton':>7} {'s/iter':>8} {'splu_s':>8} "
          f"{'ratio':>6}")
    for i in chosen:
        named = cfg.study.postures[i]
        t, cpu = time.perf_counter(), time.process_time()
        sol = solve_posture(model, dict(named.posture), forces)
        wall, cpu = time.perf_counter() - t, time.process_time() - cpu
        per_iter = wall / max(sol.newton_iterations, 1)
        fact = factorisation_time(model, sol.u_loaded, sol.posture, forces)
        print(f"{named.name:<10} {str(sol.converged):>5} {wall:8.2f} {cpu:7.2f} {sol.newton_iterations:7d} "
              f"{per_iter:8.4f} {fact:8.4f} {per_iter / fact:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
