"""The result store: one JSON file per case, written atomically as the case finishes.

A record appears under ``OUT/cases/<id>.json`` complete or not at all (write
to a temporary name, then rename), so a sweep killed at any moment leaves
only whole records; ``--resume`` skips the ids recorded as ``ok``. A
warm-started sweep also keeps each case's FE solutions (``<id>.warm.npz``,
written before the record), from which a resume rebuilds the warm starts of
the chains it continues.
"""
from __future__ import annotations

import io
import json
import logging
import os

import numpy as np

from ..results import atomic_write, write_json

__all__ = ["CaseStore"]

log = logging.getLogger(__name__)


class CaseStore:
    """Case records by id in one folder."""

    def __init__(self, folder: str):
        self.folder = folder
        os.makedirs(folder, exist_ok=True)
        for name in os.listdir(folder):  # a write cut short by a kill leaves only its temporary file
            if name.startswith(".tmp-"):
                os.unlink(os.path.join(folder, name))

    def _path(self, case_id: str) -> str:
        return os.path.join(self.folder, f"{case_id}.json")

    def put(self, record: dict) -> None:
        write_json(self._path(record["id"]), record)

    def _warm_path(self, case_id: str) -> str:
        return os.path.join(self.folder, f"{case_id}.warm.npz")

    def put_warm(self, case_id: str, arrays: dict) -> None:
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        atomic_write(self._warm_path(case_id), buffer.getvalue())

    def get_warm(self, case_id: str) -> dict | None:
        try:
            with np.load(self._warm_path(case_id), allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except Exception:  # noqa: BLE001 - missing, truncated or not an npz: the case runs again
            return None

    def get(self, case_id: str) -> dict | None:
        try:
            with open(self._path(case_id), encoding="utf-8") as fh:
                return json.load(fh)
        except FileNotFoundError:
            return None
        except json.JSONDecodeError:  # cannot happen with atomic writes; rerun the case if it does
            log.warning("unreadable record %s; the case will run again", case_id)
            return None

    def ids(self) -> set[str]:
        return {f[:-5] for f in os.listdir(self.folder) if f.endswith(".json") and not f.startswith(".")}

    def finished(self) -> set[str]:
        """Ids whose record says ``ok`` (failed cases run again on resume)."""
        return {i for i in self.ids() if (r := self.get(i)) is not None and r.get("status") == "ok"}
