"""Settings of the FE apparatus that cannot be run on a workstation, found before meshing.

:func:`problems` returns one ``(key path, value, problem, allowed)`` tuple per
problem, key paths relative to the config root (``fem.mesh.size_mm``), so that
``cosim check`` can print them with the config's other problems. Three checks:

* **Size.** The node count is estimated from the area and perimeter of the flat
  pattern (:func:`meshes.pattern.pattern_polygons`, no mesher call) and the element
  size, and the memory of one Newton solve from it (:func:`memory_estimate`), against
  ``memory_limit`` (4 GiB by default). A 1e-3 mm mesh would have about 5e9 nodes; gmsh
  alone used 1 GB and was still meshing after 120 s.
* **Rigid-body modes.** Contact is one-sided and frictionless, ``glide`` anchors
  let the sheet slide along the bones and ``track`` anchors along them too, and the
  tendon guides act only across each tendon's line of action: unless an enabled spring
  group is anchored ``node`` or ``surface``, nothing holds the apparatus along the
  finger, the tangent is singular in that direction and a tendon load pulls the sheet
  off the bones (all springs disabled: 381 s of Newton iterations, then exit 1).
* **Conditioning.** A region whose membrane stiffness ``E t`` is more than 1e6 times
  below the contact penalty of one node (``penalty_per_mm2`` times the element area; 3.5-11
  times for the shipped apparatus) cannot carry the tendon loads against the bones: Newton
  crawls at a residual above its tolerance (all moduli 1e-6 MPa, a ratio of 3.7e8: 1e-5 N
  after hundreds of iterations, 420 s without output before the solver reported progress).
"""
from __future__ import annotations

import math

import numpy as np

from meshes.pattern import PatternError, pattern_polygons

from .config import FemConfig

__all__ = ["MEMORY_LIMIT", "CONDITION_LIMIT", "node_estimate", "node_estimate_at", "memory_estimate", "problems"]

#: memory one run may use [bytes]: a workstation's 4 GiB
MEMORY_LIMIT = 4 * 2**30
#: contact penalty of one node over the membrane stiffness E t of a region beyond which Newton is
#: not expected to converge (the measured failure, all moduli 1e-6 MPa, is at 3.7e8; the shipped
#: apparatus is at 3.5-11)
CONDITION_LIMIT = 1e6
#: anchors that hold the apparatus along the bones (glide and track anchors slide along them)
HOLDING_ANCHORS = ("node", "surface")

_MM = 1e-3


def _area_perimeter(anatomy, geometry) -> tuple[float, float]:
    """Area [m^2] and perimeter [m] of the flat pattern, the regions' polygons added up."""
    area = perimeter = 0.0
    for name, polygons in pattern_polygons(anatomy, geometry).items():
        if name == "zones":   # sub-areas of the others, only there to align the mesh
            continue
        for p in polygons:
            x, s = p[:, 0], p[:, 1]
            area += 0.5 * abs(float(np.dot(x, np.roll(s, -1)) - np.dot(s, np.roll(x, -1))))
            perimeter += float(np.sum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)))
    return area, perimeter


def node_estimate(anatomy, fem_cfg: FemConfig) -> int:
    """Nodes of the apparatus mesh, estimated before meshing.

    A quad mesh of edge h over an area A with perimeter P has about ``A / h^2 + P / h``
    nodes (one per element, plus a row along the boundaries of the narrow bands); the shell
    has ``layers + 1`` node layers. Within 7 % of the mesher's count at 1.0 and 1.5 mm, low
    by up to a third at 3 mm, where the bands keep one element across
    (tests/test_fem_solver.py).
    """
    return node_estimate_at(anatomy, fem_cfg, fem_cfg.mesh.size)


def memory_estimate(nodes: int, layers: int = 1) -> float:
    """Memory [bytes] of one Newton solve of a mesh of ``nodes`` nodes.

    The sparse LU (SuperLU, minimum-degree ordering: the fallback of the LDL^T, which
    holds about half as much) holds about ``8.6 log2(n)``
    nonzeros per dof on the apparatus (667 000 for the 6156 dofs of the 1.5 mm mesh),
    the tangent about 47 per dof and the element kernels 24 x 24 values per element,
    each about ten times over in assembly temporaries; 16 bytes per sparse nonzero
    (value and indices), 8 per dense value.
    """
    dofs = 3.0 * nodes
    elements = nodes * layers / (layers + 1.0)
    lu = 8.6 * np.log2(max(dofs, 2.0)) * dofs * 16.0
    tangent = 47.0 * dofs * 16.0 * 3
    kernel = elements * 24 * 24 * 8.0 * 10
    return float(lu + tangent + kernel)


def _round_up(x: float, digits: int = 2) -> float:
    """``x`` rounded up to ``digits`` significant figures (a proposed size is never below the limit)."""
    e = math.floor(math.log10(x)) - digits + 1
    return math.ceil(x / 10.0 ** e - 1e-9) * 10.0 ** e


def problems(anatomy, fem_cfg: FemConfig, memory_limit: float = MEMORY_LIMIT) -> list[tuple]:
    """Every setting of ``fem_cfg`` that cannot be run, as ``(key path, value, problem, allowed)``.

    Parameters
    ----------
    anatomy
        The shared anatomy (:class:`cosim.core.anatomy.Anatomy`) the pattern is wrapped on.
    fem_cfg
        The validated ``fem`` section (:class:`fem.config.FemConfig`).
    memory_limit
        Memory a run may use [bytes].

    Returns
    -------
    list of tuple
        Empty when the apparatus can be solved. Key paths are relative to the config root
        (``fem.mesh.size_mm``, ``fem.springs``, ``fem.regions.<region>.modulus_MPa``); values
        are in the config's units.
    """
    out = []
    try:
        nodes = node_estimate(anatomy, fem_cfg)
    except PatternError:   # reported by the mesher's own geometry check
        nodes = None
    if nodes is not None:
        need = memory_estimate(nodes, fem_cfg.mesh.layers)
        if need > memory_limit:
            h = fem_cfg.mesh.size
            smallest = h
            while memory_estimate(node_estimate_at(anatomy, fem_cfg, smallest), fem_cfg.mesh.layers) > memory_limit:
                smallest *= 1.1
            out.append(("fem.mesh.size_mm", h / _MM,
                        f"about {nodes:.3g} nodes, {need / 2**30:.3g} GiB for one Newton solve, over the "
                        f"{memory_limit / 2**30:.3g} GiB limit",
                        f">= {_round_up(smallest / _MM):.2g} mm"))
    held = [name for name, g in fem_cfg.springs.items() if g.enabled and g.anchor in HOLDING_ANCHORS]
    if not held:
        enabled = {name: g.anchor for name, g in fem_cfg.springs.items() if g.enabled}
        out.append(("fem.springs", enabled or "none enabled",
                    "nothing holds the apparatus along the bones (contact is frictionless, glide and track "
                    "anchors slide along the bones, tendon guides act across the tendons only): rigid-body "
                    "modes, a singular tangent",
                    f"at least one enabled spring group anchored {' or '.join(HOLDING_ANCHORS)}"))
    h = fem_cfg.mesh.size
    k_node = fem_cfg.contact.penalty_per_mm2 * (h / _MM) ** 2   # [N/m per mm^2] x node area [mm^2]
    for region, r in fem_cfg.regions.items():
        membrane = r.modulus * r.thickness   # N/m
        if k_node > CONDITION_LIMIT * membrane:
            least = k_node / (CONDITION_LIMIT * r.thickness)
            out.append((f"fem.regions.{region}.modulus_MPa", r.modulus / 1e6,
                        f"the contact penalty of a node is {k_node / membrane:.2g} times the membrane stiffness of the sheet "
                        f"(E t = {membrane:.3g} N/m against {k_node:.3g} N/m, limit {CONDITION_LIMIT:.0e}): Newton "
                        f"cannot reach its tolerance",
                        f">= {least / 1e6:.2g} MPa (or a lower fem.contact.penalty_per_mm2_N_per_mm)"))
    return out


def node_estimate_at(anatomy, fem_cfg: FemConfig, size: float) -> int:
    """:func:`node_estimate` for element size ``size`` [m] instead of the config's."""
    area, perimeter = _area_perimeter(anatomy, fem_cfg.geometry)
    return int(round((area / size**2 + perimeter / size) * (fem_cfg.mesh.layers + 1)))
