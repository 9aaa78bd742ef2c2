"""Running one case in a worker process (with the warm-start carrier of its chain).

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

from ..config import config_hash, load_config
from ..runner import study_type
from ..studies import runner_for
from .cases import Case, point_of
from .warm import WarmStart

__all__ = ["run_case", "run_step"]

log = logging.getLogger(__name__)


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
        run = runner_for(study_type(cfg))
        accepts = inspect.signature(run).parameters
        extra = {"plots": False} if "plots" in accepts else {}  # the scratch folder is discarded
        if warm is not None and "warm_start" in accepts:
            warm.at(point_of(case.labels), case.id)
            used = warm.used
            extra["warm_start"] = warm
        with tempfile.TemporaryDirectory(prefix="cosim-case-") as scratch:
            summary = run(cfg, scratch, None, **extra)
        if "warm_start" in extra:
            record["warm_start"] = warm.used > used
        record["results"] = {c.get("name", str(i)): c for i, c in enumerate(summary.get("cases", []))}
        record["status"], record["reason"] = _status(summary)
        # per case: an FE study's own count, or a cosimulation's FE totals
        its = [c.get("newton_iterations", c.get("fe", {}).get("newton_iterations")) for c in summary.get("cases", [])]
        its = [i for i in its if i is not None]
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


def run_step(case: Case, warm: WarmStart | None) -> tuple[dict, WarmStart | None]:
    """One case of a chain: its record, and the carrier (with this case's solutions) for the next."""
    return run_case(case, warm), warm
