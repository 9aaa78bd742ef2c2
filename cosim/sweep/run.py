"""Running a sweep: expand, skip what the store has, execute the rest, report.

Records are stored as they arrive, in whatever order the executor finishes
them; the reports are built from the store in the expansion order, so the
output does not depend on the executor or on interruptions.
"""
from __future__ import annotations

import copy
import json
import logging
import os
import sys
import time
from typing import Callable, TextIO

from .. import outdir
from ..core.errors import ConfigError, ConfigProblem
from ..config import config_hash, load_config
from ..results import write_json
from .cases import Case, expand, plan, repeats
from .executors import executor_for
from .progress import Progress
from .report import write_reports
from .spec import load_spec
from .store import CaseStore

__all__ = ["run_sweep", "repeated_record"]

log = logging.getLogger(__name__)


def _holds_this_sweep(out_dir: str, ids: set[str]) -> bool:
    """Whether ``out_dir`` is a store of this sweep: its sweep.json or its records share case ids with it."""
    listed: set[str] = set()
    try:
        with open(os.path.join(out_dir, "sweep.json"), encoding="utf-8") as fh:
            listed = {c.get("id") for c in json.load(fh).get("cases", []) if isinstance(c, dict)}
    except (OSError, ValueError, AttributeError):
        pass
    cases = os.path.join(out_dir, "cases")
    stored = {f[:-5] for f in os.listdir(cases) if f.endswith(".json")} if os.path.isdir(cases) else set()
    return bool((listed | stored) & ids)


def repeated_record(record: dict, case: Case) -> dict:
    """The record of ``case``, which repeats the computation of the case of ``record`` under
    another posture name (:func:`cosim.sweep.cases.repeats`): a copy with this case's id,
    labels, overrides and config hash, its results under its own posture name, ``same_as``
    naming the twin (at both levels, as :mod:`cosim.studies.fe_strain` marks a repeated
    posture) and no Newton iterations or wall time of its own."""
    out = copy.deepcopy(record)
    twin, split = record.get("labels", {}).get("split"), case.labels.get("split")

    def rename(name: str) -> str:
        return split if split is not None and name == twin else name

    results = {}
    for name, rec in out.get("results", {}).items():
        if rename(name) != name:
            rec = {**{k: v for k, v in rec.items() if k != "warm_start"}, "name": split, "same_as": twin,
                   "newton_iterations": 0}
        results[rename(name)] = rec
    out.update(id=case.id, labels=case.labels, overrides=case.overrides, results=results, same_as=record["id"],
               config_hash=config_hash(load_config(case.config, overrides=list(case.overrides.items()))),
               newton_iterations=0, wall_time_s=0.0, warm_start=False,
               failed_cases=[rename(n) for n in out.get("failed_cases", [])],
               warnings=[rename(w[:len(twin)]) + w[len(twin):] if twin and w.startswith(twin + ":") else w
                         for w in out.get("warnings", [])])
    if out.get("status") != "ok":
        out["reason"] = f"same as {record['id']}: {out.get('reason', '')}"
    return out


def run_sweep(spec_path: str, out_dir: str, *, executor: str = "local", workers: int = 1,
              scheduler: str | None = None, resume: bool = False, overwrite: bool = False,
              stream: TextIO | None = None, plots: bool = True,
              on_ready: Callable[[str], None] | None = None) -> dict:
    """Run the sweep of ``spec_path`` into ``out_dir``; return the summary (also OUT/summary.json).

    ``out_dir`` follows the rule of :mod:`cosim.outdir`: new or empty, this sweep's own store
    with ``resume`` (its records are kept, its reports rewritten), or ``overwrite``.
    ``on_ready(out_dir)`` is called once the folder is claimed (the CLI opens its log there).

    Raises
    ------
    ConfigError
        The spec is invalid, ``workers`` < 1, ``resume`` and ``overwrite`` are both given, or
        ``out_dir`` cannot be used (:func:`cosim.outdir.claim`).
    """
    if workers < 1:
        raise ConfigError(ConfigProblem("--workers", workers, "must be at least 1", "integer >= 1"))
    if resume and overwrite:
        raise ConfigError(ConfigProblem("--overwrite", ConfigProblem.MISSING,  # type: ignore[attr-defined]
                                        "--resume keeps the records that --overwrite removes",
                                        "one of --resume and --overwrite"))
    run = executor_for(executor)
    spec = load_spec(spec_path)
    cases = expand(spec)
    ids = {c.id for c in cases}
    own = os.path.isdir(out_dir) and _holds_this_sweep(out_dir, ids)
    if resume and own:
        log.info("resuming: %s", outdir.describe(out_dir))
    outdir.claim(out_dir, overwrite=overwrite, resumable=lambda: resume and own, keep=("cases", "run.log"),
                 hint="--resume to continue it" if own else "")
    if on_ready is not None:
        on_ready(out_dir)
    with outdir.running(out_dir, "cosim sweep"):
        return _run(spec_path, spec, cases, out_dir, run, workers=workers, executor=executor,
                    scheduler=scheduler, resume=resume, stream=stream, plots=plots)


def _run(spec_path: str, spec, cases: list, out_dir: str, run, *, workers: int, executor: str,
         scheduler: str | None, resume: bool, stream: TextIO | None, plots: bool) -> dict:
    """The sweep itself, in a claimed folder."""
    store = CaseStore(os.path.join(out_dir, "cases"))
    twins = repeats(cases)   # solved once: their records are copied from the twin's
    repeated: dict[str, list[Case]] = {}
    for c in cases:
        if c.id in twins:
            repeated.setdefault(twins[c.id].id, []).append(c)
    solved = [c for c in cases if c.id not in twins]
    finished = store.finished() & {c.id for c in solved} if resume else set()
    stored: dict = {}   # case id -> its stored FE solutions (warm-started resume)
    if spec.warm_start and finished:  # a finished case whose solutions are lost runs again (its chain needs them)
        stored = {cid: w for cid in finished if (w := store.get_warm(cid)) is not None}
        if len(stored) < len(finished):
            log.warning("%d finished cases have no stored FE solutions (.warm.npz); they run again",
                        len(finished) - len(stored))
        finished = set(stored)
    todo = [c for c in solved if c.id not in finished]
    write_json(os.path.join(out_dir, "sweep.json"),
               {"spec": os.path.abspath(spec_path), "n_cases": len(cases),
                "cases": [{"id": c.id, "base": c.base, "labels": c.labels} for c in cases]})
    log.info("%d cases, %d finished before, %d to run, %d repeating another's computation (%s, %d workers)",
             len(cases), len(finished), len(todo), len(twins), executor, workers)
    progress = Progress(len(cases), stream if stream is not None else sys.stderr,
                        skipped=len(finished) + sum(len(repeated.get(i, ())) for i in finished))

    def put_repeats(record: dict) -> None:
        for case in repeated.get(record["id"], ()):
            store.put(repeated_record(record, case))

    for cid in finished:   # a resumed sweep: the repeats of finished cases (their records may be missing)
        put_repeats(store.get(cid))
    start = time.perf_counter()
    if spec.warm_start:  # the whole plan: finished cases put their stored solutions into the warm starts
        tasks = plan(solved, True)
        restore = stored.get if stored else None
    else:
        tasks, restore = plan(todo, False), None
    for record, warm in run(tasks, workers=workers, warm_start=spec.warm_start, scheduler=scheduler,
                            restore=restore):
        if warm is not None:  # before the record: a stored record implies its solutions
            store.put_warm(record["id"], warm)
        store.put(record)
        put_repeats(record)
        if record["status"] != "ok":
            log.warning("case %s %s: %s", record["id"], record["status"], record["reason"])
            log.info("case %s log:\n%s", record["id"], "\n".join(record.get("log_tail", [])))
        n = 1 + len(repeated.get(record["id"], ()))
        progress.update(n, n * int(record["status"] != "ok"))
    elapsed = time.perf_counter() - start
    records = [store.get(c.id) or {"id": c.id, "base": c.base, "labels": c.labels, "overrides": c.overrides,
                                   "status": "not_run", "reason": "no record after the run", "results": {}}
               for c in cases]
    extra = {"executor": executor, "workers": workers, "n_run": len(todo), "n_resumed": len(finished),
             "n_repeated": len(twins),
             "wall_time_s": elapsed, "cases_per_s": len(todo) / elapsed if elapsed > 0 and todo else None,
             "newton_iterations": sum(r.get("newton_iterations") or 0 for r in records)}
    return write_reports(spec, cases, records, out_dir, extra, plots=plots)
