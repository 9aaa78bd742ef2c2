"""Sweeps: spec errors, expansion, the store, kill-and-resume, and executor identity."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from cosim.core.errors import ConfigError
from cosim.sweep import expand, load_spec, run_sweep
from cosim.sweep.report import write_reports
from cosim.sweep.cases import distance, plan, point_of, repeats
from cosim.sweep.store import CaseStore
from cosim.sweep.worker import run_case

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = os.path.join(ROOT, "configs")
ISO = os.path.join(CONFIGS, "mbd_isometric.yaml")
EDC_F0 = "mbd.muscles.EDC.max_isometric_force_N"
REPORT = {"magnitude": "fingertip_sagittal.magnitude_N", "direction": "fingertip_sagittal.direction_deg"}


def _write(folder, spec: dict, name: str = "sweep.yaml") -> str:
    path = os.path.join(folder, name)
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(spec, fh)
    return path


def _small(folder) -> str:
    """12 fast cases: EDC's F0 at 50/100/150 % x the 4 single-muscle cases of mbd_isometric."""
    return _write(folder, {"base": os.path.relpath(ISO, folder), "report": REPORT,
                           "axes": [{"path": EDC_F0, "relative": True, "values": [0.5, 1.0, 1.5]}]})


# --------------------------------------------------------------------------------------
# spec validation: one row per failure mode (key path, words of the message)

SPEC_ERRORS = [
    ({"axis": []}, "axis", "did you mean 'axes'"),
    ({"mode": "one_at_time"}, "mode", "did you mean 'one_at_a_time'"),
    ({"axes": [{"path": EDC_F0}]}, "axes[0]", "exactly one of values and range"),
    ({"axes": [{"path": EDC_F0, "range": {"start": 1.5, "stop": 0.5, "step": 0.1}}]}, "axes[0].range.stop",
     "must not be below start"),
    ({"axes": [{"path": "mbd.muscles.EDC.max_isometric_forse_N", "values": [1.0]}]}, "axes[0]",
     "did you mean 'max_isometric_force_N'"),
    ({"axes": [{"path": "study.duration_s", "values": [-1.0]}]}, "axes[0]", "greater than 0"),
    ({"axes": [{"path": "description", "relative": True, "values": [0.5]}]}, "axes[0].path", "not a number"),
    ({"configurations": {"bad": {"mbd.gravity_m_s2": 9.81}}}, "configurations.bad", "list of 3 numbers"),
]


@pytest.mark.parametrize("extra, path, words", SPEC_ERRORS)
def test_spec_errors_name_path_and_problem(tmp_path, extra, path, words):
    spec = {"base": os.path.relpath(ISO, tmp_path), **extra}
    with pytest.raises(ConfigError) as err:
        load_spec(_write(tmp_path, spec))
    assert any(p.path == path and words in str(p) for p in err.value.problems), str(err.value)
    assert all(p.source == "sweep.yaml" for p in err.value.problems)


def test_spec_needs_exactly_one_of_base_and_bases(tmp_path):
    with pytest.raises(ConfigError, match="exactly one of base and bases"):
        load_spec(_write(tmp_path, {}))
    with pytest.raises(ConfigError, match="file not found"):
        load_spec(_write(tmp_path, {"base": "no_such.yaml"}))


# --------------------------------------------------------------------------------------
# expansion

def test_one_at_a_time_counts_relative_factors_and_splits(tmp_path):
    spec = load_spec(_write(tmp_path, {
        "base": ISO, "configurations": {"a": {}, "b": {"mbd.gravity_m_s2": [0, 0, 0]}},
        "axes": [{"path": EDC_F0, "relative": True, "range": {"start": 0.5, "stop": 1.5, "step": 0.5}},
                 {"path": "study.duration_s", "values": [0.5, 0.3]}]}))
    cases = expand(spec)
    # 2 configurations x (nominal + 2 EDC levels + 1 duration level) x 4 split cases
    assert len(cases) == 2 * 4 * 4
    assert len({c.id for c in cases}) == len(cases)
    nominal_f0 = yaml.safe_load(open(os.path.join(CONFIGS, "finger.yaml")))["mbd"]["muscles"]["EDC"][
        "max_isometric_force_N"]
    low = [c for c in cases if c.labels.get("factor") == 0.5]
    assert low and all(c.overrides[EDC_F0] == pytest.approx(0.5 * nominal_f0) for c in low)
    assert {c.labels["split"] for c in cases} == {"EDC", "EI", "FPI", "LUM"}
    assert all(len(c.overrides["study.cases"]) == 1 for c in cases)
    assert [c.id for c in expand(spec)] == [c.id for c in cases]  # ids name the computation


def test_factorial_counts_and_no_split(tmp_path):
    spec = load_spec(_write(tmp_path, {
        "base": ISO, "mode": "factorial", "split": False,
        "axes": [{"path": EDC_F0, "relative": True, "values": [0.5, 1.0, 1.5]},
                 {"path": "study.duration_s", "values": [0.5, 0.3]}]}))
    cases = expand(spec)
    assert len(cases) == 6 and all("study.cases" not in c.overrides for c in cases)


def test_shipped_modulus_sweep_strain_part(tmp_path):
    """The strain half of configs/sweep_modulus.yaml: 5 regions x 10 levels + nominal, 9 postures."""
    raw = yaml.safe_load(open(os.path.join(CONFIGS, "sweep_modulus.yaml")))
    raw["bases"] = {"strain": {**raw["bases"]["strain"],
                               "config": os.path.join(CONFIGS, raw["bases"]["strain"]["config"])}}
    cases = expand(load_spec(_write(tmp_path, raw)))
    assert len(cases) == (5 * 10 + 1) * 9
    # Table 2 lists postures 5 and 8 twice (as 6 and 9): those cases are solved once per level
    twins = repeats(cases)
    assert len(twins) == (5 * 10 + 1) * 2
    by_id = {c.id: c for c in cases}
    assert {(by_id[i].labels["split"], t.labels["split"]) for i, t in twins.items()} == {
        ("posture_6", "posture_5"), ("posture_9", "posture_8")}
    assert all(by_id[i].labels.get("factor") == t.labels.get("factor") and by_id[i].labels.get("axis")
               == t.labels.get("axis") for i, t in twins.items())


@pytest.mark.parametrize("name, n", [("sweep_modulus.yaml", (5 * 10 + 1) * (9 + 4)), ("sweep_adhesion.yaml", 16)])
def test_shipped_sweeps_expand(name, n):
    if not os.path.isfile(os.path.join(CONFIGS, "validate_fingertip.yaml")):
        pytest.skip("configs/validate_fingertip.yaml (the cosimulated fingertip study) is not present")
    assert len(expand(load_spec(os.path.join(CONFIGS, name)))) == n


def test_warm_start_plan_is_a_tree_per_posture_from_the_nominal_case():
    """Postures 5/6 and 8/9 (the same angles) share a family; the fingertip muscles share one posture."""
    cases = expand(load_spec(os.path.join(CONFIGS, "sweep_modulus.yaml")))
    chains = plan(cases, warm_start=True)
    assert sorted(c.id for chain, _ in chains for c in chain) == sorted(c.id for c in cases)
    roots = [i for i, (_, parent) in enumerate(chains) if parent is None]
    # 7 distinct strain postures + the fingertip posture; each root holds only nominal cases
    assert len(roots) == 8
    assert all(not point_of(c.labels) for i in roots for c in chains[i][0])
    assert {len(chains[i][0]) for i in roots} == {1, 2, 4}
    branches = [chain for chain, parent in chains if parent is not None]
    assert len(branches) == 8 * 5 and all(parent in roots for _, parent in chains if parent is not None)
    strain = next(b for b in branches if b[0].base == "strain" and len(b) == 10)
    factors = [c.labels["factor"] for c in strain]   # outward from nominal in log factor
    assert factors[:4] == [1.1, 0.9, 1.2, 0.8] and sorted(factors) == [0.5, 0.6, 0.7, 0.8, 0.9, 1.1, 1.2, 1.3, 1.4, 1.5]
    assert [abs(math.log(f)) for f in factors] == sorted(abs(math.log(f)) for f in factors)
    tip = next(b for b in branches if b[0].base == "fingertip")
    assert [c.labels["split"] for c in tip[:4]] == ["EDC", "EI", "FPI", "LUM"]
    assert len({c.labels["factor"] for c in tip[:4]}) == 1
    assert plan(cases, warm_start=False) == [([c], None) for c in cases]


def test_warm_start_plan_orders_absolute_levels_outward_from_the_base_value(tmp_path):
    spec = load_spec(_write(tmp_path, {"base": ISO, "axes": [{"path": "study.duration_s", "values": [0.05, 0.15, 0.5]}]}))
    nominal = yaml.safe_load(open(ISO))["study"]["duration_s"]
    chains = plan(expand(spec), warm_start=True)
    branch = next(chain for chain, parent in chains if parent is not None)
    values = [c.labels["value"] for c in branch if c.labels["split"] == "EDC"]
    assert all(c.labels["nominal"] == nominal for c in branch)
    assert values == sorted(values, key=lambda v: abs(math.log(v / nominal)))


def test_resume_reruns_a_finished_case_whose_stored_solutions_are_lost(tmp_path):
    spec = _write(tmp_path, {"base": ISO, "report": REPORT, "warm_start": True,
                             "axes": [{"path": EDC_F0, "relative": True, "values": [0.5, 1.5]}]})
    first = run_sweep(spec, str(tmp_path / "out"), workers=1, plots=False)
    lost = first["cases"][5]["id"]
    os.unlink(tmp_path / "out" / "cases" / f"{lost}.warm.npz")
    again = run_sweep(spec, str(tmp_path / "out"), workers=1, plots=False, resume=True)
    assert again["n_run"] == 1 and again["n_resumed"] == 11
    assert _results(again) == _results(first)


def test_warm_start_distance_is_in_log_factors():
    assert distance({"a": 1.1}, {}) == pytest.approx(math.log(1.1))
    assert distance({"a": 0.5}, {"a": 2.0}) == pytest.approx(math.log(4.0))
    assert distance({"a": 1.1}, {"b": 1.1}) == pytest.approx(2 * math.log(1.1))
    assert distance({"c": "x"}, {"c": "y"}) == 1.0 and distance({"c": "x"}, {"c": "x"}) == 0.0


# --------------------------------------------------------------------------------------
# store and failure records

def test_store_write_is_atomic_and_resume_skips_only_ok(tmp_path, monkeypatch):
    store = CaseStore(str(tmp_path / "cases"))
    store.put({"id": "a", "status": "ok"})
    store.put({"id": "b", "status": "failed", "reason": "x"})

    def crash(src, dst):
        raise OSError("killed while renaming")
    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError):
        store.put({"id": "c", "status": "ok"})
    monkeypatch.undo()
    assert sorted(os.listdir(store.folder)) == ["a.json", "b.json"]  # no partial record, no temp file
    (tmp_path / "cases" / ".tmp-stale.json").write_text("{")           # as a SIGKILL mid-write leaves
    store = CaseStore(str(tmp_path / "cases"))
    assert store.ids() == {"a", "b"} and store.finished() == {"a"}
    assert not any(f.startswith(".tmp-") for f in os.listdir(store.folder))


def test_failed_case_keeps_its_reason_and_is_listed(tmp_path):
    from cosim.sweep.cases import Case
    bad = run_case(Case("x1", "iso", ISO, "h", {"study.cases[0].posture_deg.pip": 500}, {"base": "iso"}))
    assert bad["status"] == "failed" and "posture outside the joint limits" in bad["reason"]
    spec = load_spec(_small(tmp_path))
    summary = write_reports(spec, expand(spec)[:1], [bad], str(tmp_path), plots=False)
    assert summary["n_failed"] == 1 and summary["failed"][0]["id"] == "x1"
    assert "posture outside" in summary["failed"][0]["reason"]


def test_progress_shows_count_rate_eta_on_a_tty_only():
    import io
    from cosim.sweep.progress import Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True
    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        bar = Progress(4, stream, skipped=1)
        bar.update(1)
        bar.update(2, n_failed=1)
    assert "[2/4]" in tty.getvalue() and "cases/s" in tty.getvalue() and "ETA" in tty.getvalue()
    assert "1 failed" in tty.getvalue() and tty.getvalue().endswith("\n")
    assert pipe.getvalue() == ""


def test_unknown_executor_suggests_the_closest():
    from cosim.sweep.executors import executor_for
    with pytest.raises(ConfigError, match="did you mean 'dask'") as err:
        executor_for("dusk")
    assert err.value.allowed == "local | dask"


# --------------------------------------------------------------------------------------
# whole sweeps: uninterrupted, killed and resumed, under Dask

def _results(summary: dict) -> dict:
    return {c["id"]: c["results"] for c in summary["cases"]}


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep_ref")
    spec = _small(str(folder))
    summary = run_sweep(spec, str(folder / "out"), workers=2, plots=False)
    return spec, summary


def test_uninterrupted_run_writes_the_summary(reference_run):
    _, summary = reference_run
    assert {"config_hash", "versions", "n_cases", "n_failed", "failed", "cases"} <= set(summary)
    assert summary["n_cases"] == 12 and summary["n_failed"] == 0
    assert all(set(c) >= {"overrides", "results"} for c in summary["cases"])
    edc = summary["findings"]["fingertip_forces"]["EDC"]
    assert edc["largest_magnitude_change"] == pytest.approx(0.5 * edc["nominal_magnitude"], rel=1e-6)


def _cli_env() -> dict:
    return {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_sigkill_then_resume_gives_every_case_once_with_identical_values(reference_run, tmp_path):
    spec, reference = reference_run
    out = tmp_path / "out"
    summary = _kill_and_resume(spec, out, 12)
    assert sorted(os.listdir(out / "cases")) == sorted(f"{c['id']}.json" for c in summary["cases"])
    assert _results(summary) == _results(reference)


def _kill_and_resume(spec: str, out, n_cases: int) -> dict:
    """Run the sweep CLI, SIGKILL it (with its pool workers) once 3 records exist, resume it;
    check every case is there once and the counts add up; return the summary."""
    cmd = [sys.executable, "-m", "cosim.cli", "sweep", spec, "-o", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, env=_cli_env(), cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if out.joinpath("cases").is_dir() and len(list(out.joinpath("cases").glob("*.json"))) >= 3:
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the sweep finished before it could be killed"
    n_before = len(list(out.joinpath("cases").glob("*.json")))
    assert 3 <= n_before < n_cases
    again = subprocess.run(cmd + ["--resume"], env=_cli_env(), cwd=ROOT, capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stderr
    summary = json.loads(out.joinpath("summary.json").read_text())
    assert summary["n_resumed"] == n_before and summary["n_run"] == n_cases - n_before
    ids = [c["id"] for c in summary["cases"]]
    assert len(ids) == len(set(ids)) == n_cases
    return summary


def test_warm_started_fe_sweep_killed_and_resumed_gives_the_uninterrupted_values(tmp_path):
    """A resumed chain continues from the stored solutions of its finished cases, so even the
    warm-started FE results are exactly those of an uninterrupted run."""
    strain = os.path.join(CONFIGS, "validate_strain.yaml")
    spec = _write(tmp_path, {
        "bases": {"s": {"config": strain, "overrides": {
            "study.write_fields": False, "fem.mesh.size_mm": 3,
            "study.postures": [{"name": "p3", "posture_deg": {"mcp": 0, "pip": 45, "dip": 30}}]}}},
        "axes": [{"path": "fem.regions.lateral_bands.modulus_MPa", "relative": True,
                  "values": [0.6, 0.7, 0.8, 0.9, 1.1, 1.2, 1.3, 1.4]}],
        "warm_start": True})
    reference = run_sweep(spec, str(tmp_path / "ref"), workers=1, plots=False)
    assert reference["n_failed"] == 0 and reference["warm_start"]["s"]["warm_cases"] == 8
    # the TS : CS slip force ratio is mapped like the strains: its range over the levels; softer lateral
    # bands pass less of the load to the terminal slip
    by_factor = {c["labels"].get("factor", 1.0): c["results"]["p3"]["slip_force_ratio"] for c in reference["cases"]}
    ratios = [by_factor[f] for f in sorted(by_factor)]
    assert ratios[0] < by_factor[1.0] < ratios[-1]
    found = reference["findings"]["slip_force_ratio_ranges"]["p3"]
    assert (found["min"], found["nominal"], found["max"]) == (min(ratios), by_factor[1.0], max(ratios))
    with open(tmp_path / "ref" / "strain_ranges.csv") as fh:
        row = next(csv.DictReader(fh))
    assert float(row["ratio_max"]) == pytest.approx(max(ratios), rel=1e-9)
    summary = _kill_and_resume(spec, tmp_path / "out", 9)
    assert _results(summary) == _results(reference)
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return
    on_dask = run_sweep(spec, str(tmp_path / "dask"), executor="dask", workers=2, plots=False)
    assert _results(on_dask) == _results(reference)   # same chains, same carriers, any executor


def test_only_a_posture_repeated_under_another_name_is_a_repeat(tmp_path):
    """Not a case listed twice (one id: solved as before), nor postures matched to measured data by name."""
    strain = os.path.join(CONFIGS, "validate_strain.yaml")
    angles = {"mcp": 0, "pip": 30, "dip": 20}
    postures = [{"name": "a", "posture_deg": angles}, {"name": "b", "posture_deg": angles},
                {"name": "c", "posture_deg": {**angles, "mcp": 30}}]
    raw = {"bases": {"s": {"config": strain, "overrides": {"study.postures": postures}}},
           "configurations": {"A": {}, "B": {}},
           "axes": [{"path": "fem.regions.lateral_bands.modulus_MPa", "relative": True, "values": [1.2, 1.2]}]}
    cases = expand(load_spec(_write(tmp_path, raw)))
    twins = repeats(cases)
    by_id = {c.id: c for c in cases}
    assert twins and all(t.id != i for i, t in twins.items())
    assert {(by_id[i].labels["split"], t.labels["split"]) for i, t in twins.items()} == {("b", "a")}
    assert {t.id for t in twins.values()}.isdisjoint(twins)       # every twin is itself solved
    (tmp_path / "measured.csv").write_text("posture,slip,mean_percent,sd_percent\n")   # (read by the study)
    raw["bases"]["s"]["overrides"]["study.measured_file"] = str(tmp_path / "measured.csv")
    assert repeats(expand(load_spec(_write(tmp_path, raw, "measured.yaml")))) == {}


@pytest.mark.parametrize("warm", [True, False])
def test_a_posture_repeated_under_another_name_is_solved_once_per_level_and_resumed(tmp_path, warm):
    """Its record is its twin's under its own name, with ``same_as``; a resume writes a lost one again."""
    strain = os.path.join(CONFIGS, "validate_strain.yaml")
    angles = {"mcp": 0, "pip": 30, "dip": 20}
    spec = _write(tmp_path, {
        "bases": {"s": {"config": strain, "overrides": {
            "study.write_fields": False, "fem.mesh.size_mm": 3,
            "study.postures": [{"name": "a", "posture_deg": angles}, {"name": "b", "posture_deg": angles}]}}},
        "axes": [{"path": "fem.regions.lateral_bands.modulus_MPa", "relative": True, "values": [1.2]}],
        "warm_start": warm})
    out = tmp_path / "out"
    summary = run_sweep(spec, str(out), workers=1, plots=False)
    assert summary["n_failed"] == 0 and summary["n_run"] == 2 and summary["n_repeated"] == 2
    by_split = {(c["labels"].get("factor"), c["labels"]["split"]): c for c in summary["cases"]}
    for factor in (1.0, 1.2):
        a, b = by_split[factor, "a"], by_split[factor, "b"]
        assert b["same_as"] == a["id"] and b["newton_iterations"] == 0 and a["newton_iterations"] > 0
        assert b["labels"]["split"] == "b" and b["overrides"]["study.postures"][0]["name"] == "b"
        rec = b["results"]["b"]
        assert (rec["name"], rec["same_as"], rec["newton_iterations"]) == ("b", "a", 0)
        drop = ("name", "same_as", "newton_iterations", "warm_start")
        assert {k: v for k, v in rec.items() if k not in drop} == {
            k: v for k, v in a["results"]["a"].items() if k not in drop}
    # the repeated case is in the tables like any other, and not in the warm-start statistics
    if warm:
        assert summary["warm_start"]["s"]["warm_cases"] == 1
    with open(out / "cases.csv") as fh:
        assert sum(1 for _ in csv.DictReader(fh)) == 4
    lost = by_split[1.2, "b"]["id"]
    os.unlink(out / "cases" / f"{lost}.json")
    again = run_sweep(spec, str(out), workers=1, plots=False, resume=True)
    assert (again["n_run"], again["n_resumed"], again["n_repeated"]) == (0, 2, 2)
    assert _results(again) == _results(summary)


def test_dask_local_cluster_matches_the_local_pool(reference_run, tmp_path):
    pytest.importorskip("dask.distributed")
    spec, reference = reference_run
    summary = run_sweep(spec, str(tmp_path / "out"), executor="dask", workers=2, plots=False)
    assert summary["n_failed"] == 0
    assert _results(summary) == _results(reference)


def test_rerun_without_resume_refuses_to_mix_records(reference_run, tmp_path):
    spec, _ = reference_run
    store = CaseStore(str(tmp_path / "out" / "cases"))
    store.put({"id": expand(load_spec(spec))[0].id, "status": "ok"})
    with pytest.raises(ConfigError, match="--resume"):
        run_sweep(spec, str(tmp_path / "out"))


@pytest.mark.slow
def test_warm_start_saves_newton_iterations_and_keeps_the_strains(tmp_path):
    strain = os.path.join(CONFIGS, "validate_strain.yaml")
    posture = yaml.safe_load(open(strain))["study"]["postures"][4]
    spec = {"bases": {"s": {"config": strain, "overrides": {"study.write_fields": False, "study.postures": [posture]}}},
            "axes": [{"path": "fem.regions.lateral_bands.modulus_MPa", "relative": True, "values": [1.2, 1.3]}]}
    cold = run_sweep(_write(tmp_path, spec, "cold.yaml"), str(tmp_path / "cold"), workers=1, plots=False)
    warm = run_sweep(_write(tmp_path, {**spec, "warm_start": True}, "warm.yaml"), str(tmp_path / "warm"),
                     workers=1, plots=False)
    last = [{c["labels"].get("factor"): c for c in s["cases"]}[1.3] for s in (cold, warm)]
    assert last[1]["newton_iterations"] < 0.8 * last[0]["newton_iterations"]
    a, b = (c["results"]["posture_5"]["strain_percent"] for c in last)
    assert a == pytest.approx(b, abs=1e-6)


def test_dask_existing_scheduler_address(reference_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    spec, reference = reference_run
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        summary = run_sweep(spec, str(tmp_path / "out"), executor="dask", scheduler=cluster.scheduler_address,
                            plots=False)
    assert _results(summary) == _results(reference)


def test_a_warm_start_across_postures_offers_the_nearest_solved_posture_within_its_reach():
    """``across_postures``: a posture solved for the first time gets the nearest posture solved
    before (largest joint-angle difference), none beyond the reach, and with ``same_joints`` only
    postures at equal angles of those joints."""
    import numpy as np
    from cosim.sweep.warm import WarmStart, _Entry, _posture_key
    from fem.solve import WarmGuess

    def solved(ws, posture, tag):
        guess = WarmGuess(np.full((2, 3), tag))
        ws._add(("mesh", _posture_key(posture)), _Entry({}, frozenset(), guess, None))

    r = np.radians
    ws = WarmStart(across_postures=r(10))
    solved(ws, {"mcp": r(30), "pip": r(45), "dip": 0.0}, 1.0)
    solved(ws, {"mcp": r(20), "pip": r(40), "dip": 0.0}, 2.0)
    near = ws._nearest_posture("mesh", {"mcp": r(24), "pip": r(41), "dip": 0.0})
    assert ws._entries[near][0].guess.unloaded[0, 0] == 2.0
    assert ws._nearest_posture("mesh", {"mcp": r(45), "pip": r(45), "dip": 0.0}) is None
    assert ws._nearest_posture("other mesh", {"mcp": r(24), "pip": r(41), "dip": 0.0}) is None
    held = WarmStart(across_postures=r(10), same_joints=("mcp",))
    solved(held, {"mcp": r(30), "pip": r(45), "dip": 0.0}, 1.0)
    assert held._nearest_posture("mesh", {"mcp": r(25), "pip": r(45), "dip": 0.0}) is None
    near = held._nearest_posture("mesh", {"mcp": r(30), "pip": r(40), "dip": 0.0})
    assert held._entries[near][0].guess.unloaded[0, 0] == 1.0


def test_a_warm_start_across_postures_extrapolates_along_the_path_of_the_movement(monkeypatch):
    """A new posture on the line through the last two solved ones gets their unloaded deviations
    extrapolated (exact for a state linear in the angles), the loaded state moved with them (its
    load increment kept); a posture off that line gets the nearest posture's states unchanged."""
    import numpy as np
    import cosim.sweep.warm as warm
    from fem.solve import WarmGuess

    monkeypatch.setattr(warm, "_fingerprint", lambda model: "mesh")
    r = np.radians

    def state(p):
        return np.full((2, 3), 3.0 * p["mcp"] - 2.0 * p["pip"])

    ws = warm.WarmStart(across_postures=r(10))
    path = [{"mcp": r(30), "pip": r(45)}, {"mcp": r(28), "pip": r(42)}]
    for p in path:
        ws._add(("mesh", warm._posture_key(p)),
                warm._Entry({}, frozenset({"EDC"}), WarmGuess(state(p), state(p) + 5.0), None))
    ahead = {"mcp": r(26.5), "pip": r(39.75)}              # on the line, 0.75 of the last step on
    g = ws.guess(None, ahead, {"EDC": 1.0})
    assert g.unloaded == pytest.approx(state(ahead), abs=1e-12)
    assert g.loaded - g.unloaded == pytest.approx(np.full((2, 3), 5.0), abs=1e-12)
    aside = {"mcp": r(30), "pip": r(39)}                   # nearest is the second, but off the line
    g = ws.guess(None, aside, {"EDC": 1.0})
    assert np.array_equal(g.unloaded, state(path[1])) and np.array_equal(g.loaded, state(path[1]) + 5.0)
    short = warm.WarmStart(across_postures=r(3))           # the first posture is 5.25 deg from the target
    short._entries = ws._entries
    assert np.array_equal(short.guess(None, ahead, {"EDC": 1.0}).unloaded, state(path[1]))


def test_a_warm_start_extrapolates_along_its_chain_and_falls_back_to_the_nearest_solution(monkeypatch):
    """A state linear in the log factor is predicted exactly from the two levels before the target
    on its line; with no level behind the nearest on a line through the target (or one too far
    behind) the nearest solution comes unchanged; the loaded state is extrapolated like the unloaded."""
    import numpy as np
    import cosim.sweep.warm as warm
    from fem.solve import WarmGuess

    def state(point):
        x = math.log(point.get("a", 1.0)) + 3 * math.log(point.get("b", 1.0))
        return np.full((2, 3), 1.0 + 2.0 * x)

    monkeypatch.setattr(warm, "_fingerprint", lambda model: "mesh")
    ws = warm.WarmStart()
    key = ("mesh", warm._posture_key({"pip": 0.5}))
    for point in ({}, {"a": 0.9}, {"b": 0.9}):
        ws._add(key, warm._Entry(point, frozenset({"EDC"}), WarmGuess(state(point), 2 * state(point)), None))

    def guess(point):
        ws.at(point)
        return ws.guess(None, {"pip": 0.5}, {"EDC": 1.0})

    g = guess({"a": 0.8})                        # 1 and 0.9 on a's line
    assert g.unloaded == pytest.approx(state({"a": 0.8}), abs=1e-12)
    assert g.loaded == pytest.approx(2 * state({"a": 0.8}), abs=1e-12)
    assert guess({"a": 1.1}).unloaded == pytest.approx(state({"a": 1.1}), abs=1e-12)   # 0.9 behind 1
    assert guess({"b": 0.8}).unloaded == pytest.approx(state({"b": 0.8}), abs=1e-12)   # b's line
    g = guess({"a": 0.9, "b": 0.9})              # no level behind on a line through the target
    assert any(np.array_equal(g.unloaded, state(p)) for p in ({"a": 0.9}, {"b": 0.9}))
    assert np.array_equal(guess({"a": 0.5}).unloaded, state({"a": 0.9}))   # 1 is too near to reach 0.5


def test_workers_start_with_one_blas_thread_and_malloc_keeping_freed_memory(monkeypatch):
    """The pool's children inherit the settings through the environment (a user's own value
    wins, and the parent's environment is restored); in this process each mallopt parameter is
    set on its own, an mmap threshold refused at 1 GiB (glibc before 2.35) at 32 MiB."""
    import os
    from cosim.pool import _ALLOCATOR, keep_freed_memory, single_threaded_children

    monkeypatch.setenv("MALLOC_TOP_PAD_", "4096")
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with single_threaded_children():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
        assert os.environ["MALLOC_TRIM_THRESHOLD_"] == str(dict((e, v) for e, _, v in _ALLOCATOR)["MALLOC_TRIM_THRESHOLD_"])
        assert os.environ["MALLOC_TOP_PAD_"] == "4096"
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ and os.environ["MALLOC_TOP_PAD_"] == "4096"

    calls = []

    def old_glibc(param, value):             # refuses an mmap threshold above 32 MiB
        calls.append((param, value))
        return 0 if param == -3 and value > 1 << 25 else 1

    assert keep_freed_memory(old_glibc)
    assert calls == [(-3, 1 << 30), (-3, 1 << 25), (-1, 1 << 30), (-2, 1 << 28)]
    assert not keep_freed_memory(lambda param, value: 0 if param == -1 else 1)   # one refused: said so
