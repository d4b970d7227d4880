# Vehicle parameters (thesis Table 2.2, Jeep Renegade) and the full-car extension.
# Loaded by regen_suspension.physics.vehicle (load_quarter_car, load_full_car).
# Values not in the thesis are marked "# assumed".
dt_s: 0.002                      # vehicle step, 500 Hz  # assumed (project default)
gravity_mps2: 9.81

quarter_car:                     # thesis Table 2.2, Eq. 2.29-2.32
  front:
    m_s_kg: 416.5                # sprung mass
    m_u_kg: 40.0                 # unsprung mass
    k_s_Npm: 23260.0             # suspension spring
    k_u_Npm: 226000.0            # tyre stiffness
  rear:
    m_s_kg: 256.0
    m_u_kg: 30.0
    k_s_Npm: 21740.0
    k_u_Npm: 206000.0

full_car:
  # Body mass = sum of the four Table 2.2 sprung masses; corner springs, tyres and
  # unsprung masses from Table 2.2 (front for FL/FR, rear for RL/RR).
  wheelbase_m: 2.57              # assumed (Jeep Renegade data sheet)
  track_m: 1.55                  # assumed (Jeep Renegade data sheet)
  # CG behind the front axle: from the static load split of Table 2.2,
  # a = wheelbase * m_s,rear / (m_s,front + m_s,rear) = 0.978 m (computed, not read here).
  pitch_inertia_kgm2: 1900.0     # assumed
  roll_inertia_kgm2: 420.0       # assumed

reference_damping_Nspm: 1500.0   # assumed; damping folded into the exact discrete map (see vehicle.py)
