# Road profiles (thesis §2.3.2, Table 2.1, ISO 8608). Loaded by regen_suspension.physics.road.
# G_d(n) = G_r * n^-2 (one-sided displacement PSD), n0 = 0.1 cycle/m, G_r = G_d(n0) * n0^2.
n0_cycle_per_m: 0.1
iso_classes:                     # G_d(n0) [m^3/cycle]; A-E Table 2.1, F-H continue x4 per class (ISO 8608)
  A: 1.6e-5
  B: 6.4e-5
  C: 2.56e-4
  D: 1.024e-3
  E: 4.096e-3
  F: 1.6384e-2
  G: 6.5536e-2
  H: 2.62144e-1
lambda0_m: 100.0                 # low-frequency pole of H_r(s), f0 = v / lambda0 (Eq. 2.40)
defaults:
  road_class: C                  # average road (thesis study case)
  speed_kmh: 35.0                # NEDC mean speed (thesis study case)
  seed: 1                        # assumed
  method: thesis                 # thesis (white noise through H_r, Eq. 2.39) or harmonic (ISO 8608 sum of cosines)
  ds_m: 0.02                     # spatial grid of generated profiles  # assumed
harmonic:
  n_min_cycle_per_m: 0.01        # lowest harmonic  # assumed
  n_max_cycle_per_m: 10.0        # highest harmonic  # assumed
coherence:
  # Left/right coherence gamma(n) = 1 / (1 + (n * track / rho)^2): long waves are common
  # to both tracks, short waves independent.
  rho: 0.5                       # assumed
