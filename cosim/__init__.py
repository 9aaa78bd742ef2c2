"""Cosimulation of the finger's extensor apparatus (FE) with a multibody finger (MBD).

Python API::

    import cosim
    cfg = cosim.load_config("configs/mbd_isometric.yaml",
                            overrides=["mbd.muscles.EDC.max_isometric_force_N=40"])
    summary = cosim.run(cfg, "out")
"""
from __future__ import annotations

from .config import Config, config_hash, load_config
from .errors import CosimError, ConfigError, ConvergenceError

__all__ = ["Config", "load_config", "config_hash", "run", "CosimError", "ConfigError",
           "ConvergenceError"]


def run(cfg: Config, out_dir: str, progress=None) -> dict:
    """Run ``cfg``'s study and write its results under ``out_dir``; returns the summary."""
    from .runner import run_study
    return run_study(cfg, out_dir, progress)
