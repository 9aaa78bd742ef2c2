"""Config sections of the FE extensor apparatus: geometry, regions, springs, contact, loading.

Geometry is given as a flat pattern over the dorsum of the finger: ``x``
positions are measured along the finger from a joint centre (positive
distal), lateral positions ``s`` as arc length from the dorsal midline
(positive radial). The mesh script wraps the pattern over the bones of the
shared anatomy at the rest posture, so FE and MBD can never disagree on frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

from cosim.core.anatomy import REGIONS, SEGMENTS
from cosim.core.schema import Boolean, FrozenMap, Mapping, Nested, Number, Text, Vector, setting

__all__ = ["REGIONS", "SPRING_GROUPS", "TENDONS", "MeshConfig", "ApparatusGeometry", "RegionConfig",
           "SpringGroupConfig", "DorsalAdhesionConfig", "ContactConfig", "TendonConfig", "SolverConfig",
           "FemConfig"]

SPRING_GROUPS = ("radial_adhesion", "ulnar_adhesion", "joint_capsule", "retinacular_ligaments",
                 "central_slip_insertion", "terminal_slip_insertion", "sagittal_band_anchor",
                 "dorsal_adhesion", "junctura")
TENDONS = ("EDC", "FPI", "LUM")


@dataclass(frozen=True, kw_only=True)
class MeshConfig:
    size: float = setting(Number("mm", gt=0), 0.0015, doc="target element edge in the flat pattern "
                          "(numerical; 1.5 mm leaves the central-slip strain about 12 % low)")
    layers: int = setting(Number(integer=True, ge=1, le=4), 1, doc="hexahedral layers through the thickness "
                          "(numerical)")


@dataclass(frozen=True, kw_only=True)
class ApparatusGeometry:
    """Flat-pattern dimensions (x along the finger from the named joint, s arc from the midline).

    Defaults: index-finger extensor anatomy at the scale of the An et al. 1983
    segments, assumed from descriptions of the apparatus (Garcia-Elias et al. 1991;
    Schultz et al. 1981), since the MRI-based mesh of Jadelis et al. 2023 is not public;
    the shipped values (``configs/finger.yaml``) suit a 7.5 mm metacarpal head and are
    explained in docs/validation.md.
    """

    edc_start: float = setting(Number("mm", gt=0), 0.025, doc="EDC tendon end, proximal to the MCP centre")
    edc_width: float = setting(Number("mm", gt=0), 0.007, doc="EDC tendon width")
    hood_proximal: float = setting(Number("mm", ge=0), 0.006, doc="hood (sagittal band) start, proximal to the MCP")
    hood_distal: float = setting(Number("mm", gt=0), 0.012, doc="hood end, distal to the MCP")
    hood_half_width: float = setting(Number("mm", gt=0), 0.019, doc="hood half width (arc from the midline)")
    intrinsic_start: float = setting(Number("mm", gt=0), 0.010, doc="FPI/LUM tendon ends, proximal to the MCP")
    intrinsic_width: float = setting(Number("mm", gt=0), 0.003, doc="FPI and LUM tendon widths")
    intrinsic_offset: float = setting(Number("mm", gt=0), 0.022, doc="arc of the FPI (ulnar) and LUM (radial) "
                                      "tendon centre lines from the midline, up to the MCP")
    intrinsic_junction: float = setting(Number("mm", gt=0), 0.030, doc="distal end of the FPI/LUM tendons, "
                                        "distal to the MCP: they run volar of the hood's edge past the MCP, "
                                        "then beside the lateral bands, into which they merge here")
    intrinsic_fusion: float = setting(Number("mm", gt=0), 0.004, doc="length over which each intrinsic tendon is "
                                      "joined to its lateral band's outer edge, ending at the junction")
    intrinsic_clearance: float = setting(Number("mm", gt=0), 0.0005, doc="gap between an intrinsic tendon and "
                                         "the hood and lateral band edges it runs beside")
    lumbrical_bed: float = setting(Number("mm", ge=0), 0.0, doc="thickness of the tissue between the lumbrical "
                                   "(radial intrinsic) tendon and the bones at the MCP, which it passes volar to "
                                   "the deep transverse metacarpal ligament and the volar plate (Gray's Anatomy): "
                                   "the tendon lies this far off the bones, on a contact surface lifted as much; "
                                   "0: on the head like the interosseus. Value assumed (docs/validation.md)")
    lumbrical_bed_length: float = setting(Number("mm", gt=0), 0.012, doc="distance distal to the MCP over which "
                                          "the bed thins to nothing (cosine), at most hood_distal; assumed")
    lateral_slip_start: float | None = setting(Number("mm", ge=0), None, optional=True, doc="where the EDC "
                                               "divides over the proximal phalanx, distal to the MCP: the tendon "
                                               "runs through the hood to here, then continues as the central band "
                                               "and two lateral slips, which run obliquely to the lateral bands' "
                                               "start at the hood's end (Schultz et al. 1981; Garcia-Elias et al. "
                                               "1991); null: the EDC ends at the hood's proximal edge and the hood "
                                               "alone feeds the bands")
    central_band_width: float = setting(Number("mm", gt=0), 0.005, doc="central band width")
    lateral_band_width: float = setting(Number("mm", gt=0), 0.0025, doc="lateral band width")
    lateral_band_offset: float = setting(Number("mm", gt=0), 0.0055, doc="arc of the lateral band centre lines at the PIP")
    central_slip_length: float = setting(Number("mm", gt=0), 0.008, doc="central slip region length, ending at its insertion")
    central_slip_insertion: float = setting(Number("mm", gt=0), 0.003, doc="central slip insertion, distal to the PIP")
    terminal_slip_start: float = setting(Number("mm", gt=0), 0.010, doc="lateral bands have merged into the terminal "
                                         "slip this far proximal to the DIP")
    terminal_slip_width: float = setting(Number("mm", gt=0), 0.004, doc="terminal slip width")
    terminal_slip_insertion: float = setting(Number("mm", gt=0), 0.002, doc="terminal slip insertion, distal to the DIP")
    gap: float = setting(Number("mm", ge=0), 0.0003, doc="sheet offset from the bone surface at rest "
                               "(numerical)")


@dataclass(frozen=True, kw_only=True)
class RegionConfig:
    """Saint Venant-Kirchhoff material and thickness of one region, with its fibre effects.

    The fibres run along the finger (the bands, slips and tendons, obliquely where they
    converge) and round the metacarpal head in the sagittal bands (``meshes.pattern``
    ``fibre_directions``); the toe region and the prestrain act along them (:mod:`fem.shell`).
    """

    modulus: float = setting(Number("MPa", gt=0), doc="Young's modulus: the tangent "
                           "modulus of Table 1 of Jadelis et al. 2023 (from Qian et al. 2014)")
    poisson_ratio: float = setting(Number(ge=0, lt=0.5), 0.3, doc="Poisson ratio [-] (assumed; "
                                   "not given by Jadelis et al. 2023)")
    thickness: float = setting(Number("mm", gt=0), 0.0008, doc="sheet thickness (assumed; "
                               "bands are about 0.5-1 mm thick)")
    toe_strain: float = setting(Number(ge=0, le=0.2), 0.0, doc="effect toe_region: fibre Green-Lagrange "
                                "strain [-] (0-0.2) where the toe ends: the uniaxial fibre stress rises from "
                                "zero slope to the modulus there (C1), SVK shifted beyond, mirrored in "
                                "compression (fem.shell). Crimp straightening (Kastelic et al. 1980, J Biomech; "
                                "an energy form: Shearer 2015, J Biomech); not measured for the apparatus. "
                                "0: plain SVK")
    prestrain: float = setting(Number("percent", ge=-20, le=20), 0.0, doc="effect lateral_band_slack: "
                               "strain of the meshed fibre length over the region's natural length, set "
                               "through its reference metric (-20 to 20 %); negative: slack (a lengthened "
                               "band; 1 mm of terminal-tendon lengthening gives about 25 deg DIP extension "
                               "lag, Schweitzer and Rayan 2004, J Hand Surg Am), positive: tight. 0: none")


@dataclass(frozen=True, kw_only=True)
class SpringGroupConfig:
    """Tension-only springs from apparatus nodes to bone-fixed points (their rest positions)."""

    enabled: bool = setting(Boolean(), True, doc="include this group")
    stiffness: float = setting(Number("N_per_mm", gt=0), doc="total stiffness of the group, "
                           "shared by its nodes in proportion to their bone-side area (assumed values)")
    anchor: str = setting(Text(("surface", "node", "glide", "track")), "surface", doc="surface: anchored on the bone "
                          "surface under the node, rest length = the initial gap (pulls on lift-off or "
                          "sliding); node: anchored at the node's rest position, rest length 0 (a bonded "
                          "insertion); glide: anchored on the bone axis level with the node and sliding "
                          "with it, rest length = the node's distance from the axis (pulls on lift-off "
                          "only, the apparatus glides freely along and around the bone); track: anchored "
                          "on the bone surface at the node's rest angle and sliding with it along the "
                          "bone, rest length = the initial gap (pulls on lift-off or sliding round the "
                          "bone, free along it)")
    bone: str | None = setting(Text(SEGMENTS), None, optional=True, doc="bone the anchors are fixed to; "
                               "null: the group's anatomical default (fem.springs.GROUP_BONE)")
    slack: float = setting(Number("mm", ge=0), 0.0, doc="free length added to the rest length: the spring "
                           "carries nothing until its node has moved this far from the anchor (loose "
                           "connective tissue that lets the apparatus glide before it tightens)")


@dataclass(frozen=True, kw_only=True)
class DorsalAdhesionConfig(SpringGroupConfig):
    """Effect dorsal_adhesion: a scar binding the central band to the dorsum of the proximal phalanx.

    The common complication of proximal-phalanx fractures and extensor repairs (Page and Stern
    1998, J Hand Surg Am: stiffness the commonest complication of plated phalangeal fractures;
    scar adhesions alter the apparatus's force distribution and cause extensor lag, Jadelis et
    al. 2023, J Biomech, citing Colzani et al. 2016).
    Nodes: ``meshes.apparatus`` ``dorsal_adhesion``. Off unless enabled.
    """

    enabled: bool = setting(Boolean(), False, doc="include the scar (default off: no scar)")
    stiffness: float = setting(Number("N_per_mm", gt=0), 20.0e3, doc="total stiffness of the scar "
                               "(assumed: as the bonded sagittal-band anchor, about the central band's own "
                               "axial stiffness over the phalanx, EA / L = 14 N/mm)")
    anchor: str = setting(Text(("surface", "node", "glide", "track")), "node", doc="node: bonded at the "
                          "node's rest position, so the band cannot glide on the phalanx (a scar); the "
                          "other anchors as for any group")


@dataclass(frozen=True, kw_only=True)
class ContactConfig:
    """Frictionless penalty contact; the penalty is per unit area of the sheet's bone side.

    Each bone-side node gets ``penalty_per_mm2`` times its tributary area in mm^2
    (``ApparatusMesh.node_area``), so the contact pressure at a given penetration, and
    hence the penetration and the smoothed contact surface, do not depend on the mesh
    (a penalty per node stiffens the contact as 1 / size^2 under refinement).
    """

    _renamed = {"penalty_N_per_mm": "penalty_per_mm2_N_per_mm (now per mm^2 of bone-side surface, "
                                    "not per node)"}

    enabled: bool = setting(Boolean(), True, doc="frictionless sliding contact on the bones")
    penalty_per_mm2: float = setting(Number("N_per_mm", gt=0), 130.0e3, doc="penalty stiffness of one "
                                     "square millimetre of the sheet's bone-side surface (a node gets it "
                                     "times its tributary area in mm^2): the contact pressure per unit "
                                     "penetration, numerically in N/mm^3")
    smoothing: float = setting(Number("mm", ge=0), 1.0e-4, doc="width of the band around zero penetration over "
                               "which the penalty stiffness ramps from 0 to its full value (C2 penalty, "
                               "fem.contact); 0: the plain penalty k max(g, 0)")


@dataclass(frozen=True, kw_only=True)
class TendonConfig:
    line_of_action: tuple = setting(Vector(3, normalise=True), doc="direction of the pull at the tendon end, "
                                    "world (metacarpal) frame")
    guide_stiffness: float = setting(Number("N_per_mm", ge=0), 500.0, doc="stiffness (total) that keeps the "
                                     "tendon end on its line of action, as its sheath does; it acts only "
                                     "across the line, so the applied tendon force is unchanged")


@dataclass(frozen=True, kw_only=True)
class SolverConfig:
    rotation_steps: int = setting(Number(integer=True, ge=1), 12, doc="initial steps of the posture ramp "
                                  "(a step that fails is halved, an easy one doubles the next): with 12 the "
                                  "strains are those of a 24-step ramp (to 1e-6 %), and the MCP 60 deg "
                                  "postures take 60-70 Newton iterations against 150-180 with 3 "
                                  "(measured: docs/validation.md)")
    force_steps: int = setting(Number(integer=True, ge=1), 1, doc="initial steps of the tendon-force ramp "
                                "(one, halved on failure, as rotation_steps)")
    max_cuts: int = setting(Number(integer=True, ge=0), 8, doc="step halvings allowed before failing")
    max_iterations: int = setting(Number(integer=True, ge=1), 100, doc="Newton iterations per step (a step "
                                  "past a snap, such as the hood edges buckling round the metacarpal head, "
                                  "needs a long energy descent)")
    easy_iterations: int = setting(Number(integer=True, ge=1), 4, doc="a step converged in at most this "
                                   "many iterations doubles the next one")
    predictor_blend: float = setting(Number("mm", ge=0), 0.004, doc="half width of the zone over which the "
                                     "posture predictor blends the rigid motions of two bones across each "
                                     "joint (fem.solve); 0: switch bone at the joint centre")
    project_predictor: bool = setting(Boolean(), True, doc="move predicted nodes that lie inside a bone back "
                                      "onto its surface before Newton starts")
    damp_short_steps: bool = setting(Boolean(), True, doc="raise the Newton shift (Levenberg damping) after "
                                     "a step the line search had to cut below a quarter, and keep it after a "
                                     "full step that decreased the energy by under a quarter of the quadratic "
                                     "model's prediction (trust-region style)")
    initial_shift: float = setting(Number(ge=0), 1e-3, doc="Levenberg shift [-] (relative to the mean "
                                   "tangent diagonal) the Newton iterations of a posture step start with")
    warm_initial_shift: float = setting(Number(ge=0), 0.0, doc="the Levenberg shift [-] a posture step "
                                        "starts with when it starts from a neighbour's solution (a sweep's or "
                                        "a discovery's warm start): Newton is then already close, and a shift "
                                        "only slows it")
    damping: float = setting(Number(gt=0), 1e-3, doc="smallest shift [-] set after a short step")
    tolerance: float = setting(Number(gt=0), 1e-6, doc="residual tolerance [-], relative to the larger "
                               "of the applied tendon load and 1 N")
    step_tolerance: float = setting(Number(gt=0), 1e-2, doc="residual tolerance (relative, as tolerance) of "
                                    "the intermediate steps of the tendon-force ramp; the last step of each "
                                    "ramp meets tolerance")
    posture_step_tolerance: float = setting(Number(gt=0), 3.0, doc="residual tolerance (relative, as "
                                            "tolerance: 3 N) of the intermediate steps of the posture ramp, "
                                            "which only define the path: with 3 the strains are those of 1e-2 "
                                            "(the former default) in fewer iterations "
                                            "(docs/validation.md)")
    write_steps: bool = setting(Boolean(), False, doc="write a VTU per load step")
    stall_iterations: int = setting(Number(integer=True, ge=0), 30, doc="a Newton solve whose residual has "
                                    "not fallen below half its best earlier value in this many "
                                    "iterations stops as stalled (the step is then cut); 0: never")
    retract_steps: bool = setting(Boolean(), False, doc="move each Newton step of the contact nodes back onto "
                                  "the bones' surfaces (the gap the linearised step predicts; fem.solve): "
                                  "it makes a band sliding over a cylinder converge in 5 iterations instead of "
                                  "41, but saves nothing on the apparatus, whose slow iterations are the free "
                                  "intrinsic tendons and the hood edges settling (docs/validation.md)")
    linear_solver: str = setting(Text(("ldl", "superlu")), "ldl", doc="the sparse factorisation of each Newton "
                                 "step (fem.linear): ldl, QDLDL's LDL^T with its symbolic analysis reused (SuperLU "
                                 "where it cannot factorise a tangent accurately); superlu, SuperLU with its "
                                 "ordering reused")
    min_step: float = setting(Number(gt=0, le=1), 1e-4, doc="smallest ramp step [-] (fraction of the "
                              "posture or of the tendon load): a ramp whose step would be cut below it "
                              "fails with that reason")


class _SpringGroups(Mapping):
    """The spring groups by name, each validated by its own section class (its own defaults)."""

    def __init__(self, classes: dict):
        super().__init__(Nested(SpringGroupConfig), keys=tuple(classes))
        self._items = {name: Nested(cls) for name, cls in classes.items()}

    def convert(self, raw, path, reading):
        if not isinstance(raw, dict):
            return super().convert(raw, path, reading)
        out = {}
        for name, value in raw.items():   # one entry at a time, by Mapping with the entry's class
            part = Mapping(self._items.get(name, self.item), keys=self.keys).convert({name: value}, path, reading)
            out.update(part)
        return FrozenMap(out)


@dataclass(frozen=True, kw_only=True)
class FemConfig:
    mesh: MeshConfig = setting(Nested(MeshConfig), factory=MeshConfig, doc="mesh resolution")
    geometry: ApparatusGeometry = setting(Nested(ApparatusGeometry), factory=ApparatusGeometry,
                                          doc="flat-pattern geometry of the apparatus")
    regions: object = setting(Mapping(Nested(RegionConfig), keys=REGIONS), doc="materials by region")
    springs: object = setting(_SpringGroups({**{g: SpringGroupConfig for g in SPRING_GROUPS},
                                             "dorsal_adhesion": DorsalAdhesionConfig}),
                              doc="spring groups; a group that is not listed has no springs. "
                              "dorsal_adhesion (effect dorsal_adhesion, DorsalAdhesionConfig) has its own "
                              "defaults: off, 20 N/mm, node anchor. junctura: the EDC over the distal "
                              "metacarpal tethered to the middle finger's EDC, taken as still (junctura "
                              "tendinum, von Schroeder et al. 1990, J Hand Surg Am); its stiffness and slack "
                              "are not measured")
    contact: ContactConfig = setting(Nested(ContactConfig), factory=ContactConfig, doc="bone contact")
    tendons: object = setting(Mapping(Nested(TendonConfig), keys=TENDONS), doc="tendon ends")
    solver: SolverConfig = setting(Nested(SolverConfig), factory=SolverConfig, doc="load stepping and Newton")

    def _check(self) -> Iterator[tuple]:
        missing = [r for r in REGIONS if r not in self.regions]
        if missing:
            yield ("regions", list(self.regions), f"every region needs a material; missing {missing}",
                   ", ".join(REGIONS))
