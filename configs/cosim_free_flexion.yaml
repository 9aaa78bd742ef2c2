# Free-movement cosimulation: FDP-driven flexion from a nearly extended posture with the
# extensor apparatus resisting (its passive moments are included: passive_apparatus: include).
# FDP is an MBD actuator; the FE apparatus stands in for EDC, EI, FPI and LUM, which act at
# minimum activation and pass their (small) forces to the apparatus. Implicit coupling per
# 2 ms window, IQN-ILS, with the FE-moment surrogate.
extends: finger.yaml
description: FDP-driven flexion from MCP 0 / PIP 10 / DIP 10 deg, the apparatus resisting

study:
  type: cosim_forward
  name: fdp_flexion
  initial_posture_deg: {mcp: 0, pip: 10, dip: 10}
  duration_s: 0.02
  # 2 ms windows: the apparatus's passive stiffness (about 1.1 mN m/deg at the DIP) on the
  # light distal phalanx has a period near 16 ms, and a 10 ms window makes the fixed-point
  # map of a window far from contractive
  window_s: 0.002
  passive_apparatus: include
  muscles:
    FDP: {excitation_table: [[0.0, 0.0], [0.02, 0.1]]}
  coupling:
    scheme: implicit
    acceleration: {type: iqn-ils, relaxation: 0.5, reuse_windows: 0, filter_limit: 1.0e-2}
    convergence:
      joint_moments: {absolute_Nm: 1.0e-5, relative: 1.0e-3}
      tendon_forces: {absolute_N: 1.0e-3, relative: 1.0e-3}
    max_iterations: 30
    on_nonconvergence: stop
  surrogate: {enabled: true, angle_scale_deg: 5.0, force_scale_N: 0.5, trust_radius: 1.0, verify_radius: 0.5,
              tolerance_Nm: 2.0e-4}
