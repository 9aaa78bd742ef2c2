"""Wall time of one isometric simulation in OpenSim 4.6 and in ours (mbd), same model.

The case: the finger held in a fixed posture (all coordinates locked, which
with three coordinates and a full-rank fingertip Jacobian is a fixed
fingertip), one muscle (EDC by default) driven by the constant excitation
whose steady state gives ``--fraction`` (10 %) of its F0, all other muscles at
zero excitation (minimum activation), ``--duration`` 0.5 s from rest
(minimum activation, static fibre equilibrium). OpenSim integrates the
exported ``.osim`` (``mbd.osim_export``) with ``opensim.Manager``; ours runs
``mbd.isometric.simulate_isometric`` (scipy ``solve_ivp``, method and
tolerances from ``mbd.integrator``). Both integrate all muscles' activation
and fibre-length states (``--only`` keeps just the driven muscle in both).
Setup (model building, ``initSystem``) is timed apart from the simulation.

Run from the repository root::

    PYTHONPATH=. python benchmarks/mbd_vs_opensim.py --muscle EDC
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from cosim.config import load_config, validate  # noqa: E402

_OSIM_INTEGRATORS = ("RungeKuttaMerson", "RungeKuttaFeldberg", "RungeKutta3", "RungeKutta2",
                     "SemiExplicitEuler2")  # CPodes fails here (Millard fibre-velocity Newton)


def _config(path: str):
    """Finger config (the base file or a full study config) with a dummy study if needed."""
    import yaml
    with open(path, encoding="utf-8") as fh:
        raw = yaml.safe_load(fh)
    if "study" in raw:
        return load_config(path, [])
    raw["study"] = {"type": "mbd_forward", "initial_posture_deg": {}, "duration_s": 0.1}
    return validate(raw)


def run_ours(cfg, muscle: str, q: np.ndarray, excitation: float, duration: float, repeat: int):
    from cosim.study_config import MuscleDrive
    from mbd.isometric import simulate_isometric
    from mbd.model import build_finger, new_data

    t0 = time.perf_counter()
    model = build_finger(cfg.anatomy, cfg.mbd)
    data = new_data(model)
    setup = time.perf_counter() - t0
    drives = {muscle: MuscleDrive(excitation=excitation)}
    times, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate_isometric(model, data, q, drives, duration=duration, subtract_baseline=False,
                                 name="benchmark")
        times.append(time.perf_counter() - t0)
    k = model.muscles.index(muscle)
    return {"setup": setup, "times": times, "force": float(res.force[-1, k]),
            "t": res.t, "f": res.force[:, k], "rhs": res.info.get("rhs_evaluations")}


def run_opensim(cfg, muscle: str, q: np.ndarray, excitation: float, duration: float, repeat: int,
                integrator: str, accuracy: float, muscles_kept, checkpoints):
    import opensim as osim

    from mbd.osim_export import write_osim

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "finger.osim")
        write_osim(cfg.anatomy, cfg.mbd, path, muscles=muscles_kept)
        t0 = time.perf_counter()
        model = osim.Model(path)
        ctrl = osim.PrescribedController()
        ctrl.setName("benchmark_excitation")
        ctrl.addActuator(model.getMuscles().get(muscle))
        ctrl.prescribeControlForActuator(muscle, osim.Constant(excitation))
        model.addController(ctrl)
        coords = model.getCoordinateSet()
        names = [coords.get(i).getName() for i in range(coords.getSize())]
        for i, n in enumerate(names):   # the posture as default values, then locked
            coords.get(n).set_default_value(float(q[i]))
            coords.get(n).set_default_speed_value(0.0)
            coords.get(n).set_locked(True)
        state = model.initSystem()
        setup = time.perf_counter() - t0
    a_min = cfg.mbd.muscle_model.minimum_activation
    times, force = [], None
    for _ in range(repeat):
        s = osim.State(state)
        s.setTime(0.0)
        ms = model.getMuscles()
        for i in range(ms.getSize()):
            ms.get(i).setActivation(s, a_min)
        model.equilibrateMuscles(s)
        t0 = time.perf_counter()
        manager = osim.Manager(model)
        manager.setIntegratorMethod(getattr(osim.Manager, f"IntegratorMethod_{integrator}"))
        manager.setIntegratorAccuracy(accuracy)
        manager.initialize(s)
        end = manager.integrate(duration)
        times.append(time.perf_counter() - t0)
        model.realizeDynamics(end)
        force = model.getMuscles().get(muscle).getTendonForce(end)
        steps = manager.getStateStorage().getSize()
        posture = np.array([coords.get(n).getValue(end) for n in names])
    # untimed: the transient at a few checkpoints (integrating from one to the next)
    s = osim.State(state)
    s.setTime(0.0)
    for i in range(ms.getSize()):
        ms.get(i).setActivation(s, a_min)
    model.equilibrateMuscles(s)
    manager = osim.Manager(model)
    manager.setIntegratorMethod(getattr(osim.Manager, f"IntegratorMethod_{integrator}"))
    manager.setIntegratorAccuracy(accuracy)
    manager.initialize(s)
    transient = []
    for t in checkpoints:
        st = manager.integrate(t)
        model.realizeDynamics(st)
        transient.append(model.getMuscles().get(muscle).getTendonForce(st))
    if not np.allclose(posture, q, atol=1e-9, rtol=0):
        raise RuntimeError(f"OpenSim did not hold the posture: {posture} != {q}")
    return {"setup": setup, "times": times, "force": float(force), "steps": int(steps),
            "transient": np.array(transient)}


def main(argv=None) -> int:
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default=os.path.join(here, "..", "configs", "finger.yaml"))
    p.add_argument("--muscle", default="EDC")
    p.add_argument("--posture-deg", type=float, nargs=3, default=(0.0, 45.0, 30.0),
                   metavar=("MCP", "PIP", "DIP"))
    p.add_argument("--fraction", type=float, default=0.10, help="steady force / F0 (default 0.1)")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time [s]")
    p.add_argument("--repeat", type=int, default=5, help="runs of each; the best time is reported")
    p.add_argument("--only", action="store_true", help="keep only the driven muscle in both models")
    p.add_argument("--osim-integrator", default="RungeKuttaMerson", choices=_OSIM_INTEGRATORS)
    p.add_argument("--osim-accuracy", type=float, default=None,
                   help="OpenSim integrator accuracy (default: our rtol, mbd.integrator.rtol)")
    args = p.parse_args(argv)

    cfg = _config(args.config)
    if args.muscle not in cfg.mbd.muscles:
        p.error(f"no muscle {args.muscle!r}; choose from {', '.join(cfg.mbd.muscles)}")
    if args.only:
        cfg = dataclasses.replace(cfg, mbd=dataclasses.replace(
            cfg.mbd, muscles={args.muscle: cfg.mbd.muscles[args.muscle]}))
    from mbd.model import build_finger, mt_lengths, new_data
    from mbd.muscle import activation_for_force

    model = build_finger(cfg.anatomy, cfg.mbd)
    if model.joint_names != ("mcp", "pip", "dip"):
        p.error(f"the benchmark expects coordinates mcp, pip, dip, not {model.joint_names}")
    q = np.radians(args.posture_deg)
    k = model.muscles.index(args.muscle)
    lmt = mt_lengths(model, new_data(model), q)
    f0 = float(model.muscles.max_isometric_force[k])
    u = activation_for_force(model.muscles, k, args.fraction * f0, float(lmt[k]))
    accuracy = args.osim_accuracy if args.osim_accuracy is not None else cfg.mbd.integrator.rtol

    checkpoints = [t for t in (0.005, 0.01, 0.02, 0.05, 0.1, 0.2) if t < args.duration]
    checkpoints.append(args.duration)
    ours = run_ours(cfg, args.muscle, q, u, args.duration, args.repeat)
    osim_res = run_opensim(cfg, args.muscle, q, u, args.duration, args.repeat, args.osim_integrator,
                           accuracy, [args.muscle] if args.only else None, checkpoints)

    t_ours, t_osim = min(ours["times"]), min(osim_res["times"])
    icfg = cfg.mbd.integrator
    print(f"isometric {args.muscle}, posture MCP/PIP/DIP {tuple(args.posture_deg)} deg, "
          f"excitation {u:.5f} (target {args.fraction:g} F0 = {args.fraction * f0:.4f} N), "
          f"{args.duration:g} s, {model.muscles.n} muscle(s) in both models (OpenSim integrates "
          f"all their states; ours only the driven muscle's, since idle muscles carry no force)")
    print(f"  ours    : {t_ours * 1e3:9.1f} ms  (setup {ours['setup'] * 1e3:.1f} ms; solve_ivp "
          f"{icfg.method} rtol {icfg.rtol:g} atol {icfg.atol:g}, {ours['rhs']} rhs evaluations)")
    print(f"  OpenSim : {t_osim * 1e3:9.1f} ms  (setup {osim_res['setup'] * 1e3:.1f} ms; "
          f"{args.osim_integrator} accuracy {accuracy:g}, {osim_res['steps']} stored states)")
    print(f"  ratio OpenSim / ours: {t_osim / t_ours:.2f}")
    rel = osim_res["force"] / ours["force"] - 1.0
    print(f"  final tendon force: ours {ours['force']:.6f} N, OpenSim {osim_res['force']:.6f} N "
          f"(rel. diff {rel:+.2e})")
    print("  transient (tendon force [N]):   t [s]      ours   OpenSim")
    f_ours = np.interp(checkpoints, ours["t"], ours["f"])
    for t, a, b in zip(checkpoints, f_ours, osim_res["transient"]):
        print(f"  {'':30s}{t:6.3f}  {a:8.5f}  {b:8.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
