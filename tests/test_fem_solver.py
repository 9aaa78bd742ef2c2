"""The FE solve's progress log, its fail-fast rules and the feasibility checks made before meshing.

Three runs that used to give no reason for their failure: all five regions at
``modulus_MPa: 1.0e-6``, all springs disabled, and a mesh of ``size_mm: 1e-3``. Each is refused
by :func:`fem.feasibility.problems` before meshing (and so by ``cosim.load_config``), and the
first two also end, when solved anyway, with ``converged=False`` and the reason (a stalled
residual, step cuts used up, a step below the floor) after a few Newton iterations on a coarse
mesh. The configs of those cases are built from a valid one with ``dataclasses.replace``, since
loading them is refused.
"""
from __future__ import annotations

import dataclasses
import logging
import os

import numpy as np
import pytest
import scipy.sparse as sp

import cosim
from cosim.core.errors import ConfigError
from cosim.core.schema import FrozenMap
from fem.config import REGIONS, SPRING_GROUPS
from fem.feasibility import MEMORY_LIMIT, memory_estimate, node_estimate, problems
from fem.newton import minimize

CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")
VALIDATE = os.path.join(CONFIGS, "validate_strain.yaml")
MILD = {"mcp": 0.0, "pip": np.radians(20.0), "dip": np.radians(10.0)}


def _config(*overrides):
    return cosim.load_config(VALIDATE, overrides=list(overrides))


def _no_springs(fem):
    """``fem`` with every spring group disabled."""
    return dataclasses.replace(fem, springs=FrozenMap(
        {g: dataclasses.replace(s, enabled=False) for g, s in fem.springs.items()}))


def _gliding_only(fem):
    return dataclasses.replace(fem, springs=FrozenMap(
        {g: dataclasses.replace(s, enabled=s.enabled and s.anchor in ("glide", "track"))
         for g, s in fem.springs.items()}))


def _soft(fem):
    return dataclasses.replace(fem, regions=FrozenMap(
        {r: dataclasses.replace(c, modulus=1.0) for r, c in fem.regions.items()}))   # 1e-6 MPa


def _fine(fem, size=1e-6):
    return dataclasses.replace(fem, mesh=dataclasses.replace(fem.mesh, size=size))


def _model(change=None, *overrides):
    from fem.model import build_fe_model
    cfg = _config("fem.mesh.size_mm=3.0", *overrides)
    return build_fe_model(cfg.anatomy, change(cfg.fem) if change else cfg.fem)


# ---------------------------------------------------------------------------
# fem.feasibility: refused before meshing
# ---------------------------------------------------------------------------

def test_shipped_apparatus_has_no_feasibility_problem():
    cfg = _config()
    assert problems(cfg.anatomy, cfg.fem) == []


def test_node_estimate_matches_the_mesher_at_the_shipped_sizes():
    from meshes.apparatus import build_apparatus_mesh
    for size in (1.5, 1.0):
        cfg = _config(f"fem.mesh.size_mm={size}")
        actual = len(build_apparatus_mesh(cfg.anatomy, cfg.fem).points)
        assert abs(node_estimate(cfg.anatomy, cfg.fem) / actual - 1) < 0.1, (size, actual)


def test_mesh_too_fine_for_the_memory_is_refused_before_meshing():
    cfg = _config()
    (key, value, problem, allowed), = problems(cfg.anatomy, _fine(cfg.fem))
    assert key == "fem.mesh.size_mm" and value == pytest.approx(1e-3)
    assert "GiB" in problem and "limit" in problem
    assert allowed.startswith(">= ")
    smallest = float(allowed.split()[1])
    ok = _config(f"fem.mesh.size_mm={smallest}")
    assert problems(ok.anatomy, ok.fem) == []   # the size it proposes is accepted
    assert memory_estimate(node_estimate(ok.anatomy, ok.fem)) <= MEMORY_LIMIT
    # and a limit of its own is honoured
    assert problems(ok.anatomy, ok.fem, memory_limit=1e6)[0][0] == "fem.mesh.size_mm"


def test_spring_free_apparatus_is_refused_for_its_rigid_body_modes():
    cfg = _config()
    (key, value, problem, allowed), = problems(cfg.anatomy, _no_springs(cfg.fem))
    assert key == "fem.springs" and value == "none enabled"
    assert "rigid-body modes" in problem and "node or surface" in allowed
    # gliding anchors only: the sheet still slides along the bones
    gliding = _gliding_only(cfg.fem)
    enabled = {g: s.anchor for g, s in gliding.springs.items() if s.enabled}
    assert enabled and set(enabled.values()) <= {"glide", "track"}
    assert [p[0] for p in problems(cfg.anatomy, gliding)] == ["fem.springs"]


def test_moduli_of_a_micro_pascal_are_refused():
    cfg = _config()
    found = problems(cfg.anatomy, _soft(cfg.fem))
    assert [p[0] for p in found] == [f"fem.regions.{r}.modulus_MPa" for r in REGIONS]
    assert all(p[1] == pytest.approx(1e-6) and "contact penalty" in p[2] for p in found)


@pytest.mark.parametrize("overrides, key", [
    (["fem.mesh.size_mm=1e-3"], "fem.mesh.size_mm"),
    ([f"fem.springs.{g}.enabled=false" for g in SPRING_GROUPS], "fem.springs"),
    ([f"fem.regions.{r}.modulus_MPa=1e-6" for r in REGIONS], "fem.regions.central_band.modulus_MPa"),
])
def test_config_load_refuses_the_three_silent_runs(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        _config(*overrides)


# ---------------------------------------------------------------------------
# fem.newton: a stalled residual ends the solve
# ---------------------------------------------------------------------------

def test_minimize_stops_when_the_residual_stalls():
    # energy x^2 / 2 with a tangent a million times too stiff: every step is 1e-6 of Newton's
    def crawling(x):
        return 0.5 * float(x @ x), x.copy(), sp.identity(x.size, format="csr") * 1e6

    rep = minimize(crawling, np.ones(3), atol=1e-10, max_iter=100, stall_iterations=10)
    assert not rep.converged and rep.stalled
    assert rep.iterations == 10
    assert "stalled" in rep.message and "10 iterations" in rep.message
    # without the rule it runs to max_iter
    rep = minimize(crawling, np.ones(3), atol=1e-10, max_iter=30)
    assert not rep.stalled and rep.iterations == 30 and "max iterations" in rep.message


def test_pure_newton_steps_are_evaluated_whole_and_a_rejected_one_is_searched_on_the_energy():
    """After a full unshifted step the next full step's trial is the evaluation with residual and
    tangent, so the energy alone is not asked for; a trial that fails the Armijo test falls back
    to the energy-only line search; the iterates are those of the search without the cheap energy."""
    calls = {"full": 0, "energy": 0}

    def energy(x):                       # sum sqrt(1 + x^2): Newton's step from 1.5 overshoots to -3.4
        return float(np.sum(np.sqrt(1.0 + x * x)))

    def full(x):
        calls["full"] += 1
        return energy(x), x / np.sqrt(1.0 + x * x), sp.diags((1.0 + x * x) ** -1.5).tocsr()

    def cheap(x):
        calls["energy"] += 1
        return energy(x)

    rep = minimize(full, np.array([1.5, 0.5]), atol=1e-12, energy=cheap)
    assert rep.converged and np.abs(rep.x).max() < 1e-12
    assert 1 <= calls["energy"] < rep.iterations         # the overshoot was searched on the energy
    assert calls["full"] == rep.iterations + 2           # the start, each iterate, the rejected trial
    ref = minimize(full, np.array([1.5, 0.5]), atol=1e-12)
    assert np.array_equal(ref.x, rep.x) and ref.residual_norms == rep.residual_norms


# ---------------------------------------------------------------------------
# fem.solve: progress log and fail fast on the reported cases (coarse mesh)
# ---------------------------------------------------------------------------

def test_solve_logs_progress_per_step(caplog):
    from fem.solve import solve_posture
    model = _model()
    with caplog.at_level(logging.INFO, logger="fem.solve"):
        sol = solve_posture(model, MILD, {"EDC": 5.0})
    assert sol.converged, sol.message
    lines = [r.getMessage() for r in caplog.records if r.name == "fem.solve"]
    assert any(line.startswith("posture step to 100.0 %") and "deg" in line for line in lines)
    assert any(line.startswith("force step to 100.0 %") and "converged in" in line for line in lines)
    assert any("EDC 5 N" in line for line in lines)


def test_spring_free_apparatus_fails_fast_with_the_reason():
    from fem.solve import solve_posture
    model = _model(_no_springs, "fem.solver.max_cuts=1", "fem.solver.stall_iterations=8")
    sol = solve_posture(model, {}, {"EDC": 5.0})
    assert not sol.converged
    assert sol.message.startswith("force ramp failed")
    assert "stalled" in sol.message and "1 step cuts used" in sol.message
    assert sol.newton_iterations <= 2 * 8


def test_micro_pascal_moduli_fail_fast_with_the_reason():
    from fem.solve import solve_posture
    model = _model(_soft, "fem.solver.rotation_steps=1", "fem.solver.max_cuts=1",
                   "fem.solver.stall_iterations=8", "fem.solver.max_iterations=30")
    sol = solve_posture(model, MILD, {"EDC": 5.0})
    assert not sol.converged
    assert sol.message.startswith("posture ramp failed")
    assert "stalled" in sol.message
    assert sol.newton_iterations <= 2 * 30


def test_a_step_below_the_floor_ends_the_ramp():
    from fem.solve import solve_posture
    model = _model(_no_springs, "fem.solver.min_step=0.6", "fem.solver.stall_iterations=8")
    sol = solve_posture(model, {}, {"EDC": 5.0})
    assert not sol.converged
    assert "below the floor solver.min_step" in sol.message


def test_retracted_steps_reach_the_same_equilibrium():
    """``solver.retract_steps`` changes the Newton path (steps moved back onto the bones), not the
    equilibrium: the slip strains agree with the plain steps' to solver tolerance."""
    from fem.outputs import slip_strains
    from fem.solve import solve_posture
    strains, iterations = {}, {}
    for retract in (False, True):
        model = _model(None, f"fem.solver.retract_steps={str(retract).lower()}",
                       "fem.solver.rotation_steps=2")
        sol = solve_posture(model, MILD, {"EDC": 5.0})
        assert sol.converged, sol.message
        strains[retract] = slip_strains(model, sol)
        iterations[retract] = sol.newton_iterations
    assert iterations[True] != iterations[False]   # the retraction did act on the path
    for key in ("CS", "TS"):
        assert strains[True][key] == pytest.approx(strains[False][key], abs=1e-9)


def test_models_of_one_mesh_share_the_tangent_pattern_and_its_ordering(monkeypatch):
    """A sweep builds one model per case: the sparsity pattern and SuperLU's fill-reducing ordering
    depend on the mesh alone, so the second model of the mesh neither assembles the pattern nor
    orders it again, and its solution is the one it gets without the caches, bit for bit (with
    SuperLU chosen: the LDL^T analyses the pattern anew in each posture solve)."""
    import fem.linear
    import fem.model
    from fem.solve import solve_posture
    lu = "fem.solver.linear_solver=superlu"
    first = _model(None, "fem.mesh.size_mm=3.1", lu)     # a mesh no other test builds: nothing cached yet
    solve_posture(first, MILD, {"EDC": 5.0})
    calls = {"order": 0, "pattern": 0}
    factorise, assemble = fem.linear.factorise, fem.model.assemble_svk
    monkeypatch.setattr(fem.linear, "factorise", lambda A: calls.__setitem__("order", calls["order"] + 1) or factorise(A))
    monkeypatch.setattr(fem.model, "assemble_svk",
                        lambda *a, **k: calls.__setitem__("pattern", calls["pattern"] + 1) or assemble(*a, **k))
    stiffer = _model(None, "fem.mesh.size_mm=3.1", "fem.regions.lateral_bands.modulus_MPa=120", lu)
    shared = solve_posture(stiffer, MILD, {"EDC": 5.0})
    assert calls == {"order": 0, "pattern": 0}
    fem.linear._ORDERINGS.clear()
    fem.model._PATTERNS.clear()
    own = solve_posture(stiffer, MILD, {"EDC": 5.0})
    assert calls["order"] == 1 and calls["pattern"] == 1
    assert shared.converged and own.converged
    assert np.array_equal(shared.u_loaded, own.u_loaded)


def test_the_ldl_solve_is_the_superlu_solve(monkeypatch):
    """The default LDL^T factorisation (fem.solver.linear_solver: ldl) does the Newton solves, none
    handed to SuperLU, and reaches SuperLU's equilibrium in as many Newton iterations."""
    import fem.linear
    from fem.solve import solve_posture
    made = []
    monkeypatch.setattr(fem.linear, "SOLVERS", {name: (lambda cls=cls: made.append(cls()) or made[-1])
                                               for name, cls in fem.linear.SOLVERS.items()})
    ldl, lu = _model(), _model(None, "fem.solver.linear_solver=superlu")
    assert ldl.config.solver.linear_solver == "ldl"
    first = solve_posture(ldl, MILD, {"EDC": 5.0})
    assert [type(s) for s in made] == [fem.linear.LDLSolver] and made[0].factorisations == first.newton_iterations
    assert first.linear_fallbacks == 0
    ref = solve_posture(lu, MILD, {"EDC": 5.0})
    assert type(made[-1]) is fem.linear.OrderedSolver
    assert first.converged and ref.converged
    assert first.newton_iterations == ref.newton_iterations
    scale = np.abs(ref.u_loaded).max()
    np.testing.assert_allclose(first.u_loaded, ref.u_loaded, rtol=0, atol=1e-7 * scale)
