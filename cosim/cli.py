"""The cosim command: check, run and sweep configs of the finger cosimulation.

Exit codes: 0 success, 1 failed or unconverged run, 2 config or usage error.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from typing import Callable

from .core.errors import ConfigError, ConfigProblem, CosimError
from .pool import keep_freed_memory

__all__ = ["main", "build_parser"]

_FORMAT = "%(levelname)s %(name)s: %(message)s"


def _progress(stream):
    tty = stream.isatty()

    def report(done: int, total: int, name: str) -> None:
        if tty:
            stream.write(f"\r[{done}/{total}] {name}\033[K")
            if done == total:
                stream.write("\n")
            stream.flush()
    return report


class _RunLog:
    """``OUT/run.log`` at INFO for the length of a run, whatever -v says for the terminal."""

    def __init__(self) -> None:
        self.handler: logging.Handler | None = None

    def open(self, out_dir: str) -> None:
        self.handler = logging.FileHandler(os.path.join(out_dir, "run.log"), encoding="utf-8")
        self.handler.setLevel(logging.INFO)
        self.handler.setFormatter(logging.Formatter("%(asctime)s " + _FORMAT))
        logging.getLogger().addHandler(self.handler)

    def __enter__(self) -> _RunLog:
        return self

    def __exit__(self, *exc) -> None:
        if self.handler is not None:
            logging.getLogger().removeHandler(self.handler)
            self.handler.close()


def _load(args):
    from .config import load_config
    return load_config(args.config, overrides=args.set or [])


def _is_sweep(raw) -> bool:
    """A sweep file names base studies and axes; a study config has a study (or extends one)."""
    return (isinstance(raw, dict) and not {"study", "extends"} & set(raw)
            and bool({"base", "bases", "axes", "configurations"} & set(raw)))


def _check_sweep(args) -> int:
    from .sweep import expand, load_spec
    from .sweep.report import sweep_hash
    if args.set:
        raise ConfigError(ConfigProblem("--set", args.set[0], "a sweep file takes no --set",
                                        "overrides under the sweep's bases or configurations"))
    spec = load_spec(args.config)
    cases = expand(spec)
    print(f"{args.config}: ok (sweep of {len(cases)} cases on {len(spec.all_bases)} base "
          f"{'study' if len(spec.all_bases) == 1 else 'studies'}, sweep hash {sweep_hash(cases)})")
    return 0


def _is_discovery(raw) -> bool:
    """A discovery spec names studies and measured data (:mod:`cosim.discovery.spec`)."""
    return isinstance(raw, dict) and "study" not in raw and {"studies", "data"} <= set(raw)


def _check_discovery(args) -> int:
    from .discovery.spec import load_spec
    spec, _ = load_spec(args.config, args.set or [])
    print(f"{args.config}: ok (discovery spec: {len(spec.studies)} "
          f"{'study' if len(spec.studies) == 1 else 'studies'}, data {os.path.basename(spec.data)})")
    return 0


#: file kinds ``cosim check`` recognises besides a study config: (is it one?, check it)
_CHECKS: list[tuple[Callable[[object], bool], Callable]] = [(_is_sweep, _check_sweep),
                                                            (_is_discovery, _check_discovery)]


def cmd_check(args) -> int:
    from . import yamlio
    from .config import config_hash
    if os.path.isfile(args.config):
        raw = yamlio.read(args.config, os.path.basename(args.config))
        for matches, check in _CHECKS:
            if matches(raw):
                return check(args)
    cfg = _load(args)
    print(f"{args.config}: ok (config hash {config_hash(cfg)})")
    return 0


def _written(out_dir: str) -> str:
    """What a run wrote where, grouped (the folder held nothing of cosim's before it)."""
    names = sorted(os.listdir(out_dir))
    parts = [", ".join(n for n in ("summary.json", "sweep.json", "discovery.json", "report.md", "model.yaml",
                                   "config.resolved.yaml", "run.log") if n in names)]
    for label, suffix in (("tables", ".csv"), ("plots", ".png")):
        files = [n for n in names if n.endswith(suffix)]
        if files:
            parts.append(f"{label}: {_short(files)}")
    for folder, suffix, what in (("cases", ".json", "case records"), ("fields", ".pvd", "fields for ParaView")):
        path = os.path.join(out_dir, folder)
        if os.path.isdir(path):
            n = sum(f.endswith(suffix) for f in os.listdir(path))
            parts.append(f"{what}: {n} in {folder}/")
    return "; ".join(parts)


def _short(files: list[str], n: int = 5) -> str:
    return ", ".join(files[:n]) + (f" and {len(files) - n} more" if len(files) > n else "")


def _report_stop(out_dir: str) -> None:
    """Where a run that stopped left its reason and log."""
    from .outdir import PARTIAL
    if os.path.exists(os.path.join(out_dir, PARTIAL)):
        print(f"the run stopped: {os.path.join(out_dir, PARTIAL)} says why, {os.path.join(out_dir, 'run.log')} "
              "has its log", file=sys.stderr)


def cmd_run(args) -> int:
    from .runner import run_study
    cfg = _load(args)
    with _RunLog() as run_log:
        try:
            result = run_study(cfg, args.output, progress=_progress(sys.stderr), overwrite=args.overwrite,
                               on_ready=run_log.open, data=args.data, workers=args.workers)
        except (CosimError, KeyboardInterrupt):
            if run_log.handler is not None:
                _report_stop(args.output)
            raise
    for line in result.headline:
        print(line)
    if result.comparison is not None:
        data_file = os.path.basename(result.comparison["data_file"])
        for quantity, fit in result.comparison["quantities"].items():
            print(f"against {data_file}: {quantity}: {fit['n']} rows, chi^2/dof {fit['chi2_per_dof']:.2f}, "
                  f"RMS {fit['rms']:.4g}")
    print(f"wrote {args.output} ({result.wall_time_s:.2f} s): {_written(args.output)}")
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    for name, reason in result.failures():
        print(f"failed: {name}: {reason}", file=sys.stderr)
    return 0 if result.ok else 1


def cmd_sweep(args) -> int:
    from .sweep import run_sweep
    with _RunLog() as run_log:
        try:
            summary = run_sweep(args.config, args.output, executor=args.executor, workers=args.workers,
                                scheduler=args.scheduler, resume=args.resume, overwrite=args.overwrite,
                                stream=sys.stderr, on_ready=run_log.open)
        except (CosimError, KeyboardInterrupt):
            if run_log.handler is not None:
                _report_stop(args.output)
            raise
    print(f"{summary['n_cases']} cases ({summary['n_resumed']} resumed), {summary['n_failed']} failed; "
          f"wrote {args.output} ({summary['wall_time_s']:.1f} s): {_written(args.output)}")
    warned = sorted({w["id"] for w in summary.get("warnings", [])})
    if warned:
        print(f"warning: {len(warned)} cases have results outside the model's validity (summary.json "
              f"warnings), e.g. {summary['warnings'][0]['warning']}", file=sys.stderr)
    for f in summary["failed"]:
        print(f"failed: {f['id']} {f['labels']}: {f['reason']}", file=sys.stderr)
    return 0 if summary["n_failed"] == 0 else 1


def cmd_discover(args) -> int:
    from . import outdir
    from .discovery import discover
    from .discovery.spec import load_spec
    load_spec(args.config, args.set or [])          # a bad spec is refused before the folder is touched
    outdir.claim(args.output, overwrite=args.overwrite)
    with _RunLog() as run_log:
        run_log.open(args.output)
        try:
            with outdir.running(args.output, "cosim discover"):
                found = discover(args.config, args.output, workers=args.workers, executor=args.executor,
                                 scheduler=args.scheduler, overrides=args.set or [])
        except (CosimError, KeyboardInterrupt):
            _report_stop(args.output)
            raise
    if found["named_effect"]:
        values = ", ".join(f"{k} = {v:.4g}" for k, v in found["effect_parameters"].items()
                           if not isinstance(v, bool))
        print(f"named effect: {found['named_effect']} ({values})"
              + (f"; confusable with {', '.join(found['cluster'])}" if found["cluster"] else ""))
    else:
        print(f"named effect: none ({found['decision']['reason']}); verdict: {found['verdict']}")
    gap = found["holdout"]["gap_closed_fraction"]
    if found["holdout"]["rows"]:
        print(f"held-out rows: {found['holdout']['rows']}, gap closed: "
              + (f"{100 * gap:.0f} %" if gap is not None else "no gap beyond noise"))
    print(f"wrote {args.output} ({found['wall_time_s']:.1f} s, {found['evaluations']} model evaluations): "
          f"{_written(args.output)}")
    return 0


def cmd_export_osim(args) -> int:
    from mbd.osim_export import write_osim
    cfg = _load(args)
    folder = os.path.dirname(os.path.abspath(args.output))
    if os.path.isdir(args.output) or not os.path.isdir(folder) or not os.access(folder, os.W_OK):
        raise ConfigError(ConfigProblem("--output", args.output, "cannot write this file (a folder, or in a "
                                        "folder that does not exist or is not writable)",
                                        "the path of a .osim file in a writable folder"))
    write_osim(cfg.anatomy, cfg.mbd, args.output)
    print(f"wrote {args.output}")
    return 0


def cmd_config_reference(args) -> int:
    from .config import Config
    from .core.reference import reference
    from .sweep.spec import SweepSpec
    print("\n".join(["# Config reference", "", *reference(Config), "", "## Sweep files (`cosim sweep`)", "",
                     *reference(SweepSpec)]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description=__doc__)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-vv: debug)")
    # -v also after the subcommand; SUPPRESS keeps a -v given before it
    verbose = argparse.ArgumentParser(add_help=False)
    verbose.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                         help="log more (-vv: debug)")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, parents=[verbose])

    def with_config(p, what: str = "YAML config file"):
        p.add_argument("config", help=what)
        p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                       help="override a config value by dotted path (repeatable)")
        return p

    def with_output(p, resumable: bool = False):
        p.add_argument("-o", "--output", required=True, help="output folder, new or empty (or see --overwrite); "
                       "summary.json is written last, run.log holds the log")
        p.add_argument("--overwrite", action="store_true", help="replace the results already in OUTPUT "
                       "(removes only cosim's own files)" + (", instead of --resume" if resumable else ""))
        return p

    with_config(command("check", "validate a study config, a sweep file or a discovery spec without running"),
                "YAML study config, sweep file or discovery spec").set_defaults(func=cmd_check)
    p = with_output(with_config(command("run", "run the config's study")))
    p.add_argument("--data", metavar="FILE", help="measured-data CSV (case, quantity, value, sigma): the "
                   "summary gets the comparison (default: the config's study.measured_file)")
    p.add_argument("--workers", type=int, default=1, help="processes to spread the cases over (cosim_isometric; "
                   "default 1)")
    p.set_defaults(func=cmd_run)
    p = with_output(command("sweep", "run a sensitivity sweep (bases x configurations x axes)"), resumable=True)
    p.add_argument("config", help="YAML sweep file")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel workers (default: all cores)")
    p.add_argument("--executor", default="local", help="local (process pool) | dask")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (default: a local cluster)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in OUTPUT, keeping its finished cases")
    p.set_defaults(func=cmd_sweep)
    p = with_output(with_config(command("discover", "find which library effect the model lacks, from "
                                        "measured data (a discovery spec)"), "YAML discovery spec"))
    p.add_argument("--workers", type=int, default=1, help="parallel model evaluations (default: 1)")
    p.add_argument("--executor", default="local", help="local (process pool) | dask")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (default: a local cluster)")
    p.set_defaults(func=cmd_discover)
    p = with_config(command("export-osim", "write the multibody model for OpenSim 4"))
    p.add_argument("-o", "--output", required=True, help="the .osim file to write")
    p.set_defaults(func=cmd_export_osim)
    command("config-reference", "print the config reference (Markdown)").set_defaults(func=cmd_config_reference)
    return parser


def _problem_line(p: ConfigProblem) -> str:
    """One problem as printed: an override's problem is named by the override, not the file; a
    problem of the whole file (encoding, YAML syntax) by the file alone."""
    if not p.source.startswith("--set "):
        text = str(p)
        root = f"{p.source}:<root>: " if p.source else "<root>: "
        return text.replace(root, f"{p.source}: " if p.source else "", 1) if not p.path else text
    from .config import _override_key
    text = str(ConfigProblem(p.path, p.value, p.problem, p.allowed))
    key = _override_key(p.source[len("--set "):])
    if key is not None and p.path == key:
        text = text[len(f"{key}: "):]
    return f"{p.source}: {text}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    keep_freed_memory()   # the FE solves' large temporaries are reused instead of faulted in again
    # the terminal shows what -v asks; the root logger passes INFO on for OUT/run.log
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    root = logging.getLogger()
    terminal = logging.StreamHandler(sys.stderr)
    terminal.setLevel(level)
    terminal.setFormatter(logging.Formatter(_FORMAT))
    saved_level = root.level
    root.addHandler(terminal)
    root.setLevel(min(level, logging.INFO))
    try:
        return args.func(args)
    except ConfigError as exc:
        n = len(exc.problems)
        for p in exc.problems:
            print(f"error: {_problem_line(p)}", file=sys.stderr)
        if n > 1:
            print(f"{n} problems", file=sys.stderr)
        return 2
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a write that failed during a run (disk full, folder removed)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        root.removeHandler(terminal)
        root.setLevel(saved_level)


if __name__ == "__main__":
    sys.exit(main())
