"""The shipped studies run end to end and write the public summary."""
from __future__ import annotations

import json
import os

import pytest

import cosim

from conftest import CONFIGS

DIRECTION_SIGNS = {  # Jadelis et al. 2023, section 3.2: in the distal phalanx frame
    "EDC": (90.0, 180.0), "EI": (90.0, 180.0),   # proximal and dorsal
    "FPI": (0.0, 90.0), "LUM": (0.0, 90.0),      # distal and dorsal
}


def _run_shipped(tmp_path_factory, config: str):
    """Run a shipped config into a fresh folder: (folder, summary)."""
    out = tmp_path_factory.mktemp(config.split(".")[0])
    cosim.run(cosim.load_config(os.path.join(CONFIGS, config)), str(out))
    with open(out / "summary.json") as fh:
        return out, json.load(fh)


@pytest.fixture(scope="module")
def iso_summary(tmp_path_factory):
    return _run_shipped(tmp_path_factory, "mbd_isometric.yaml")


def test_isometric_summary_has_the_public_keys(iso_summary):
    out, s = iso_summary
    assert set(s) >= {"config_hash", "versions", "cases"}
    assert [c["name"] for c in s["cases"]] == ["EDC", "EI", "FPI", "LUM"]
    for c in s["cases"]:
        assert set(c) >= {"name", "posture_deg", "muscle_forces_N", "moment_arms_m", "joint_moments_Nm",
                          "fingertip_force_N", "fingertip_sagittal"}
        assert c["posture_deg"] == {"mcp": 0.0, "pip": 45.0, "dip": 30.0}
        assert set(c["fingertip_force_N"]) == {"world", "distal"}
        assert set(c["moment_arms_m"]["EDC"]) == {"mcp", "pip", "dip"}
    for name in ("summary.json", "fingertip_forces.csv", "fingertip_forces.png", "timeseries_EDC.csv",
                 "config.resolved.yaml"):
        assert (out / name).exists()


def test_isometric_forces_are_ten_percent_of_f0(iso_summary, iso_config):
    _, s = iso_summary
    for c in s["cases"]:
        f0 = iso_config.mbd.muscles[c["name"]].max_isometric_force
        assert c["muscle_forces_N"][c["name"]] == pytest.approx(0.1 * f0, rel=1e-3)


def test_fingertip_directions_match_the_published_description(iso_summary):
    _, s = iso_summary
    for c in s["cases"]:
        lo, hi = DIRECTION_SIGNS[c["name"]]
        assert lo < c["fingertip_sagittal"]["direction_deg"] < hi, c["name"]


def test_forward_study_runs_and_extends_the_finger(tmp_path):
    cfg = cosim.load_config(os.path.join(CONFIGS, "mbd_free_extension.yaml"),
                            overrides=["study.duration_s=0.08"])
    result = cosim.run(cfg, str(tmp_path))
    assert result.converged and result.cases_in_summary is False
    s = result.summary()
    assert s["converged"]
    assert s["final_posture_deg"]["pip"] < s["initial_posture_deg"]["pip"]
    assert (tmp_path / "trajectory.csv").exists() and (tmp_path / "joint_angles.png").exists()


def test_export_osim_command_writes_the_model(tmp_path):
    import subprocess
    import sys
    import xml.etree.ElementTree as ET
    out = tmp_path / "finger.osim"
    run = subprocess.run([sys.executable, "-m", "cosim.cli", "export-osim",
                          os.path.join(CONFIGS, "mbd_isometric.yaml"), "-o", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    root = ET.parse(out).getroot()
    muscles = root.findall(".//Millard2012EquilibriumMuscle")
    assert {m.get("name") for m in muscles} == {"FDP", "FDS", "FDIm", "FDIL", "EDC", "EI", "FPI", "LUM"}


def test_fe_strain_study_writes_the_public_summary(tmp_path):
    cfg = cosim.load_config(os.path.join(CONFIGS, "validate_strain.yaml"), overrides=[
        "fem.mesh.size_mm=2.5",
        "study.postures=[{name: posture_1, posture_deg: {}}, {name: posture_3, posture_deg: {pip: 45, dip: 30}},"
        " {name: again, posture_deg: {dip: 30, pip: 45}}]"])
    result = cosim.run(cfg, str(tmp_path))
    s = result.summary()
    # a posture listed twice is solved once: the repeat is the first record under its own name
    first, again = s["cases"][1], s["cases"][2]
    assert again["same_as"] == "posture_3" and again["newton_iterations"] == 0 < first["newton_iterations"]
    assert {k: v for k, v in again.items() if k not in ("name", "same_as", "newton_iterations")} == \
        {k: v for k, v in first.items() if k not in ("name", "newton_iterations")}
    assert set(s) >= {"config_hash", "versions", "cases"}
    assert s["all_converged"] and result.converged
    assert result.newton_iterations == sum(c["newton_iterations"] for c in s["cases"])
    for c in s["cases"]:
        assert set(c) >= {"name", "posture_deg", "strain_percent", "joint_moments_Nm", "spring_forces_N",
                          "converged", "newton_iterations", "max_penetration_mm"}
        assert set(c["strain_percent"]) == {"CS", "TS"}
        assert set(c["joint_moments_Nm"]) == {"mcp", "pip", "dip"}
        assert c["strain_percent"]["CS"] > 0 and c["strain_percent"]["TS"] > 0
        assert c["max_penetration_mm"] < 0.05
        assert c["joint_moments_Nm"]["pip"] < 0  # the loaded EDC extends the PIP
    # strain falls with PIP/DIP flexion (the trend the reference study reports)
    assert s["cases"][1]["strain_percent"]["CS"] < s["cases"][0]["strain_percent"]["CS"]
    for name in ("summary.json", "strains.csv", "slip_strains.png", "cases/posture_3.json",
                 "fields/posture_3_loaded.vtu", "fields/posture_3.pvd", "fields/posture_3_bones.vtu"):
        assert (tmp_path / name).exists(), name
    # the fields open in ParaView as the mesh: VTK hexahedron corner order (0-3 one face, 4-7 the
    # opposite one, right-handed), so every corner's edge triple has positive volume (the skfem
    # order written as it is fails at six of the eight corners); the displacement a point field
    import meshio
    import numpy as np
    vtu = meshio.read(tmp_path / "fields" / "posture_3_loaded.vtu")
    p = vtu.points[vtu.cells_dict["hexahedron"]]
    for a, b, c, d in ((0, 1, 3, 4), (1, 2, 0, 5), (2, 3, 1, 6), (3, 0, 2, 7),
                       (4, 7, 5, 0), (5, 4, 6, 1), (6, 5, 7, 2), (7, 6, 4, 3)):
        det = np.einsum("ij,ij->i", np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a]), p[:, d] - p[:, a])
        assert det.min() > 0, (a, det.min())
    assert vtu.point_data["displacement_m"].shape == (len(vtu.points), 3) and "bed" in vtu.point_data


def test_fe_study_without_fem_section_is_a_config_error(tmp_path):
    cfg_file = tmp_path / "no_fem.yaml"
    cfg_file.write_text("extends: " + os.path.join(CONFIGS, "finger.yaml") + "\nfem: null\n"
                        "study: {type: fe_strain, tendon_forces_N: {EDC: 1}, postures: [{name: a, posture_deg: {}}]}\n")
    with pytest.raises(cosim.ConfigError, match="needs the fem section"):
        cosim.load_config(str(cfg_file))


@pytest.fixture(scope="module")
def fingertip_summary(tmp_path_factory):
    return _run_shipped(tmp_path_factory, "validate_fingertip.yaml")


def test_fingertip_validation_summary_has_the_public_keys(fingertip_summary):
    out, s = fingertip_summary
    assert set(s) >= {"config_hash", "versions", "cases", "interface", "all_converged", "max_percent_error"}
    assert [c["name"] for c in s["cases"]] == ["EDC", "EI", "FPI", "LUM"]
    for c in s["cases"]:
        for key in ("cosimulated", "mbd_only"):
            assert set(c[key]) >= {"magnitude_N", "direction_deg"}
        assert c["experimental"]["magnitude_N"] > 0
        assert set(c["reference"]) >= {"opensim_magnitude_N", "cosimulation_magnitude_N"}
        assert c["percent_error"]["cosimulated"] == pytest.approx(
            100 * abs(c["cosimulated"]["magnitude_N"] - c["experimental"]["magnitude_N"])
            / c["experimental"]["magnitude_N"])
        assert c["static_balance_residual_Nm"] < 1e-10
        assert c["coupling"]["converged"] and c["fe"]["converged"]
    assert s["interface"]["max_axis_difference_deg"] < 1e-9
    for name in ("fingertip_forces.csv", "iterations.csv", "fingertip_magnitudes.png", "fingertip_vectors.png",
                 "cases/EDC.json", "fields/EDC.pvd"):
        assert (out / name).exists(), name


def test_fingertip_validation_beats_the_reference_cosimulation_on_every_muscle(fingertip_summary):
    """The fidelity target on the shipped config: every muscle's magnitude error below the reference
    study's cosimulation error (Table 4) and at most 25 %."""
    _, s = fingertip_summary
    for c in s["cases"]:
        err, ref = c["percent_error"]["cosimulated"], c["reference"]["cosimulation_percent_error"]
        assert err < ref and err <= 25.0, (c["name"], err, ref)


def test_fingertip_validation_directions_match_the_published_description(fingertip_summary):
    _, s = fingertip_summary
    for c in s["cases"]:
        lo, hi = DIRECTION_SIGNS[c["name"]]
        assert lo < c["cosimulated"]["direction_deg"] < hi, (c["name"], c["cosimulated"])
        assert c["direction_matches_published"]["cosimulated"]
