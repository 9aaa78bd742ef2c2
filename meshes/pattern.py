"""Parametric flat pattern of the index finger extensor apparatus and its geometry rules.

The apparatus laid flat, built from ``fem.config.ApparatusGeometry`` on the shared anatomy
(``cosim.core.anatomy``): its landmarks, the bone envelope it is wrapped on, its region
polygons, and the rules a geometry must satisfy (``geometry_problems`` at config load,
``PatternError`` when meshing). Meshed in 2D by :mod:`meshes.flat`, wrapped in 3D by
:mod:`meshes.apparatus`.

Flat pattern ``(x, s)``: ``x`` is the world x (metacarpal frame) at the rest
posture, where the finger is straight along world x (MCP centre at the
metacarpal length, PIP and DIP further by the proximal and middle lengths);
``s`` is arc length from the dorsal midline, positive radial (+y). Index finger
topology: EDC tendon -> hood (sagittal band); the FPI (ulnar) and LUM (radial)
tendons pass the MCP volar of the hood's edge, run beside the lateral bands over
the proximal phalanx and merge into their outer edges at ``intrinsic_junction``
(the lumbrical and interosseus join the lateral bands, not the sagittal bands);
from the hood's distal edge the central band runs to the central slip
(inserting distal to the PIP) and the two lateral bands run beside it at
``±lateral_band_offset`` (straight from the hood to the PIP, an assumption: the
defaults give no other offset) and converge linearly over the middle phalanx
into the terminal slip; their outer edges meet the terminal slip's edges. Band
widths are measured along ``s``. Holes separate the central band/slip from the
lateral bands. The pattern is symmetric about ``s = 0``.
"""
from __future__ import annotations

from collections.abc import Collection

import numpy as np

from cosim.core.anatomy import REGIONS

__all__ = ["PatternError", "geometry_problems", "pattern_polygons", "landmarks", "joint_x",
           "bone_surface_radius", "fibre_directions", "BLEND", "RETINACULAR_HALF", "INSERTION_BAND",
           "SAGITTAL_ANCHOR", "JUNCTURA_SPAN"]

BLEND = 0.003            #: half the (minimum) length of the bone-radius blend at a joint [m]


class PatternError(ValueError):
    """The pattern cannot be meshed on this anatomy; ``problems`` says why, one sentence each."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


# widths of node sets of meshes.apparatus that the pattern's rules and zones follow:
RETINACULAR_HALF = 0.003  #: retinacular_ligaments: lateral band nodes within this of the PIP [m]
INSERTION_BAND = 0.002   #: insertion sets: nodes this far proximal of the insertion line [m]
#: sagittal_band_anchor: hood nodes within this arc of the hood's lateral edge [m]. A fixed width
#: (the mesh follows its inner edge) rather than one element: the anchored strip, and so the hood's
#: lateral restraint, is then the same at every mesh size (1.5 mm: the old one-element strip at
#: the default mesh).
SAGITTAL_ANCHOR = 0.0015
#: junctura: EDC tendon nodes this far proximal to the MCP centre [m] (over the distal metacarpal,
#: where the junctura tendinum joins the middle finger's EDC; von Schroeder et al. 1990, J Hand Surg
#: Am; the span is assumed)
JUNCTURA_SPAN = (0.016, 0.010)


def joint_x(anatomy) -> tuple[float, float, float]:
    """World x of the MCP, PIP and DIP centres at rest (off-axis offsets of the centres ignored)."""
    mcp = float(anatomy.joint_centre("mcp")[0])
    pip = mcp + float(anatomy.joint_centre("pip")[0])
    return mcp, pip, pip + float(anatomy.joint_centre("dip")[0])


def landmarks(anatomy, geometry) -> dict[str, float]:
    """World x at rest [m] of the joint centres and of the pattern's ends and edges."""
    g = geometry
    mcp, pip, dip = joint_x(anatomy)
    cs_end = pip + g.central_slip_insertion
    ts_end = dip + g.terminal_slip_insertion
    return dict(mcp=mcp, pip=pip, dip=dip, edc_end=mcp - g.edc_start, intrinsic_end=mcp - g.intrinsic_start,
                intrinsic_junction=mcp + g.intrinsic_junction,
                hood_start=mcp - g.hood_proximal, hood_end=mcp + g.hood_distal,
                cs_start=cs_end - g.central_slip_length, cs_end=cs_end,
                ts_start=dip - g.terminal_slip_start, ts_end=ts_end, tip=dip + anatomy.distal.length)


def edc_division(anatomy, geometry) -> float | None:
    """World x at rest [m] where the EDC divides into the central band and the lateral slips
    (``lateral_slip_start``), None if it does not (it ends at the hood)."""
    g = geometry
    return None if g.lateral_slip_start is None else joint_x(anatomy)[0] + g.lateral_slip_start


def on_intrinsic_tendon(geometry, lm: dict, x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Whether lateral-band points (x, s) up to the hood's end lie on an intrinsic tendon rather
    than on the band or an EDC lateral slip (the tendon is volar of the hood's edge there); the
    test line runs half the clearance inside the tendon's inner edge, so nodes on that edge count."""
    g = geometry
    return np.abs(s) >= _intrinsic_centre(g, lm, x) - g.intrinsic_width / 2 - g.intrinsic_clearance / 2


def _step(v: np.ndarray):
    """Cosine step from 0 to 1 over v in [0, 1], and its derivative."""
    v = np.clip(v, 0.0, 1.0)
    return 0.5 * (1 - np.cos(np.pi * v)), np.where((v > 0) & (v < 1), 0.5 * np.pi * np.sin(np.pi * v), 0.0)


def _blend_length(r_parent: float, r_child: float) -> float:
    """Length of the radius blend at a joint: at least 2 BLEND, and long enough that the sheet clears
    the rounded (hemispherical) end of the larger bone: curvature of the blend at its start below
    that of the bone end, 1 / r, and the bone end passed (sqrt(r^2 - r_small^2)) when it finishes."""
    big, small = max(r_parent, r_child), min(r_parent, r_child)
    return max(2 * BLEND, 1.1 * np.pi * np.sqrt(big * (big - small) / 2), np.sqrt(big ** 2 - small ** 2))


def bone_surface_radius(anatomy, x) -> tuple[np.ndarray, np.ndarray]:
    """Smooth bone envelope radius r_bone(x) at rest and d r_bone / dx (x in world at rest).

    ``bone_radius`` of the segment under ``x``; at each joint a cosine blend to the next
    segment's radius starts at the joint centre and runs onto the smaller bone, so the envelope
    contains the bones modelled as capsules (cylinders with hemispherical ends) of those radii.
    """
    x = np.asarray(x, dtype=float)
    radii = [anatomy.segment(n).bone_radius for n in ("metacarpal", "proximal", "middle", "distal")]
    r, dr = np.full_like(x, radii[0]), np.zeros_like(x)
    for xj, r0, r1 in zip(joint_x(anatomy), radii[:-1], radii[1:]):
        length = _blend_length(r0, r1)
        start = xj if r1 <= r0 else xj - length
        h, dh = _step((x - start) / length)
        r, dr = r + (r1 - r0) * h, dr + (r1 - r0) * dh / length
    return r, dr

def _intrinsic_inner_edge(g) -> tuple[float, float]:
    """Arc of an intrinsic tendon's inner edge (radial side) at the MCP and at the hood's end: from
    the offset it runs straight to beside the lateral band's outer edge, clear of it by the clearance."""
    return g.intrinsic_offset - g.intrinsic_width / 2, g.lateral_band_offset + g.lateral_band_width / 2 + \
        g.intrinsic_clearance


def _intrinsic_centre(g, lm, x):
    """Arc of an intrinsic tendon's centre line at ``x`` up to the hood's end (radial side)."""
    beside = _intrinsic_inner_edge(g)[1] + g.intrinsic_width / 2   # at the MCP: the offset
    return g.intrinsic_offset + (beside - g.intrinsic_offset) * np.clip((x - lm["mcp"]) / g.hood_distal, 0.0, 1.0)


def fibre_directions(anatomy, geometry, centre: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Unit (x, s) fibre directions (n, 2) of elements with pattern centroids ``centre`` (n, 2)
    [m] in ``region`` (n,) (indices into ``REGIONS``).

    Why: tendon and band fibres run along their course (the toe region and the prestrain of
    :mod:`fem.shell` act along them). Along the finger (x) in the bands, slips and tendons,
    except where the pattern runs obliquely: the intrinsic tendons from the MCP to the hood's
    end (their centre lines, towards the lateral bands) and the lateral bands from the PIP to
    the terminal slip (converging). Round the metacarpal head (s) in the sagittal bands outside
    the EDC tendon's width, over which the EDC's fibres continue along the finger; along the EDC's
    lateral slips where it divides within the hood (``lateral_slip_start``). Assumed from
    the anatomy (Garcia-Elias et al. 1991; Schultz et al. 1981); no fibre map is published.
    """
    g, lm = geometry, landmarks(anatomy, geometry)
    x, s = centre[:, 0], centre[:, 1]
    lateral = region == REGIONS.index("lateral_bands")
    slope = np.zeros(len(x))
    over_hood = lateral & (x < lm["hood_end"])
    on_tendon = on_intrinsic_tendon(g, lm, x, s)
    tendon = over_hood & (x > lm["mcp"]) & on_tendon
    at_mcp, at_hood_end = _intrinsic_inner_edge(g)
    slope[tendon] = np.sign(s[tendon]) * (at_hood_end - at_mcp) / g.hood_distal
    divides = edc_division(anatomy, g)
    if divides is not None:   # the EDC's lateral slips, from the tendon's edges to the bands
        slip = over_hood & ~on_tendon
        c0 = g.edc_width / 2 - g.lateral_band_width / 2
        slope[slip] = np.sign(s[slip]) * (g.lateral_band_offset - c0) / (lm["hood_end"] - divides)
    band = lateral & (x > lm["pip"]) & (x < lm["ts_start"])
    c, c_end = g.lateral_band_offset, max(g.terminal_slip_width / 2 - g.lateral_band_width / 2, 0.0)
    slope[band] = np.sign(s[band]) * (c_end - c) / (lm["ts_start"] - lm["pip"])
    d = np.column_stack([np.ones(len(x)), slope])
    across = (region == REGIONS.index("sagittal_band")) & (np.abs(s) > g.edc_width / 2)
    d[across] = (0.0, 1.0)
    return d / np.linalg.norm(d, axis=1)[:, None]


def _rect(x0, x1, s0, s1):
    return np.array([(x0, s0), (x1, s0), (x1, s1), (x0, s1)])


def _mirrored(pts, sign: int) -> np.ndarray:
    """Polygon ``pts`` (x, s) as given (``sign`` +1) or mirrored across s = 0 (-1), counter-clockwise either way."""
    pts = np.asarray(pts, dtype=float) * (1, sign)
    return pts if sign > 0 else pts[::-1]


def _edc_tendon_end(lm: dict, divides: float | None) -> float:
    """Distal end [m] of the EDC tendon proper: the hood's start, or where the EDC divides within it."""
    return lm["hood_start"] if divides is None else divides


def pattern_polygons(anatomy, geometry) -> dict[str, list[np.ndarray]]:
    """Counter-clockwise (x, s) polygons [m] of each region, before union and fragmenting."""
    g, lm = geometry, landmarks(anatomy, geometry)
    w, c, half_ts = g.lateral_band_width / 2, g.lateral_band_offset, g.terminal_slip_width / 2
    c_end = max(half_ts - w, 0.0)  # band centre at the terminal slip start: outer edges meet its edges

    def band(sign):
        pts = [(lm["hood_end"], c - w), (lm["pip"], c - w), (lm["ts_start"], c_end - w),
               (lm["ts_start"], c_end + w), (lm["pip"], c + w), (lm["hood_end"], c + w)]
        return _mirrored(pts, sign)

    def tendon(sign):
        # volar of the hood's edge up to the MCP, then obliquely to run beside the lateral band
        # (clear of the hood and the band by the clearance), tapering onto the band's outer edge
        # over twice the clearance and joined to it over the fusion length up to the junction
        o, iw, gap, e = g.intrinsic_offset, g.intrinsic_width, g.intrinsic_clearance, c + w
        junction, fused = lm["intrinsic_junction"], lm["intrinsic_junction"] - g.intrinsic_fusion
        at_mcp, at_hood_end = _intrinsic_inner_edge(g)   # the lumbrical's bed follows this line
        pts = np.array([(lm["intrinsic_end"], at_mcp), (lm["mcp"], at_mcp), (lm["hood_end"], at_hood_end),
                        (fused - 2 * gap, e + gap), (fused, e), (junction, e), (junction, e + iw + gap),
                        (lm["hood_end"], e + iw + gap), (lm["mcp"], o + iw / 2), (lm["intrinsic_end"], o + iw / 2)])
        return _mirrored(pts, sign)

    # the hood is widest at the MCP (sagittal bands reaching the volar plate) and narrows
    # distal to it to the lateral bands' outer edges over the proximal phalanx
    H, D = g.hood_half_width, c + w
    hood = np.array([(lm["hood_start"], -H), (lm["mcp"], -H), (lm["hood_end"], -D),
                     (lm["hood_end"], D), (lm["mcp"], H), (lm["hood_start"], H)])
    cb, ts = g.central_band_width / 2, half_ts
    # the EDC ends at the hood, or runs through it and divides (central band and lateral slips)
    divides = edc_division(anatomy, g)
    edc_to, band_from = _edc_tendon_end(lm, divides), lm["hood_end"] if divides is None else divides

    def lateral_slip(sign):
        # from the EDC tendon's edge, as wide as a lateral band, obliquely to the band's start
        e = g.edc_width / 2
        pts = np.array([(divides, e - 2 * w), (lm["hood_end"], c - w), (lm["hood_end"], c + w), (divides, e)])
        return _mirrored(pts, sign)

    slips = [] if divides is None else [lateral_slip(-1), lateral_slip(1)]
    return {"central_band": [_rect(lm["edc_end"], edc_to, -g.edc_width / 2, g.edc_width / 2),
                             _rect(band_from, lm["cs_start"], -cb, cb)],
            "lateral_bands": [tendon(-1), tendon(1), band(-1), band(1), *slips],
            "sagittal_band": [hood],
            "central_slip": [_rect(lm["cs_start"], lm["cs_end"], -cb, cb)],
            "terminal_slip": [_rect(lm["ts_start"], lm["ts_end"], -ts, ts)],
            # the bonded insertion zones and the sagittal band anchor strip (radial half; the
            # pattern is mirrored): the mesh follows their edges, so the bonded length is
            # INSERTION_BAND and the anchored width SAGITTAL_ANCHOR whatever the element size
            "zones": [_rect(lm["cs_end"] - INSERTION_BAND, lm["cs_end"], -cb, cb),
                      _rect(lm["ts_end"] - INSERTION_BAND, lm["ts_end"], -ts, ts),
                      _rect(lm["hood_start"], lm["mcp"], H - SAGITTAL_ANCHOR, H)]}


_PAST_MIDLINE = "the pattern wraps past the volar midline (|s| >= pi * rho)"


def geometry_problems(anatomy, geometry, spring_groups: Collection[str] = ()) -> list[str]:
    """What is wrong with a pattern geometry on this anatomy (empty: nothing); checked at config load.

    ``spring_groups``: the enabled ``fem.springs`` groups, for the rules of those whose node
    set only some geometries have (the junctura).
    """
    g, lm = geometry, landmarks(anatomy, geometry)
    edc_to = _edc_tendon_end(lm, edc_division(anatomy, g))
    mm = lambda v: f"{v * 1e3:g}"  # noqa: E731
    rules = [(lm["edc_end"] < lm["hood_start"], "edc_start must exceed hood_proximal"),
             (lm["hood_end"] < lm["cs_start"], "the central slip must start distal to the hood"),
             (lm["hood_end"] < lm["pip"] < lm["ts_start"], "need hood end < PIP < terminal slip start"),
             (lm["ts_end"] < lm["tip"], "the terminal slip must end on the distal phalanx"),
             (g.intrinsic_offset - g.intrinsic_width / 2 >= g.hood_half_width + g.intrinsic_clearance,
              "FPI/LUM must pass the MCP volar of the hood's edge (intrinsic_offset - intrinsic_width / 2 >= "
              "hood_half_width + intrinsic_clearance)"),
             (lm["hood_end"] + 2 * g.intrinsic_clearance <= lm["intrinsic_junction"] - g.intrinsic_fusion
              and lm["intrinsic_junction"] <= lm["pip"] - RETINACULAR_HALF,
              "the intrinsic tendons must join the lateral bands between the hood end and the retinacular "
              "ligaments at the PIP (hood_distal + 2 intrinsic_clearance + intrinsic_fusion <= intrinsic_junction "
              f"<= PIP - {RETINACULAR_HALF * 1e3:g} mm)"),
             (g.lateral_band_offset + g.lateral_band_width / 2 <= g.hood_half_width,
              "lateral bands must leave within the hood"),
             (g.lateral_slip_start is None or g.lateral_slip_start < g.hood_distal,
              f"the EDC must divide within the hood: lateral_slip_start_mm ({mm(g.lateral_slip_start or 0)}) "
              f"< hood_distal_mm ({mm(g.hood_distal)})"),
             (g.lateral_slip_start is None or g.edc_width / 2 - g.lateral_band_width >= 0,
              f"the lateral slips leave the EDC tendon's edges: lateral_band_width_mm ({mm(g.lateral_band_width)}) "
              f"<= edc_width_mm / 2 ({mm(g.edc_width / 2)})"),
             ("junctura" not in spring_groups
              or (lm["edc_end"] < lm["mcp"] - JUNCTURA_SPAN[1] and edc_to > lm["mcp"] - JUNCTURA_SPAN[0]),
              f"fem.springs.junctura holds the EDC tendon {mm(JUNCTURA_SPAN[1])}-{mm(JUNCTURA_SPAN[0])} mm "
              f"proximal to the MCP, but this geometry has no EDC tendon there (it needs edc_start_mm > "
              f"{mm(JUNCTURA_SPAN[1])}, now {mm(g.edc_start)}, and, unless the EDC divides within the hood, "
              f"hood_proximal_mm < {mm(JUNCTURA_SPAN[0])}, now {mm(g.hood_proximal)})"),
             (g.lumbrical_bed == 0 or g.lumbrical_bed_length <= g.hood_distal,
              "the lumbrical's bed must end on the hood's reach (lumbrical_bed_length <= hood_distal)")]
    bad = [msg for ok, msg in rules if not ok]
    if not bad:  # every region's outline (sampled along its edges) within pi * rho of the midline
        for polys in pattern_polygons(anatomy, geometry).values():
            for poly in polys:
                t = np.linspace(0.0, 1.0, 21)[:-1, None]
                pts = np.vstack([a + t * (b - a) for a, b in zip(poly, np.roll(poly, -1, axis=0))])
                rho = bone_surface_radius(anatomy, pts[:, 0])[0] + g.gap
                if np.any(np.abs(pts[:, 1]) >= np.pi * rho):
                    return [_PAST_MIDLINE]
    return bad


def _check_geometry(anatomy, geometry) -> None:
    bad = geometry_problems(anatomy, geometry)
    if bad:
        raise PatternError(bad)
