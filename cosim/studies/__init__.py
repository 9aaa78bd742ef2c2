"""Study runners: ``study.type`` -> function(config, out_dir) -> summary dict.

Each runner is a pure function of the validated config; it writes its files
under ``out_dir`` and returns the summary that is also saved as summary.json.
"""
from __future__ import annotations

from typing import Callable

__all__ = ["runner_for"]


def runner_for(kind: str) -> Callable:
    """The runner of a study type (imported lazily: only the needed solvers load)."""
    if kind == "mbd_isometric":
        from .mbd_isometric import run
    elif kind == "mbd_forward":
        from .mbd_forward import run
    elif kind == "fe_strain":
        from .fe_strain import run
    elif kind == "cosim_isometric":
        from .cosim_isometric import run
    elif kind == "cosim_forward":
        from .cosim_forward import run
    else:  # the schema only lets registered types through
        raise KeyError(kind)
    return run
