# Fig. 2.14 through the sweep: the front quarter car (Table 2.2), design calibration, ISO C at
# 35 km/h, the machine phases closed on a physical shunt R_ext (power stage "shunt", Eq. 2.2-2.3);
# harvested power is 3/2 R_ext |i|^2 (Eq. 2.41). Compare: regen-suspension study shunt --duration 20
title: Fig. 2.14 shunt R_ext (front quarter car, design, ISO C, 35 km/h)
model: quarter
corner: front
duration_s: 20
settle_s: 3
calibration: design
power_stage: shunt
road_class: C
speed_kmh: 35
seed: 1
sampling: grid
factors:
  shunt_resistance_ohm: {geomspace: [0.01, 1.0, 21]}
