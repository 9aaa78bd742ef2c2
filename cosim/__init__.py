"""Cosimulation of the finger's extensor apparatus (FE) with a multibody finger (MBD).

Python API::

    import cosim
    cfg = cosim.load_config("configs/mbd_isometric.yaml",
                            overrides=["mbd.muscles.EDC.max_isometric_force_N=40"])
    summary = cosim.run(cfg, "out")

The package namespace is light: the config machinery and the solvers load on
first use, so ``fem`` and ``mbd`` can import ``cosim.schema`` without a cycle.
"""
from __future__ import annotations

from .errors import ConfigError, ConvergenceError, CosimError

__all__ = ["Config", "load_config", "config_hash", "run", "CosimError", "ConfigError",
           "ConvergenceError"]


def run(cfg, out_dir: str, progress=None) -> dict:
    """Run ``cfg``'s study and write its results under ``out_dir``; returns the summary."""
    from .runner import run_study
    return run_study(cfg, out_dir, progress)


def __getattr__(name: str):
    if name in ("Config", "load_config", "config_hash"):
        from . import config
        return getattr(config, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
