# Damping laws compared on the full car: constant c_eq, linear, skyhook, groundhook and the
# emulated shunt (Eq. 2.28), prototype and design corners, ISO C at 35 and 70 km/h.
title: damping laws, full car
model: full
duration_s: 4
settle_s: 1
seed: 1
road_class: C
sampling: grid
factors:
  calibration: [prototype, design]
  law: ["constant_ceq:5", "linear:1500", "skyhook:2000", "groundhook:2000", "shunt:0.14"]
  speed_kmh: [35, 70]
