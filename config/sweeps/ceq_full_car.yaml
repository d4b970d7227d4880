# The road test's c_eq sweep on the full car: prototype and design corners, constant c_eq
# (Algorithm 2) on ISO B-D at 30-90 km/h. Short runs (3 s, 1 s settling) keep it to a few
# minutes on two cores; every variant of a road class and speed sees the same road (seed 1).
title: c_eq sweep, full car
model: full
duration_s: 3
settle_s: 1
seed: 1
law: constant_ceq
sampling: grid
factors:
  calibration: [prototype, design]
  ceq_mA_per_rpm: [2, 4, 6, 10, 20]
  road_class: [B, C, D]
  speed_kmh: [30, 60, 90]
