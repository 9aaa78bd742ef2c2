"""Sensitivity sweeps as batch studies: spec -> cases -> executor -> store -> reports.

``cosim sweep CFG -o OUT`` runs :func:`run_sweep`. Each case is a base study
config plus dotted overrides, run by the study's own runner in a worker; its
record is stored atomically as it finishes, so a sweep can be killed and
resumed, and any executor (local pool, Dask) gives the same records.
"""
from .cases import Case, expand
from .run import run_sweep
from .spec import SweepSpec, load_spec

__all__ = ["Case", "SweepSpec", "expand", "load_spec", "run_sweep"]
