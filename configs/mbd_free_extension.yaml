# Free movement of the multibody finger: EDC-driven extension from a flexed posture
# (excitation ramps to 30 % in 20 ms), other muscles at minimum activation.
extends: finger.yaml
description: EDC-driven extension from MCP 45 / PIP 60 / DIP 40 deg

study:
  type: mbd_forward
  name: edc_extension
  initial_posture_deg: {mcp: 45, pip: 60, dip: 40}
  duration_s: 0.3
  muscles:
    EDC: {excitation_table: [[0.0, 0.0], [0.02, 0.3]]}
