"""FE posture benchmark: the current solver settings and a peer (the previous settings, or SuperLU) side by side.

For each posture of a ``fe_strain`` config (default: configs/validate_strain.yaml) the
apparatus is solved from rest (posture ramp, then tendon-force ramp) twice: with the
config as it is ("ours") and with a peer: ``--peer previous`` (default), the solver
settings used before 2026-12-18 (three initial posture steps, intermediate posture steps
converged to 1e-2, no stall rule, no step floor, SuperLU; ``PEERS``), or ``--peer
superlu``, ours with the SuperLU factorisation instead of the LDL^T. Per posture it prints, for both, the
converged flag, Newton iterations, CPU and wall time and the slip strains of Eq. 1 of
Jadelis et al. 2023, then the ratio peer / ours of iterations and CPU time and the
strain differences. ``cpu_s`` is the process CPU time of the solve: on a shared machine
it shows the cost without the time spent waiting for a core.

Then how many Newton solves the LDL^T handed to SuperLU, and the linear algebra on the
tangent of the last loaded state: one SuperLU factorisation (fem.linear.factorise), one
solve with the reused ordering (fem.linear.OrderedSolver), one with the reused analysis of
the LDL^T (fem.linear.LDLSolver, the default: its upper-triangle extraction and residual
check included), and, when installed, PARDISO (pypardiso) and CHOLMOD (scikit-sparse), neither of
which the project depends on.

Run from the repository root::

    python benchmarks/fe_posture.py [--config CFG] [--set KEY=VALUE ...] [--postures 1,3,8]
        [--peer previous|superlu] [--only ours|peer]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import cosim  # noqa: E402
from cosim.pool import keep_freed_memory  # noqa: E402
from fem.linear import LDLSolver, OrderedSolver, factorise  # noqa: E402
from fem.model import build_fe_model, potential, tendon_load_vector  # noqa: E402
from fem.outputs import slip_strains  # noqa: E402
from fem.solve import solve_posture  # noqa: E402

#: the peers, as config overrides: the solver settings before 2026-12-18, and ours with SuperLU
PEERS = {"previous": ("fem.solver.rotation_steps=3", "fem.solver.posture_step_tolerance=0.01",
                      "fem.solver.stall_iterations=0", "fem.solver.min_step=1e-12",
                      "fem.solver.linear_solver=superlu"),
         "superlu": ("fem.solver.linear_solver=superlu",)}


def _best(f, repeat: int = 3) -> float:
    """Smallest CPU time [s] of ``repeat`` calls of ``f``."""
    best = np.inf
    for _ in range(repeat):
        t = time.process_time()
        f()
        best = min(best, time.process_time() - t)
    return best


def linear_solver_times(K) -> dict:
    """CPU time [s] of one factorisation of the symmetric tangent ``K`` by each available solver."""
    out = {"superlu": _best(lambda: factorise(K))}
    reuse = OrderedSolver()
    b = np.ones(K.shape[0])
    reuse.solve(K, b)
    out["superlu_reused_ordering"] = _best(lambda: reuse.solve(K, b))
    ldl = LDLSolver()
    ldl.solve(K, b)
    # a solve handed to SuperLU would time SuperLU as well: say so in the label
    label = "ldl_reused_analysis" + (" (fell back to SuperLU)" if ldl.fallbacks else "")
    out[label] = _best(lambda: ldl.solve(K, b))
    try:
        import scipy.sparse as sp
        from pypardiso import PyPardisoSolver
        upper = sp.triu(K, format="csr")
        upper.sort_indices()
        solver = PyPardisoSolver(mtype=-2)   # real symmetric indefinite
        solver.factorize(upper)
        out["pardiso_analysis_and_factorisation"] = _best(lambda: (solver.free_memory(everything=True),
                                                                   solver.factorize(upper)))
    except ImportError:
        pass
    try:
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, analyze
        A = K.tocsc()
        factor = analyze(A, mode="simplicial")
        try:
            factor.cholesky_inplace(A)
            out["cholmod_numeric"] = _best(lambda: factor.cholesky_inplace(A))
        except CholmodNotPositiveDefiniteError:
            out["cholmod_numeric"] = float("nan")   # an indefinite tangent: no Cholesky
    except ImportError:
        pass
    return out


def _solve(model, posture, forces):
    t, cpu = time.perf_counter(), time.process_time()
    sol = solve_posture(model, posture, forces)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    strains = slip_strains(model, sol) if sol.converged else {"CS": np.nan, "TS": np.nan}
    return sol, wall, cpu, {k: 100.0 * v for k, v in strains.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/validate_strain.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--postures", default="", help="1-based indices, comma separated (default all)")
    parser.add_argument("--peer", choices=tuple(PEERS), default="previous", help="what ours is compared with")
    parser.add_argument("--only", choices=("ours", "peer"), help="run one of the two")
    args = parser.parse_args(argv)
    keep_freed_memory()   # as the command line runs
    variants = {"ours": list(args.set), args.peer: list(args.set) + list(PEERS[args.peer])}
    if args.only:
        variants = {name: v for name, v in variants.items() if (name == "ours") == (args.only == "ours")}
    models = {}
    for name, overrides in variants.items():
        cfg = cosim.load_config(args.config, overrides=overrides)
        models[name] = build_fe_model(cfg.anatomy, cfg.fem)
    model = next(iter(models.values()))
    print(f"model: {model.mesh.hexes.shape[0]} hexes, {model.ndofs} dofs; OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
          + "".join(f"; {name} = {' '.join(PEERS[name])}" for name in variants if name in PEERS))
    forces = dict(cfg.study.tendon_forces)
    chosen = [int(i) - 1 for i in args.postures.split(",") if i] or range(len(cfg.study.postures))
    cols = "".join(f" {n[:4] + '_' + c:>10}" for n in variants for c in ("it", "cpu_s", "wall_s", "CS%", "TS%"))
    print(f"{'posture':<10}{cols}" + (f" {'it_ratio':>8} {'cpu_ratio':>9} {'dCS%':>9} {'dTS%':>9}"
                                      if len(variants) == 2 else ""))
    last, fallbacks = None, dict.fromkeys(variants, 0)
    for i in chosen:
        named = cfg.study.postures[i]
        row, res = f"{named.name:<10}", {}
        for name, m in models.items():
            sol, wall, cpu, s = _solve(m, dict(named.posture), forces)
            res[name] = (sol, cpu, s)
            fallbacks[name] += sol.linear_fallbacks
            flag = "" if sol.converged else "!"
            row += (f" {str(sol.newton_iterations) + flag:>10} {cpu:10.2f} {wall:10.2f} {s['CS']:10.6f}"
                    f" {s['TS']:10.6f}")
            last = (m, sol)
        if len(res) == 2:
            (so, co, s_o), (sp_, cp, s_p) = res["ours"], res[args.peer]
            row += (f" {sp_.newton_iterations / max(so.newton_iterations, 1):8.2f} {cp / max(co, 1e-9):9.2f}"
                    f" {s_o['CS'] - s_p['CS']:9.2e} {s_o['TS'] - s_p['TS']:9.2e}")
        print(row, flush=True)
    for name, m in models.items():
        if m.config.solver.linear_solver == "ldl":
            print(f"{name}: {fallbacks[name]} of the Newton solves handed by the LDL^T to SuperLU")
    m, sol = last
    K = potential(m, sol.u_loaded, sol.posture, tendon_load_vector(m, forces)).tangent
    print("one solve of the loaded tangent, factorisation included (CPU s): " +
          ", ".join(f"{k} {v:.4f}" for k, v in linear_solver_times(K).items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
