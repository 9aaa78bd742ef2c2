"""Results of an FE solve as data: strains, slip strains (Eq. 1), slip forces, spring and contact forces, fields.

All functions are pure: (model, solution) in, numbers or files out.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from cosim.core.anatomy import segment_poses
from .config import REGIONS
from .forms import element_green_lagrange
from .model import FEModel, bone_terms, joint_moments, node_positions
from .solve import FESolution
from .springs import spring_terms

__all__ = ["slip_strains", "SlipForces", "slip_forces", "region_strains", "state_report", "write_fields",
           "principal_strains"]


def _mid_surface_point(model: FEModel, x: np.ndarray, node: int) -> np.ndarray:
    """Mean position of a bone-side node's column through the thickness: the shell mid-surface point."""
    n2 = int(np.sum(model.mesh.layer == 0))
    column = node + n2 * np.arange(int(model.mesh.layer.max()) + 1)
    return x[column].mean(axis=0)


def _span(model: FEModel, u: np.ndarray, a: str, b: str) -> float:
    x = node_positions(model, u)
    pa, pb = (_mid_surface_point(model, x, model.mesh.node_sets[n][0]) for n in (a, b))
    return float(np.linalg.norm(pb - pa))


def slip_strains(model: FEModel, sol: FESolution) -> dict[str, float]:
    """Relative longitudinal slip strains [-] of Eq. 1 of Jadelis et al. 2023: (l_f - l_o) / l_o.

    l is the distance between the proximal and distal points spanning the slip, loaded
    (l_f) and unloaded (l_o) in the same posture. The points are on the mid-surface (the
    mean of the midline node's column through the thickness), as the nodes of the
    shell mesh of Jadelis et al. 2023 are: the bone-side node at the insertion line is held by
    the bonded insertion springs while the dorsal one is not, so either face alone adds a
    through-thickness shear at the bonded edge (inner minus outer CS strain about 0.1 %
    strain at posture 3) that depends on the element size.
    """
    out = {}
    for key, (a, b) in {"CS": ("cs_proximal", "cs_distal"), "TS": ("ts_proximal", "ts_distal")}.items():
        lo, lf = _span(model, sol.u_unloaded, a, b), _span(model, sol.u_loaded, a, b)
        out[key] = (lf - lo) / lo
    return out


#: Insertion spring group of each slip.
SLIP_GROUPS = {"CS": "central_slip_insertion", "TS": "terminal_slip_insertion"}
#: A load-induced central-slip force below this [N] gives no TS/CS ratio.
RATIO_FLOOR_N = 1e-9


@dataclass(frozen=True)
class SlipForces:
    """Insertion forces of the central (CS) and terminal (TS) slips [N]; None for a disabled group.

    ``cs``/``ts`` are the load-induced forces (see :func:`slip_forces`), ``*_loaded`` and
    ``*_unloaded`` the magnitudes of the insertions' resultants in each state, ``ratio`` TS/CS
    of the load-induced forces (None when either is None or CS is below :data:`RATIO_FLOOR_N`).
    """

    cs: float | None
    ts: float | None
    cs_loaded: float | None
    ts_loaded: float | None
    cs_unloaded: float | None
    ts_unloaded: float | None
    ratio: float | None

    def as_dict(self) -> dict:
        """The record keys: ``slip_forces_N``, ``slip_force_totals_N`` and ``slip_force_ratio``."""
        return {"slip_forces_N": {"CS": self.cs, "TS": self.ts},
                "slip_force_totals_N": {"loaded": {"CS": self.cs_loaded, "TS": self.ts_loaded},
                                        "unloaded": {"CS": self.cs_unloaded, "TS": self.ts_unloaded}},
                "slip_force_ratio": self.ratio}


def _insertion_resultants(model: FEModel, u: np.ndarray, posture: dict) -> dict[str, np.ndarray | None]:
    """Resultant force (3,) of each slip's insertion springs on its bone [N] (``resultant_N`` of
    :func:`state_report`, from the springs alone); None for a disabled group."""
    s = model.springs
    st = spring_terms(node_positions(model, u)[s.node], segment_poses(model.anatomy, posture), s)
    return {key: (-st.force[s.group == s.groups.index(group)]).sum(axis=0) if group in s.groups else None
            for key, group in SLIP_GROUPS.items()}


def slip_forces(model: FEModel, sol: FESolution) -> SlipForces:
    """Central- and terminal-slip forces of a solution, as Lee, Chen, Towles and Kamper 2008
    (J Biomech Eng 130:051014) report them: the tendon load's share at a fixed posture.

    Load-induced slip force = |R_loaded - R_unloaded|, R the resultant of the slip's insertion
    springs on its bone in each state at the same posture: what a cadaver protocol that zeroes its
    load cell at each posture measures. The totals are |R_loaded| and |R_unloaded|.
    """
    loaded = _insertion_resultants(model, sol.u_loaded, sol.posture)
    unloaded = _insertion_resultants(model, sol.u_unloaded, sol.posture)

    def norm(v):
        return None if v is None else float(np.linalg.norm(v))

    induced = {k: None if loaded[k] is None else norm(loaded[k] - unloaded[k]) for k in SLIP_GROUPS}
    cs, ts = induced["CS"], induced["TS"]
    ratio = ts / cs if cs is not None and ts is not None and cs > RATIO_FLOOR_N else None
    return SlipForces(cs=cs, ts=ts, cs_loaded=norm(loaded["CS"]), ts_loaded=norm(loaded["TS"]),
                      cs_unloaded=norm(unloaded["CS"]), ts_unloaded=norm(unloaded["TS"]), ratio=ratio)


def principal_strains(model: FEModel, u: np.ndarray) -> np.ndarray:
    """Largest principal Green-Lagrange strain per element (element average) [-], relative to the
    meshed rest geometry (for a region with a prestrain, not to its natural state)."""
    E = element_green_lagrange(model.basis, u)
    return np.linalg.eigvalsh(E)[:, -1]


def region_strains(model: FEModel, u: np.ndarray) -> dict[str, dict[str, float]]:
    """Mean and maximum of the largest principal Green-Lagrange strain per region."""
    e1 = principal_strains(model, u)
    out = {}
    for r, name in enumerate(REGIONS):
        sel = model.mesh.region == r
        if np.any(sel):
            out[name] = {"mean": float(e1[sel].mean()), "max": float(e1[sel].max())}
    return out


def state_report(model: FEModel, u: np.ndarray, posture: dict) -> dict:
    """Joint moments, spring-group forces, contact resultants and penetration of one state (from
    the springs and the contact alone, :func:`fem.model.bone_terms`)."""
    terms = bone_terms(model, u, posture)
    moments = joint_moments(model, terms, u, posture)
    s = model.springs
    groups = {}
    for gi, name in enumerate(s.groups):
        sel = s.group == gi
        groups[name] = {"total_tension_N": float(terms.springs.tension[sel].sum()),
                        "resultant_N": (-terms.springs.force[sel]).sum(axis=0).tolist(),
                        "max_tension_N": float(terms.springs.tension[sel].max(initial=0.0))}
    contact = {}
    if terms.contact is not None:
        for seg, f in terms.contact.bone_force.items():
            total = f.sum(axis=0)
            contact[seg] = {"resultant_N": total.tolist(), "magnitude_N": float(np.linalg.norm(total))}
    return {"joint_moments_Nm": moments, "spring_groups": groups, "contact": contact,
            "max_penetration_m": terms.contact.max_penetration if terms.contact else 0.0}


def write_fields(model: FEModel, sol: FESolution, folder: str, name: str) -> list[str]:
    """VTU files of the unloaded and loaded states (and of each step when recorded) + a .pvd index."""
    os.makedirs(folder, exist_ok=True)
    states = [("unloaded", sol.u_unloaded), ("loaded", sol.u_loaded)]
    states += [(f"step{k:03d}_{phase}_{frac:.3f}", u) for k, (phase, frac, u) in enumerate(sol.snapshots)]
    written = []
    mesh = model.mesh.to_meshio()   # VTK corner order; region, layer and bed; the state's data below
    for label, u in states:
        path = os.path.join(folder, f"{name}_{label}.vtu")
        mesh.point_data["displacement_m"] = u[model.dofs]
        mesh.cell_data["max_principal_green_lagrange"] = [principal_strains(model, u)]
        mesh.write(path)
        written.append(path)
    _write_bones(model, sol.posture, os.path.join(folder, f"{name}_bones.vtu"))
    pvd = os.path.join(folder, f"{name}.pvd")
    with open(pvd, "w", encoding="utf-8") as fh:
        fh.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n')
        for k, path in enumerate(written):
            fh.write(f'  <DataSet timestep="{k}" file="{os.path.basename(path)}"/>\n')
        fh.write("</Collection>\n</VTKFile>\n")
    return written + [pvd]


def _write_bones(model: FEModel, posture: dict, path: str, n: int = 24) -> None:
    """Bone capsules (as cylinders) in the posture, for viewing beside the apparatus."""
    import meshio
    poses = segment_poses(model.anatomy, posture)
    points, quads = [], []
    for cap in model.capsules:
        R, p = poses[cap.segment]
        base = len(points)
        for x in (0.0, cap.length):
            for k in range(n):
                a = 2 * np.pi * k / n
                points.append(R @ np.array([x, cap.radius * np.sin(a), cap.radius * np.cos(a)]) + p)
        quads += [[base + k, base + (k + 1) % n, base + n + (k + 1) % n, base + n + k] for k in range(n)]
    meshio.Mesh(np.array(points), [("quad", np.array(quads))]).write(path)
