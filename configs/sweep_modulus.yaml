# Modulus sensitivity (reference study, seed 001, 2.5 and 3.1-3.2): each region's modulus
# from 50 % to 150 % of its nominal (Table 1) value in 10 % steps, one region at a time:
# slip strains at the 9 postures of Table 2 and the cosimulated fingertip forces of the
# 4 muscles. The nominal case is run once (it is every axis's 100 % level).
# cosim sweep configs/sweep_modulus.yaml -o out/sweep_modulus
description: region moduli 50..150 % of nominal, one at a time; slip strains and fingertip forces

bases:
  strain:
    config: validate_strain.yaml
    overrides: {study.write_fields: false}
  fingertip:
    config: validate_fingertip.yaml
    overrides: {study.write_fields: false}
mode: one_at_a_time
axes:
  - {path: fem.regions.central_band.modulus_MPa, relative: true, range: {start: 0.5, stop: 1.5, step: 0.1}}
  - {path: fem.regions.lateral_bands.modulus_MPa, relative: true, range: {start: 0.5, stop: 1.5, step: 0.1}}
  - {path: fem.regions.sagittal_band.modulus_MPa, relative: true, range: {start: 0.5, stop: 1.5, step: 0.1}}
  - {path: fem.regions.central_slip.modulus_MPa, relative: true, range: {start: 0.5, stop: 1.5, step: 0.1}}
  - {path: fem.regions.terminal_slip.modulus_MPa, relative: true, range: {start: 0.5, stop: 1.5, step: 0.1}}
split: true
# Per posture the nominal case is solved first (from rest); then each region's levels run
# outward from nominal (110 %, 90 %, 120 %, ...), each FE solve starting from the nearest
# finished level's solution (one posture step, and the force ramp from its loaded state):
# about a tenth of the Newton iterations, and every variant continues the nominal
# equilibrium of the hood (benchmarks/sweep.py measures the saving).
warm_start: true
report:
  strain: strain_percent
  magnitude: cosimulated.magnitude_N
  direction: cosimulated.direction_deg
