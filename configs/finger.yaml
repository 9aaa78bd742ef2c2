# The index finger model shared by every study: anatomy (used by both the FE and the
# multibody model) and the multibody muscles. Study configs `extends:` this file.
#
# Frames (see README "Frames and sign conventions"): world = metacarpal frame, x distal
# along the metacarpal, z dorsal, y radial (right hand). Phalanx frames sit at the centre
# of their proximal joint, aligned with the world at the rest posture. Flexion positive.

description: Index finger, Jadelis et al. 2023 (J Biomech 111725) multibody side

anatomy:
  # Segment lengths: An et al. 1983 (as used by Wu et al. 2008), cited in the issue and
  # ../shared NOTES. Masses: Wu et al. 2008. Radii: chosen so that a solid cylinder of
  # density 1.1 g/cm^3 has the Wu et al. mass (r = sqrt(m / (rho pi L))); they set the
  # inertia only. Bone radii: dorsal half-height of the phalangeal shafts, assumed
  # (about the extensor moment arms below; the FE model refines them).
  metacarpal:
    length_mm: 68.0        # assumed: typical adult second metacarpal; fixes only the MCP position
    radius_mm: 10.0        # fixed body, inertia unused
    # The FE contact capsule of the metacarpal stands for its head, over which the apparatus
    # lies (the shaft under the tendon ends is not in contact). 7.5 mm so that the EDC crosses
    # the MCP at the moment arm of the shared multibody path (EDC wrap radius 8 mm, path 8.3 mm
    # dorsal; 7.5 + 0.3 gap + half the 0.8 mm band = 8.2 mm); at 5.0 mm (the shaft) the FE arm
    # was 5.2 mm, the FE MCP moments of all four muscles about 0.6 of the paths', and every
    # cosimulated fingertip force too small (EDC 0.29 N, 38 % error; now 0.41 N, 12 %).
    bone_radius_mm: 7.5
  proximal:
    length_mm: 43.6
    radius_mm: 10.1
    mass_g: 15.5
    bone_radius_mm: 4.0
  middle:
    length_mm: 24.7
    radius_mm: 8.9
    mass_g: 6.79
    bone_radius_mm: 3.2
  distal:
    length_mm: 19.7
    radius_mm: 7.6
    mass_g: 3.91
    bone_radius_mm: 2.5
  # Joint axes: effective flexion axes are close to, but not exactly, perpendicular to the
  # bones (Hollister & Giurintano 1993, cited in the reference study). The Barry et al. 2018
  # axes are not public, so small obliquities (about 3 deg) are assumed here; axes are
  # normalised at load. Limits: about the normal active range of motion (assumed).
  mcp:
    axis: [0.05, 1.0, 0.0]
    lower_deg: -45.0
    upper_deg: 90.0
  mcp_abduction:
    axis: [0.0, 0.0, 1.0]
    lower_deg: -30.0
    upper_deg: 30.0
    locked: true           # locked in the reference study (section 2.1)
  pip:
    axis: [0.0, 1.0, 0.05]
    lower_deg: -10.0
    upper_deg: 110.0
  dip:
    axis: [0.0, 1.0, -0.05]
    lower_deg: -20.0
    upper_deg: 90.0
  density_g_cm3: 1.1

mbd:
  gravity_m_s2: [0.0, 0.0, -9.81]
  muscle_model:
    tendon: compliant
  passive:
    enabled: true
    joints:
      # Mid-range stiffness: MCP 0.033-0.047 Nm/rad (Frontiers Bioeng Biotechnol 2020,
      # doi:10.3389/fbioe.2020.592637), PIP about 0.029 Nm/rad (Dionysian et al. 2005);
      # DIP not found in the sources at hand, assumed below the PIP. The exponents make the
      # stiffness about 10x larger 60 deg from neutral (end-range 5-20x mid-range), damping
      # within 0.0017-0.0031 Nms/rad (Jindrich et al. 2004). Neutral angles assumed 0.
      mcp: {stiffness_Nm_per_rad: 0.040, flexion_exponent_per_rad: 2.85, extension_exponent_per_rad: 2.85, damping_Nms_per_rad: 0.0024}
      pip: {stiffness_Nm_per_rad: 0.029, flexion_exponent_per_rad: 2.85, extension_exponent_per_rad: 2.85, damping_Nms_per_rad: 0.0024}
      dip: {stiffness_Nm_per_rad: 0.020, flexion_exponent_per_rad: 2.85, extension_exponent_per_rad: 2.85, damping_Nms_per_rad: 0.0017}
  # Hill parameters: Table 3 of the reference study (Jacobson 1992, Pearlman 2004,
  # Triandafilou 2011, Zajac 1989), transcribed as given (metres).
  # Paths: the Barry et al. 2018 path points are not public. Ours route each tendon with
  # via points on the bones and wrapping cylinders coaxial with the joint axes, so that the
  # moment arms are in the range reported for the index finger (An et al. 1983; Brook et al.
  # 1995): EDC/EI extend MCP (~8 mm), PIP (central slip, ~3.5 mm) and DIP (terminal slip,
  # ~2.5 mm); LUM and FPI flex the MCP (~9 and ~6 mm) and extend PIP/DIP through the lateral
  # bands (~2.8 and ~2.3 mm). Each origin lies on the line of the tendon proximal to the
  # metacarpal head, placed (scripts in benchmarks/ do not move it) so that the fibre is at
  # optimal length with a just-slack tendon at the validation posture MCP 0, PIP 45, DIP 30:
  # l_MT = l_Ts + l_opt cos(alpha).
  muscles:
    FDP:
      max_isometric_force_N: 79.12
      optimal_fiber_length_m: 0.075
      tendon_slack_length_m: 0.26812
      pennation_angle_deg: 7.0
      source: Table 3 of Jadelis et al. 2023; volar midline through the A2/A4 pulleys
      path:
        - {body: metacarpal, location_mm: [-209.2, 0.0, -11.3]}
        - {body: metacarpal, location_mm: [50.0, 0.0, -11.3]}
        - {body: proximal, location_mm: [8.0, 0.0, -8.0]}
        - {body: proximal, location_mm: [36.0, 0.0, -7.7]}
        - {body: middle, location_mm: [9.0, 0.0, -5.5]}
        - {body: middle, location_mm: [17.0, 0.0, -5.2]}
        - {body: distal, location_mm: [5.0, 0.0, -3.5]}
      wraps:
        - {body: metacarpal, centre_mm: [68.0, 0.0, 0.0], axis: [0.05, 1.0, 0.0], radius_mm: 11.0, segment: 1, side: [0, 0, -1]}
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 7.5, segment: 3, side: [0, 0, -1]}
        - {body: middle, centre_mm: [24.7, 0.0, 0.0], axis: [0.0, 1.0, -0.05], radius_mm: 5.0, segment: 5, side: [0, 0, -1]}
    FDS:
      max_isometric_force_N: 58.9
      optimal_fiber_length_m: 0.084
      tendon_slack_length_m: 0.29932
      pennation_angle_deg: 6.0
      source: Table 3 of Jadelis et al. 2023; volar to FDP at the MCP, inserts on the middle phalanx
      path:
        - {body: metacarpal, location_mm: [-266.5, 0.0, -12.3]}
        - {body: metacarpal, location_mm: [50.0, 0.0, -12.3]}
        - {body: proximal, location_mm: [8.0, 0.0, -9.0]}
        - {body: proximal, location_mm: [36.0, 0.0, -8.7]}
        - {body: middle, location_mm: [10.0, 0.0, -4.5]}
      wraps:
        - {body: metacarpal, centre_mm: [68.0, 0.0, 0.0], axis: [0.05, 1.0, 0.0], radius_mm: 12.0, segment: 1, side: [0, 0, -1]}
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 8.5, segment: 3, side: [0, 0, -1]}
    FDIm:
      max_isometric_force_N: 72.8
      optimal_fiber_length_m: 0.030
      tendon_slack_length_m: 0.02520
      pennation_angle_deg: 15.0
      source: Table 3 of Jadelis et al. 2023; first dorsal interosseous, head to the radial extensor hood over the proximal phalanx (its 55 mm musculotendon length ends there)
      path:
        - {body: metacarpal, location_mm: [26.6, 11.0, -2.0]}
        - {body: metacarpal, location_mm: [55.0, 11.0, -3.0]}
        - {body: proximal, location_mm: [12.0, 7.0, 2.0]}
    FDIL:
      max_isometric_force_N: 72.8
      optimal_fiber_length_m: 0.033
      tendon_slack_length_m: 0.02569
      pennation_angle_deg: 15.0
      source: Table 3 of Jadelis et al. 2023; first dorsal interosseous, head to the radial base of the proximal phalanx
      path:
        - {body: metacarpal, location_mm: [16.9, 12.0, -1.0]}
        - {body: metacarpal, location_mm: [55.0, 12.0, -2.0]}
        - {body: proximal, location_mm: [6.0, 8.0, -1.5]}
    EDC:
      max_isometric_force_N: 34.69
      optimal_fiber_length_m: 0.070
      tendon_slack_length_m: 0.26468
      pennation_angle_deg: 3.0
      source: Table 3 of Jadelis et al. 2023; dorsal midline path
      path:
        - {body: metacarpal, location_mm: [-190.8, 0.0, 9.0]}
        - {body: metacarpal, location_mm: [50.0, 0.0, 8.3]}
        - {body: proximal, location_mm: [8.0, 0.0, 8.3]}
        - {body: proximal, location_mm: [36.0, 0.0, 3.7]}
        - {body: middle, location_mm: [6.0, 0.0, 3.7]}
        - {body: middle, location_mm: [19.0, 0.0, 2.7]}
        - {body: distal, location_mm: [3.0, 0.0, 2.7]}
      wraps:
        - {body: metacarpal, centre_mm: [68.0, 0.0, 0.0], axis: [0.05, 1.0, 0.0], radius_mm: 8.0, segment: 1, side: [0, 0, 1]}
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 3.5, segment: 3, side: [0, 0, 1]}
        - {body: middle, centre_mm: [24.7, 0.0, 0.0], axis: [0.0, 1.0, -0.05], radius_mm: 2.5, segment: 5, side: [0, 0, 1]}
    EI:
      max_isometric_force_N: 35.47
      optimal_fiber_length_m: 0.059
      tendon_slack_length_m: 0.18479
      pennation_angle_deg: 6.0
      source: Table 3 of Jadelis et al. 2023; joins the EDC on its ulnar side
      path:
        - {body: metacarpal, location_mm: [-99.6, -3.0, 9.0]}
        - {body: metacarpal, location_mm: [50.0, -2.0, 8.3]}
        - {body: proximal, location_mm: [8.0, -1.0, 8.3]}
        - {body: proximal, location_mm: [36.0, 0.0, 3.7]}
        - {body: middle, location_mm: [6.0, 0.0, 3.7]}
        - {body: middle, location_mm: [19.0, 0.0, 2.7]}
        - {body: distal, location_mm: [3.0, 0.0, 2.7]}
      wraps:
        - {body: metacarpal, centre_mm: [68.0, 0.0, 0.0], axis: [0.05, 1.0, 0.0], radius_mm: 8.0, segment: 1, side: [0, 0, 1]}
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 3.5, segment: 3, side: [0, 0, 1]}
        - {body: middle, centre_mm: [24.7, 0.0, 0.0], axis: [0.0, 1.0, -0.05], radius_mm: 2.5, segment: 5, side: [0, 0, 1]}
    FPI:
      max_isometric_force_N: 30.94
      optimal_fiber_length_m: 0.031
      tendon_slack_length_m: 0.08978
      pennation_angle_deg: 6.3
      source: Table 3 of Jadelis et al. 2023; volar-ulnar to the MCP, ulnar lateral band
      path:
        - {body: metacarpal, location_mm: [23.8, -7.0, -6.0]}
        - {body: metacarpal, location_mm: [55.0, -7.0, -6.0]}
        - {body: proximal, location_mm: [10.0, -7.0, -5.0]}
        - {body: proximal, location_mm: [36.0, -4.0, 3.0]}
        - {body: middle, location_mm: [6.0, -3.0, 3.0]}
        - {body: middle, location_mm: [19.0, -1.0, 2.5]}
        - {body: distal, location_mm: [3.0, 0.0, 2.5]}
      wraps:
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 2.8, segment: 3, side: [0, 0, 1]}
        - {body: middle, centre_mm: [24.7, 0.0, 0.0], axis: [0.0, 1.0, -0.05], radius_mm: 2.3, segment: 5, side: [0, 0, 1]}
    LUM:
      max_isometric_force_N: 25.04
      optimal_fiber_length_m: 0.068
      tendon_slack_length_m: 0.05470
      pennation_angle_deg: 1.2
      source: Table 3 of Jadelis et al. 2023; volar-radial to the MCP, radial lateral band
      path:
        - {body: metacarpal, location_mm: [22.9, 8.0, -9.5]}
        - {body: metacarpal, location_mm: [55.0, 8.0, -9.5]}
        - {body: proximal, location_mm: [12.0, 7.0, -8.0]}
        - {body: proximal, location_mm: [36.0, 4.0, 3.0]}
        - {body: middle, location_mm: [6.0, 3.0, 3.0]}
        - {body: middle, location_mm: [19.0, 1.0, 2.5]}
        - {body: distal, location_mm: [3.0, 0.0, 2.5]}
      wraps:
        - {body: proximal, centre_mm: [43.6, 0.0, 0.0], axis: [0.0, 1.0, 0.05], radius_mm: 2.8, segment: 3, side: [0, 0, 1]}
        - {body: middle, centre_mm: [24.7, 0.0, 0.0], axis: [0.0, 1.0, -0.05], radius_mm: 2.3, segment: 5, side: [0, 0, 1]}

fem:
  mesh: {size_mm: 1.5, layers: 1}
  # Hood and intrinsic tendons. The sagittal bands wrap round the metacarpal head towards the
  # volar plate (Garcia-Elias et al. 1991); the interosseus (FPI, ulnar) and lumbrical (LUM,
  # radial) tendons pass the MCP volar to its axis (the intrinsics flex the MCP; An et al.
  # 1983) and volar of the sagittal bands' edge, then run dorsally beside the proximal phalanx
  # and join the lateral bands over it (the lumbrical the radial band, the interosseus'
  # oblique fibres the ulnar one; Schultz et al. 1981). Arcs on the 7.8 mm head: hood edge
  # 19 mm = 140 deg from the dorsal midline, intrinsic centre lines 22 mm = 162 deg (7.4 mm
  # volar to the MCP axis; their multibody paths 6-9.5 mm); the tendons merge into the bands'
  # outer edges 20-24 mm distal to the MCP (about the middle of the proximal phalanx), their
  # ends held on their lines of action 10 mm proximal to the MCP (deep transverse metacarpal
  # ligament). Before, the intrinsics joined the hood next to the sagittal band anchor, which
  # took about 70 % of their pull (loaded minus unloaded tension, LUM): PIP and DIP moments
  # 1.4 and 0.2 mN m against 7.0 and 5.7 on the multibody paths. Measured validate_fingertip
  # errors EDC/EI/FPI/LUM (with the adhesions and retinacular ligaments below, before the
  # lumbrical's bed): junction 24 mm,
  # ends 10 mm proximal 17.2/0.9/2.8/39.8 % (1.0 mm mesh 17.9/1.7/2.7/39.8 %, 0.75 mm
  # 18.4/2.2/4.7/41.3 %); junction 30 mm, ends 18 mm 14.6/2.2/6.4/42.7 % (1.0 mm mesh); the
  # former model (tendons joining the hood, half width 23.5 mm) 12.0/5.5/25.4/53.4 %.
  #
  # The lumbrical's bed: the lumbrical passes the MCP volar to the deep transverse metacarpal
  # ligament and the volar plate, beside the flexor tendons it arises from; the interosseus
  # passes dorsal to the ligament, on the head (Gray's Anatomy; Wheeless). Uncertain, not
  # measured for this finger: 3.4 mm puts the lumbrical's centre line 11.0 mm volar to the MCP
  # axis (7.5 head + 0.3 gap + 3.4 bed + 0.4 half thickness = 11.6 mm at 162 deg), the depth of
  # the FDP tendon on the shared multibody path (wrap radius 11 mm; FDP MCP moment arm 11.1 mm,
  # seed 002). It thins to nothing over the 12 mm of the hood distal to the MCP, over which the
  # tendon climbs to the lateral band: the lumbrical stays volar over the base of the proximal
  # phalanx, as on its multibody path (12 mm distal to the MCP, 8 mm volar). The strip keeps its
  # width on the bed. It moves the other cases by under 0.1 point. Measured validate_fingertip
  # LUM error: bed 0 / 2 / 3 / 3.4 / 4 mm 39.8 / 29.7 / 24.4 / 22.3 / 19.1 % (bed length 12 mm);
  # bed 3.4 mm thinning over 3 / 6 mm 25.3 / 23.7 %; at a 1.0 / 0.75 mm mesh 22.3 / 23.9 %.
  geometry: {hood_half_width_mm: 19.0, intrinsic_offset_mm: 22.0, intrinsic_start_mm: 10.0,
             intrinsic_junction_mm: 24.0, intrinsic_fusion_mm: 4.0, intrinsic_clearance_mm: 0.5,
             lumbrical_bed_mm: 3.4, lumbrical_bed_length_mm: 12.0}
  # Regions: tangent moduli of Table 1 of the reference study (Qian et al. 2014).
  # Poisson ratio 0.3 and thicknesses are assumed (the study's shell thicknesses are not
  # given; extensor apparatus bands are of the order of 0.5-1 mm thick).
  regions:
    central_band: {modulus_MPa: 100.61, poisson_ratio: 0.3, thickness_mm: 0.8}
    lateral_bands: {modulus_MPa: 105.38, poisson_ratio: 0.3, thickness_mm: 0.8}
    sagittal_band: {modulus_MPa: 54.68, poisson_ratio: 0.3, thickness_mm: 0.5}
    central_slip: {modulus_MPa: 100.76, poisson_ratio: 0.3, thickness_mm: 0.8}
    terminal_slip: {modulus_MPa: 89.67, poisson_ratio: 0.3, thickness_mm: 0.7}
  # Tension-only springs (group totals, shared by the group's nodes in proportion to their
  # bone-side area, so the distribution does not change with the mesh). Stiffnesses assumed:
  # adhesions and the joint capsule compliant compared with the bands (Garcia-Elias et al.
  # 1991: ~275 N/mm for band segments, ~40 N/mm for intercrossing fibres), insertions stiff
  # and bonded (anchor: node). Anchors (fem.springs): surface pulls on lift-off or sliding,
  # glide on lift-off only, track on lift-off or sliding around the bone but lets the sheet
  # glide along it. The sagittal band anchor strip is 1.5 mm wide (meshes.apparatus).
  springs:
    # The reference study's adhesions "prevent separation" from the proximal phalanx (section
    # 2.1): glide. As surface anchors (bonded against sliding) they took the intrinsics' pull
    # off the lateral bands (LUM: 0.8-1.3 N of 2.5 N) and onto the proximal phalanx.
    radial_adhesion: {stiffness_N_per_mm: 5.0, anchor: glide}
    ulnar_adhesion: {stiffness_N_per_mm: 5.0, anchor: glide}
    joint_capsule: {stiffness_N_per_mm: 10.0}
    # Transverse retinacular and triangular ligaments: hold the lateral bands at their place
    # round the PIP (lateral band nodes within 3 mm of it, anchored to the middle phalanx)
    # while they glide along it. Without them the bands slide round the frictionless
    # proximal-phalanx capsule to 3.1-3.8 mm volar of the PIP axis at PIP 45 deg (a
    # boutonniere position; tests/test_fem_lateral_bands.py) and flex the PIP. 150 N/mm assumed (stiff: a
    # ligament, not loose tissue); 50 N/mm: fingertip errors EDC/EI/FPI/LUM 17.7/1.5/6.9/42.3 %
    # against 17.9/1.7/2.7/39.8 % (1.0 mm mesh, before the lumbrical's bed).
    retinacular_ligaments: {stiffness_N_per_mm: 150.0, anchor: track}
    central_slip_insertion: {stiffness_N_per_mm: 500.0, anchor: node}
    terminal_slip_insertion: {stiffness_N_per_mm: 500.0, anchor: node}
    # The sagittal bands end on the volar plate, which is attached firmly to the base of the
    # proximal phalanx (and only loosely to the metacarpal neck): anchored there, the hood
    # moves with the proximal phalanx. A hood free to glide on the metacarpal head (anchor
    # track, bone metacarpal) raises the intrinsics' fingertip forces (errors EDC/EI/FPI/LUM
    # 33.0/19.8/23.4/22.6 %; with lateral bands 5.0 / 3.0 mm and a 4 mm central band, 1.0 mm
    # mesh, 22.6/7.4/23.5/20.6 %) but the central slip then hardly stretches or shortens under
    # the EDC load at flexed postures (Eq. 1 strain at postures 3 / 5 / 8: -0.02 / 0.17 / 0.37 %;
    # -0.60 / -0.34 / -0.05 % with those bands) where Lee et al. 2008 measured +1.3-4.4 %: not
    # used. (Figures of this paragraph before the lumbrical's bed.) Bonded here at 20 N/mm:
    # 17.2/0.9/2.8/39.8 %, CS 0.80 / 0.86 / 0.89 %; at 5 N/mm 36.7/24.0/3.9/35.6 %, CS 1.03 /
    # 1.11 / 1.14 % (softer trades the EDC force for LUM's).
    sagittal_band_anchor: {stiffness_N_per_mm: 20.0, anchor: node, bone: proximal}
  # Frictionless penalty contact on the bone capsules, per mm^2 of the sheet's bone side (each
  # node gets it times its tributary area): the penetration and the smoothed contact surface
  # then do not change with the mesh, where a penalty per node stiffened the contact as
  # 1/size^2 (at 0.75 mm every node floated in the smoothing band). 130 N/mm per mm^2 is the
  # former 150 N/mm per node at the default mesh's median node area (1.12 mm^2); max
  # penetration at posture 3 0.010-0.017 mm over meshes 1.5-0.6 mm. smoothing: the stiffness
  # ramps in over +-0.05 mm of the surface (C2 law, fem.contact) instead of jumping, which stops
  # grazing nodes (EDC tendon on the metacarpal, slips on the phalanges) from chattering in Newton;
  # it moves the contact surface by at most 0.05 mm, under 1 % of the moment arms.
  contact: {penalty_per_mm2_N_per_mm: 130.0, smoothing_mm: 0.1}
  # Lines of action at the tendon ends (10-25 mm proximal to the MCP): along the multibody
  # paths there, which run parallel to the metacarpal (mbd.muscles.*.path). A volar component
  # at an end this far proximal to the MCP gives the pull a large extension moment about it.
  tendons:
    EDC: {line_of_action: [-1.0, 0.0, 0.0]}
    FPI: {line_of_action: [-1.0, 0.0, 0.0]}
    LUM: {line_of_action: [-1.0, 0.0, 0.0]}
