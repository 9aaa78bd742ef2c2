"""Where model and data disagree: row z-scores and group chi^2 against simulated noise.

Both are judged against the no-effect null of the fitted base model: noise drawn
with the rows' sigmas and projected off the base Jacobian (what is left of pure
noise after re-tuning the base parameters). A row is flagged when its |z| exceeds
the 95 % quantile of the largest |z| over all rows under that null (family-wise);
a group (study x quantity x case family) when its chi^2 has a null p-value below
the Benjamini-Hochberg line at q = 0.05; and the whole: the chi^2 of all training rows
against the same null (``overall``), so that a misfit spread thinly over many rows is seen too.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..measured import MeasuredRow, quantity_family

__all__ = ["Localisation", "localise", "case_family", "group_of"]

_ALPHA = 0.05


def case_family(case: str) -> str:
    """A case name without its posture or level tokens (``EDC_mcp30_pip45_dip15`` -> ``EDC``)."""
    tokens = case.split("_")
    keep = []
    for t in tokens:
        if re.search(r"\d", t):
            break
        keep.append(t)
    return "_".join(keep) or case


def group_of(row: MeasuredRow) -> str:
    return f"{row.study or '-'}/{quantity_family(row.quantity)}/{case_family(row.case)}"


@dataclass(frozen=True)
class Localisation:
    z_limit: float                        # family-wise 95 % limit on |z|
    rows: tuple[dict, ...]                # flagged rows: key, z
    groups: tuple[dict, ...]              # every group: name, n, chi2, p, flagged
    overall: dict                         # all training rows: n, chi2, p

    @property
    def disagreement(self) -> bool:
        """Whether the base model disagrees with the data beyond noise: the overall chi^2's null
        p-value below 0.05 or a flagged group."""
        return self.overall["p"] < _ALPHA or any(g["flagged"] for g in self.groups)

    def as_dict(self) -> dict:
        return {"z_limit": self.z_limit, "flagged_rows": list(self.rows),
                "groups": list(self.groups),
                "flagged_groups": [g["name"] for g in self.groups if g["flagged"]],
                "overall": dict(self.overall), "disagreement": self.disagreement}


def localise(rows: tuple[MeasuredRow, ...], z: np.ndarray, null: np.ndarray) -> Localisation:
    """Flag rows and groups; ``z`` (n,) the data's whitened residuals, ``null`` (N, n) simulated ones."""
    z_limit = float(np.quantile(np.abs(null).max(axis=1), 1.0 - _ALPHA))
    flagged = tuple({"row": r.key, "z": float(v)} for r, v in zip(rows, z) if abs(v) > z_limit)
    names = [group_of(r) for r in rows]
    groups = []
    for name in dict.fromkeys(names):
        idx = np.array([i for i, g in enumerate(names) if g == name])
        groups.append({"name": name, **_chi2_test(z[idx], null[:, idx])})
    ps = np.array([g["p"] for g in groups])
    order = np.argsort(ps)
    passed = ps[order] <= _ALPHA * (np.arange(1, len(ps) + 1) / len(ps))
    cut = np.flatnonzero(passed).max() + 1 if passed.any() else 0
    flagged_groups = set(order[:cut].tolist())
    for i, g in enumerate(groups):
        g["flagged"] = i in flagged_groups
    return Localisation(z_limit, flagged, tuple(groups), _chi2_test(z, null))


def _chi2_test(z: np.ndarray, null: np.ndarray) -> dict:
    """n, chi^2 of residuals z (n,) and its p-value among the null's (N, n) (add-one estimate)."""
    chi2 = float(np.sum(z ** 2))
    chi2_null = np.sum(null ** 2, axis=1)
    return {"n": int(len(z)), "chi2": chi2, "p": float((1 + np.sum(chi2_null >= chi2)) / (1 + len(chi2_null)))}
