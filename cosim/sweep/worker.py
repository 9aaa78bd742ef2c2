"""Running one task (a case, or a chain of warm-started cases) in a worker process.

A case's errors stay in its own record (AnyPyTools style): a failed or
unconverged case returns ``status`` and ``reason`` and the sweep goes on.
Study outputs go to a scratch folder that is discarded; the record keeps the
runner's per-case results, the Newton iterations and the tail of the log.
"""
from __future__ import annotations

import inspect
import io
import logging
import os
import tempfile
import time
import traceback

import numpy as np

from ..config import config_hash, load_config
from ..runner import study_type
from ..studies import runner_for
from .cases import Case

__all__ = ["run_task", "run_case", "WarmStart"]

log = logging.getLogger(__name__)


class WarmStart:
    """Carries the previous case's FE solution, per posture name, to the next case.

    ``solve_posture`` starts its posture ramp from ``u0``, a state at the rest
    posture. A neighbour's solution at the target posture is pulled back into
    the bone-following frames of that posture (its deviation from the rigid
    motion of the bones); the ramp's predictor pushes that deviation forward
    with the frames of each intermediate posture, so a step to the full
    posture starts exactly at the neighbour's equilibrium. That guess only
    pays if the ramp goes there in one step (with the default three steps the
    intermediate guesses are worse than the cold predictor's and the solve
    costs more), so a warm-started case takes its posture ramp in one step;
    the ramp still halves the step if Newton fails from the guess.
    """

    #: config overrides of a warm-started case (solver path only; the equilibrium is the same)
    overrides = (("fem.solver.rotation_steps", 1),)

    def __init__(self) -> None:
        self._deviation: dict[str, np.ndarray] = {}

    def covers(self, cfg) -> bool:
        """Whether every posture of this config has a neighbour's solution."""
        names = [p.name for p in getattr(cfg.study, "postures", ())]
        return bool(names) and all(n in self._deviation for n in names)

    def initial_guess(self, model, name: str, posture: dict) -> np.ndarray | None:
        d = self._deviation.get(name)
        if d is None or d.shape != model.mesh.points.shape:
            return None
        u0 = np.zeros(model.ndofs)
        u0[model.dofs] = d
        return u0

    def solved(self, model, name: str, sol) -> None:
        # fem.solve keeps these frame maps private; they are the predictor's own, reused unchanged
        from fem.solve import _pull, _skin
        if sol.converged:
            self._deviation[name] = _pull(model, sol.u_unloaded, _skin(model, sol.posture))


def _status(summary: dict) -> tuple[str, str]:
    bad = [c for c in summary.get("cases", []) if not c.get("converged", True) or not c.get("steady", True)]
    if not bad and summary.get("all_converged", True) and summary.get("all_steady", True):
        return "ok", ""
    reasons = [f"{c.get('name', '?')}: {c.get('message') or 'not steady'}" for c in bad]
    return "unconverged", "; ".join(reasons) or "study reported a failed case"


def run_case(case: Case, warm: WarmStart | None = None) -> dict:
    """Validate the case's config, run its study in a scratch folder, return the case record."""
    start = time.perf_counter()
    buffer = io.StringIO()
    handler = logging.StreamHandler(buffer)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    record = {"id": case.id, "base": case.base, "base_hash": case.base_hash, "labels": case.labels,
              "overrides": case.overrides, "status": "failed", "reason": "", "results": {},
              "warm_start": False}
    try:
        cfg = load_config(case.config, overrides=list(case.overrides.items()))
        record["config_hash"] = config_hash(cfg)
        if warm is not None and warm.covers(cfg):
            cfg = load_config(case.config, overrides=[*case.overrides.items(), *warm.overrides])
            record["warm_start"], record["warm_overrides"] = True, dict(warm.overrides)
        run = runner_for(study_type(cfg))
        extra = {"warm_start": warm} if warm is not None and "warm_start" in inspect.signature(run).parameters else {}
        with tempfile.TemporaryDirectory(prefix="cosim-case-") as scratch:
            summary = run(cfg, scratch, None, **extra)
        record["results"] = {c.get("name", str(i)): c for i, c in enumerate(summary.get("cases", []))}
        record["status"], record["reason"] = _status(summary)
        its = [c["newton_iterations"] for c in summary.get("cases", []) if "newton_iterations" in c]
        record["newton_iterations"] = int(sum(its)) if its else None
    except Exception as exc:  # noqa: BLE001 - whatever a case raises stays in its record; the sweep goes on
        record["reason"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
    finally:
        root.removeHandler(handler)
    if record["status"] != "ok":  # keep the log of failed cases only
        record["log_tail"] = buffer.getvalue().splitlines()[-40:]
    record["wall_time_s"] = time.perf_counter() - start
    record["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return record


def run_task(task: list[Case], warm_start: bool = False) -> list[dict]:
    """Run a chain of cases in order (one warm-start carrier for the chain)."""
    warm = WarmStart() if warm_start else None
    return [run_case(c, warm) for c in task]
