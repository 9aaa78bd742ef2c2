# Fingertip forces of the multibody finger alone (reference study, seed 001, section 2.5):
# each of EDC, EI, FPI and LUM alone at 10 % of its maximum isometric force (the constant
# excitation is chosen so that the steady tendon force is 0.1 F0), posture MCP 0, PIP 45,
# DIP 30 deg, fingertip held by a point constraint. Section 2.3 of the same paper places
# the MBD-only posture at MCP 30 / PIP 45 / DIP 15; section 2.5 (used here) is the one of
# the cosimulation validation. Only the driven tendon carries force, as in the cadaver
# protocol, and the unloaded fingertip force (passive joints, gravity) is subtracted.
extends: finger.yaml
description: MBD isometric fingertip forces, one muscle at a time at 10 % F0

study:
  type: mbd_isometric
  duration_s: 0.5
  subtract_baseline: true
  cases:
    - {name: EDC, posture_deg: {mcp: 0, pip: 45, dip: 30}, muscles: {EDC: {target_force_fraction: 0.1}}}
    - {name: EI, posture_deg: {mcp: 0, pip: 45, dip: 30}, muscles: {EI: {target_force_fraction: 0.1}}}
    - {name: FPI, posture_deg: {mcp: 0, pip: 45, dip: 30}, muscles: {FPI: {target_force_fraction: 0.1}}}
    - {name: LUM, posture_deg: {mcp: 0, pip: 45, dip: 30}, muscles: {LUM: {target_force_fraction: 0.1}}}
