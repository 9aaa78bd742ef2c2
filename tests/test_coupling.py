"""Coupling machinery: accelerations against theory, schemes, interface checks, custom partners."""
from __future__ import annotations

import os
import re

import numpy as np
import pytest

import cosim
from cosim.coupling.acceleration import IQNILS, Aitken, ConstantRelaxation
from cosim.coupling.convergence import Measure
from cosim.coupling.fields import Fields
from cosim.coupling.interface import InterfaceError, check_frames
from cosim.coupling.schemes import ImplicitScheme
from cosim.core.errors import ConfigError

from conftest import CONFIGS

ROOT = os.path.dirname(CONFIGS)
JOINTS = ("mcp", "pip", "dip")


# ----------------------------------------------------------------------------------------
# accelerations on a linear fixed-point problem x = A x + b (spectral radius 0.9 / 1.5)

def _linear_problem(radius: float, n: int = 5, seed: int = 3):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A = Q @ np.diag(np.linspace(-radius, radius, n)) @ Q.T
    b = rng.normal(size=n)
    return (lambda x: (A @ x + b, None)), np.linalg.solve(np.eye(n) - A, b)


def _iterations(acc, radius, n=5, max_iterations=2000):
    op, exact = _linear_problem(radius, n)
    fields = Fields((("joint_moments", tuple(f"x{i}" for i in range(n)), 1.0),))
    scheme = ImplicitScheme(acc, (Measure("joint_moments", "absolute", 1e-10),), max_iterations=max_iterations)
    res = scheme.solve_window(op, np.zeros(n), fields, 0, [])
    return res, exact


def test_iqn_ils_solves_a_linear_map_in_at_most_n_plus_2_iterations():
    res, exact = _iterations(IQNILS(0.5, reuse_windows=0, filter_limit=1e-8), radius=1.5)
    assert res.converged and res.iterations <= 5 + 2
    np.testing.assert_allclose(res.x, exact, atol=1e-9)


def test_aitken_beats_constant_relaxation_and_rescues_a_divergent_map():
    const, _ = _iterations(ConstantRelaxation(0.5), radius=0.9)
    aitken, exact = _iterations(Aitken(0.5), radius=0.9)
    assert const.converged and aitken.converged
    assert aitken.iterations < const.iterations / 2, (aitken.iterations, const.iterations)
    divergent, _ = _iterations(Aitken(0.5), radius=1.5)
    assert divergent.converged


def test_aitken_clips_its_factor_to_the_largest_magnitude():
    """After a jump of the residual (the surrogate refresh of configs/cosim_free_extension.yaml) the
    Irons-Tuck estimates swung to -4.9 and the window diverged: they are clipped to +-max_relaxation."""
    x = np.zeros(2)
    for cap, images, expected in ((1.0, ([1.0, 0.0], [3.0, 0.0]), -0.5 * 1.0 * 2.0 / 4.0),   # within the cap
                                  (1.0, ([1.0, 0.0], [0.9, 0.0]), 1.0),       # -0.5 * 1 * (-0.1) / 0.01 = 5
                                  (1.0, ([1.0, 0.0], [1.1, 0.0]), -1.0),      # -0.5 * 1 * 0.1 / 0.01 = -5
                                  (100.0, ([1.0, 0.0], [0.9, 0.0]), 5.0)):
        acc = Aitken(0.5, max_relaxation=cap)
        acc.start_window()
        acc.next(x, np.array(images[0]))
        assert acc.omega == 0.5                      # the first iteration: the initial factor
        acc.next(x, np.array(images[1]))
        assert acc.omega == pytest.approx(expected)


def test_iqn_ils_reuses_earlier_windows():
    op, exact = _linear_problem(1.2)
    fields = Fields((("joint_moments", tuple("abcde"), 1.0),))
    acc = IQNILS(0.5, reuse_windows=4, filter_limit=1e-8)
    scheme = ImplicitScheme(acc, (Measure("joint_moments", "absolute", 1e-10),), max_iterations=50)
    first = scheme.solve_window(op, np.zeros(5), fields, 0, [])
    second = scheme.solve_window(op, np.ones(5), fields, 1, [])
    assert second.iterations < first.iterations


def test_a_window_that_does_not_converge_is_flagged_and_logged():
    op, _ = _linear_problem(0.99)
    fields = Fields((("joint_moments", tuple("abcde"), 1.0),))
    log: list = []
    res = ImplicitScheme(ConstantRelaxation(0.1), (Measure("joint_moments", "absolute", 1e-12),),
                         max_iterations=3).solve_window(op, np.zeros(5), fields, 7, log)
    assert not res.converged and res.iterations == 3
    assert [r["iteration"] for r in log] == [1, 2, 3] and all(r["window"] == 7 for r in log)
    assert not any(r["accepted"] for r in log) and "absolute_joint_moments" in log[0]


def test_relative_measure_of_a_zero_field_counts_as_converged():
    m = Measure("tendon_forces", "relative", 1e-3)
    assert m.met(np.zeros(2), np.zeros(2)) and not m.met(np.ones(2), np.zeros(2))


def test_fields_pack_and_unpack_round_trip_with_scales():
    f = Fields((("joint_moments", JOINTS, 1e-3), ("tendon_forces", ("EDC",), 2.0)))
    x = f.pack({"joint_moments": [0.01, -0.002, 0.0], "tendon_forces": [4.0]})
    np.testing.assert_allclose(x, [10.0, -2.0, 0.0, 2.0])
    assert f.labelled(x)["tendon_forces"] == {"EDC": 4.0}


# ----------------------------------------------------------------------------------------
# config and interface checks

@pytest.mark.parametrize("override, path", [
    ("study.fe_tendons.EDC=FDS", "study.fe_tendons.EDC"),
    ("study.fe_tendons.XYZ=EDC", "study.fe_tendons.XYZ"),
    ("study.coupling.scheme=explicit", "study.coupling.scheme"),
    ("study.coupling.min_iterations=50", "study.coupling.min_iterations"),
    ("study.coupling.acceleration.type=broyden", "study.coupling.acceleration.type"),
])
def test_bad_coupling_config_names_the_key(override, path):
    with pytest.raises(ConfigError) as err:
        cosim.load_config(os.path.join(CONFIGS, "validate_fingertip.yaml"), [override])
    assert path in str(err.value)


def test_window_longer_than_the_run_is_refused():
    with pytest.raises(ConfigError, match="study.window_s"):
        cosim.load_config(os.path.join(CONFIGS, "cosim_free_extension.yaml"), ["study.window_s=1.0"])


def test_frame_check_catches_an_axis_that_differs_between_the_models():
    from fem.model import build_fe_model
    from mbd.model import build_finger, new_data
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_fingertip.yaml"), ["fem.mesh.size_mm=3"])
    other = cosim.load_config(os.path.join(CONFIGS, "validate_fingertip.yaml"), ["anatomy.pip.axis=[0,1,0.2]"])
    fe = build_fe_model(cfg.anatomy, cfg.fem)
    same = build_finger(cfg.anatomy, cfg.mbd)
    report = check_frames(fe, same, new_data(same), [{"pip": 0.5}, {}])
    assert report["max_axis_difference_deg"] < 1e-9 and report["max_centre_difference_m"] < 1e-12
    wrong = build_finger(other.anatomy, other.mbd)
    with pytest.raises(InterfaceError, match="axes by"):
        check_frames(fe, wrong, new_data(wrong), [{"pip": 0.5}])


# ----------------------------------------------------------------------------------------
# the replacement logic, checked with a partner that returns the MBD muscles' own moments

class MuscleMomentApparatus:
    """Returns R^T f of the MBD muscle paths: the cosimulation must then equal the MBD alone."""

    def __init__(self, finger, data, posture):
        from mbd.model import moment_arms, q_from_posture
        self.R = moment_arms(finger, data, q_from_posture(finger, posture))
        self.names = finger.muscles.names

    def joint_moments(self, posture, tendon_forces):
        tau = sum(self.R[self.names.index(t)] * f for t, f in tendon_forces.items())
        return dict(zip(JOINTS, np.broadcast_to(tau, 3)))


@pytest.mark.parametrize("scheme", ["sequential", "implicit"])
def test_an_apparatus_equal_to_the_muscles_reproduces_the_mbd_fingertip_force(scheme, tmp_path):
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_fingertip.yaml"),
                            [f"study.coupling.scheme={scheme}", "study.write_fields=false",
                             "study.cases=[{name: FPI, muscles: {FPI: {target_force_fraction: 0.1}}},"
                             " {name: EDC, muscles: {EDC: {target_force_fraction: 0.1}}}]"])
    from mbd.model import build_finger, new_data
    finger = build_finger(cfg.anatomy, cfg.mbd)
    s = cosim.run(cfg, str(tmp_path), apparatus=MuscleMomentApparatus(finger, new_data(finger),
                                                                    cfg.study.posture)).summary()
    assert "fe" not in s     # a partner without solves() reports no solver statistics
    for c in s["cases"]:
        assert c["cosimulated"]["magnitude_N"] == pytest.approx(c["mbd_only"]["magnitude_N"], rel=1e-9)
        assert c["cosimulated"]["direction_deg"] == pytest.approx(c["mbd_only"]["direction_deg"], abs=1e-7)
        assert c["static_balance_residual_Nm"] < 1e-12
        assert c["coupling"]["converged"]
        if scheme == "implicit":
            assert c["coupling"]["iterations"] <= 6, c["coupling"]
    assert (tmp_path / "iterations.csv").exists() and s["apparatus"] == "MuscleMomentApparatus"


# ----------------------------------------------------------------------------------------
# the README's custom-coupling example runs as written

def _readme_example() -> str:
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        text = fh.read()
    block = re.search(r"<!-- custom-coupling-example -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README lacks the custom-coupling example"
    return block.group(1)


def test_readme_custom_coupling_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    code = _readme_example().replace('"out/custom_coupling"', repr(str(tmp_path)))
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    s = namespace["summary"]
    assert s["converged"] and s["windows"] == 5
    assert s["total_iterations"] >= s["windows"]
    assert s["final_posture_deg"]["pip"] < 45.0          # the EDC extends the finger
    assert (tmp_path / "iterations.csv").exists() and (tmp_path / "convergence.csv").exists()
    assert "iterations" in capsys.readouterr().out


def test_fe_apparatus_reuses_the_posture_ramp_with_the_same_result():
    from fem.model import build_fe_model
    from cosim.coupling.apparatus import FeApparatus
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_fingertip.yaml"), ["fem.mesh.size_mm=3"])
    model = build_fe_model(cfg.anatomy, cfg.fem)
    posture = dict(cfg.study.posture)
    reusing = FeApparatus(model)
    reusing.joint_moments(posture, {"EDC": 3.0})
    second = reusing.joint_moments(posture, {"FPI": 3.0})
    fresh = FeApparatus(model).joint_moments(posture, {"FPI": 3.0})
    first_its, second_its = (r.newton_iterations for r in reusing.solves())
    assert second_its < first_its
    for j in JOINTS:
        assert second[j] == pytest.approx(fresh[j], rel=1e-6, abs=1e-9)


def test_warm_guess_from_a_neighbouring_modulus_reaches_the_cold_equilibrium_in_fewer_iterations():
    """The sweep's warm start (fem.solve.WarmGuess): same equilibrium as a cold solve, a fraction of the work."""
    from fem.model import build_fe_model
    from fem.outputs import slip_strains
    from fem.solve import solve_posture, warm_guess
    path = os.path.join(CONFIGS, "validate_fingertip.yaml")
    nominal = cosim.load_config(path, ["fem.mesh.size_mm=3"])
    softer = cosim.load_config(path, ["fem.mesh.size_mm=3", "fem.regions.lateral_bands.modulus_MPa=94.8"])
    posture, forces = dict(nominal.study.posture), {"EDC": 3.0}
    m0, m1 = build_fe_model(nominal.anatomy, nominal.fem), build_fe_model(softer.anatomy, softer.fem)
    neighbour = solve_posture(m0, posture, forces)
    cold = solve_posture(m1, posture, forces)
    warm = solve_posture(m1, posture, forces, warm=warm_guess(m0, neighbour))
    assert neighbour.converged and cold.converged and warm.converged
    assert [s.phase for s in warm.steps] == ["posture", "force"]      # one step each, no ramp
    assert warm.newton_iterations < 0.5 * cold.newton_iterations
    a, b = slip_strains(m1, cold), slip_strains(m1, warm)
    for key in a:
        assert b[key] == pytest.approx(a[key], rel=1e-5, abs=1e-9)
    assert np.max(np.abs(warm.u_loaded - cold.u_loaded)) < 1e-7     # metres
    # the warm posture step starts unshifted (solver.warm_initial_shift): the shift of a ramp from rest
    # would only damp the first steps of a Newton solve that starts close
    shifted = cosim.load_config(path, ["fem.mesh.size_mm=3", "fem.regions.lateral_bands.modulus_MPa=94.8",
                                       "fem.solver.warm_initial_shift=1e-3"])
    damped = solve_posture(build_fe_model(shifted.anatomy, shifted.fem), posture, forces,
                           warm=warm_guess(m0, neighbour))
    assert damped.converged and warm.steps[0].iterations < damped.steps[0].iterations
    assert np.max(np.abs(warm.u_loaded - damped.u_loaded)) < 1e-7
    # a solution offered to its own model and posture (a posture repeated in a sweep) is already the
    # equilibrium: no Newton iteration, although its contact nodes sit inside the penalty's reach, which
    # the predictors' projection onto the bone surfaces would undo (the lower energy is taken)
    from fem.solve import _project_out
    assert _project_out(m0, neighbour.u_loaded, posture) is not neighbour.u_loaded
    again = solve_posture(m0, posture, forces, warm=warm_guess(m0, neighbour))
    assert again.converged and again.newton_iterations == 0
    assert np.max(np.abs(again.u_loaded - neighbour.u_loaded)) < 1e-12


def test_a_warm_guess_from_a_neighbouring_posture_carries_its_load_increment():
    """Across postures (a free movement's FE solves) the neighbour's loaded state does not fit the new
    posture; its load-induced deviations added to this posture's unloaded state do: the force step
    starts from them (lowest energy) and reaches the same loaded state as without a warm guess."""
    from fem.model import build_fe_model
    from fem.solve import WarmGuess, solve_posture, warm_guess
    cfg = cosim.load_config(os.path.join(CONFIGS, "cosim_free_extension.yaml"), ["fem.mesh.size_mm=3"])
    model = build_fe_model(cfg.anatomy, cfg.fem)
    forces = {"EDC": 1.21, "FPI": 0.288, "LUM": 0.244}
    a = {"mcp": np.radians(30), "pip": np.radians(45), "dip": np.radians(30)}
    b = {"mcp": np.radians(31.1), "pip": np.radians(39.9), "dip": np.radians(27.9)}
    guess = warm_guess(model, solve_posture(model, a, forces))
    cold = solve_posture(model, b, forces)
    warm = solve_posture(model, b, forces, warm=guess)
    unloaded_only = solve_posture(model, b, forces, warm=WarmGuess(guess.unloaded))
    assert cold.converged and warm.converged and unloaded_only.converged
    assert warm.steps[-1].iterations < unloaded_only.steps[-1].iterations
    assert np.max(np.abs(warm.u_loaded - unloaded_only.u_loaded)) < 1e-7     # metres
    assert np.max(np.abs(warm.u_loaded - cold.u_loaded)) < 1e-6
    # at the neighbour's own unloaded state (a coupling loop's next solve) the sum is its loaded
    # state again: not offered twice
    from fem.solve import _loaded_guesses
    assert len(_loaded_guesses(model, b, warm.u_unloaded, guess)) == 2
    same = warm_guess(model, warm)
    assert len(_loaded_guesses(model, b, warm.u_unloaded, same)) == 1


def test_surrogate_answers_near_samples_solves_far_ones_and_is_exact_on_a_plane():
    from types import SimpleNamespace
    from cosim.coupling.surrogate import SurrogateApparatus

    class Plane:
        calls = 0

        def joint_moments(self, posture, forces):
            Plane.calls += 1
            return {"mcp": -0.008 * forces["EDC"] + 0.01 * posture["pip"], "pip": -0.003 * forces["EDC"],
                    "dip": 0.002 * posture["mcp"]}

    cfg = SimpleNamespace(angle_scale=np.radians(5), force_scale=0.5, trust_radius=1.0, verify_radius=0.3,
                          tolerance=1e-4)
    s = SurrogateApparatus(Plane(), JOINTS, ("EDC",), cfg)
    rng = np.random.default_rng(1)
    for _ in range(12):   # spread samples: each is farther than the trust radius from the others
        s.joint_moments(dict(zip(JOINTS, rng.uniform(0, 1.5, 3))), {"EDC": rng.uniform(0, 6)})
    assert s.stats.true_solves == Plane.calls
    near = {"mcp": 0.5, "pip": 0.7, "dip": 0.4}
    for k in range(20):
        p = {j: a + 0.01 * np.sin(k + i) for i, (j, a) in enumerate(near.items())}
        s.joint_moments(p, {"EDC": 3.0 + 0.05 * k})
    assert s.stats.report()["fe_solves_saved"] >= 15   # 20 requests close together
    got = s.joint_moments(near, {"EDC": 3.0})
    want = Plane().joint_moments(near, {"EDC": 3.0})
    for j in JOINTS:   # a local plane through samples of a plane, ridge-shrunk slopes: close
        assert got[j] == pytest.approx(want[j], abs=2e-4)
    assert s.verify(near, {"EDC": 3.0})   # within tolerance, and the check solves once
    before = s.stats.true_solves
    far = s.joint_moments({"mcp": 3.0, "pip": 3.0, "dip": 3.0}, {"EDC": 20.0})   # outside every sample's trust
    assert s.stats.true_solves == before + 1
    assert far == Plane().joint_moments({"mcp": 3.0, "pip": 3.0, "dip": 3.0}, {"EDC": 20.0})
