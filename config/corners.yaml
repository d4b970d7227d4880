# Hydraulics and pump losses of one EHA motor-pump corner (thesis §2.2, §3, §6.1-6.2;
# MODEL.md §1). Loaded by regen_suspension.physics.corner.load_corner_config(calibration).
# The machine, power stage and controller are in config/machine.yaml.
# Layout: `common` holds every parameter; `calibrations.<name>` overrides any of them.
# Values not in the thesis are marked "# assumed"; fitted values say what they fit.

common:
  oil:                                   # Table 3.2
    density_kgpm3: 836.0
    bulk_modulus_Pa: 2.15e9
    kinematic_viscosity_m2ps: 22.7e-6    # 22.7 cSt at 300 K
    vapour_pressure_Pa: 5000.0           # absolute, gas release of the mineral oil  # assumed
    critical_reynolds: 1000.0            # orifice transition Re_cr (Eq. 2.12)  # assumed

  circuit:
    piston_diameter_m: 0.035             # MODEL.md §1
    # Rod area A_rod = A_p = V_g / tau with tau of config/machine.yaml (the one tau, Eq. 3.3):
    # 3.6 cm3/rev / (1.5 m/s per 12 krpm) = 4.800e-4 m2, d = sqrt(4 A_p/pi). Corner.from_config
    # checks V_g/A_rod = tau (1e-5). The rod size itself is  # assumed (≈ piston/sqrt(2),
    # so the rod area ≈ the annulus area 4.82e-4 m2 and rebound/compression flows ≈ equal)
    rod_diameter_m: 0.02472155
    displacement_m3prad: 5.729578e-7     # V_g = 3.6 cm3/rev (§3.4)
    oil_volume_m3: 340.0e-6              # §6.2.1 fill
    manifold_volume_m3: 115.0e-6         # §6.2.1 valve + manifold
    high_side_volume_m3: 60.0e-6         # assumed: rebound chamber at mid stroke (A_ann x 60 mm = 29 cm3) + pump-inlet passages (~1/4 of the manifold)
    accumulator_preload_Pa: 6.0e5        # gauge, at the static position (§6.2.1: 6-8 bar)
    accumulator_gas_volume_m3: 150.0e-6  # gas at the static position  # assumed
    polytropic_index: 1.4                # adiabatic nitrogen  # assumed
    relief_dp_Pa: 60.0e5                 # design maximum at the gerotor (§4.4)
    relief_full_dp_Pa: 65.0e5            # assumed
    relief_area_m2: 2.0e-5               # assumed
    # Rectifying check valves (Fig. 2.4) with their port orifices (Eq. 2.11-2.13), one each in
    # the piston and the base. Sized so that, with 6 bar preload, the base valve refills the
    # compression chamber without cavitation up to 600 mm/s but not at 800 mm/s (§6.2.2).
    piston_valve:
      leak_area_m2: 0.0                  # assumed
      open_area_m2: 6.0e-5               # assumed
      cracking_dp_Pa: 1.0e4              # assumed
      full_open_dp_Pa: 5.0e4             # assumed
      discharge_coefficient: 0.7         # assumed
      port_area_m2: 3.0e-5               # assumed (sized to the §6.2.2 cavitation onset)
    base_valve:
      leak_area_m2: 0.0                  # assumed
      open_area_m2: 6.0e-5               # assumed
      cracking_dp_Pa: 1.0e4              # assumed
      full_open_dp_Pa: 5.0e4             # assumed
      discharge_coefficient: 0.7         # assumed
      port_area_m2: 3.0e-5               # assumed (sized to the §6.2.2 cavitation onset)
    friction_viscous_Nspm: 20.0          # c_p of Eq. 2.14  # assumed
    friction_static_N: 15.0              # F_st of Eq. 2.14 (seal + guide)  # assumed
    friction_smoothing_mps: 0.005        # sign(v) smoothed over 5 mm/s  # assumed
    pump_inner_teeth: 6                  # N_g (§3.4, as the Parker gerotor)
    pump_pulsation_index: 0.0436         # §3.4

  pump_losses:
    # FITTED (Nelder-Mead over the 6 values below, static bench of this repo with the
    # machine.yaml Drive) to Table 6.2 (prototype, front right: eta_t max 41.7 with
    # eta_v 85.5 / eta_hm 62.4 there; means eta_v 85.6, eta_hm 44, eta_t 28) and the
    # minimum force of ~500 N at 0.5 m/s (§6.1.2). Result: 41.8; 86.8 / 63.8; 89.1, 46.3, 29.2; 461 N.
    leak_coeff_low_m3psPa: 1.426e-11     # below the 19 bar change (Fig. 6.4)
    leak_coeff_high_m3psPa: 1.588e-11    # above it
    leak_jump_dp_Pa: 19.0e+5             # §6.1.2, Fig. 6.6
    leak_jump_drop_m3ps: 4.971e-6        # leakage drop at the change (kept non-decreasing)
    torque_static_Nm: 0.04919            # T_st of Eq. 2.6
    torque_viscous_Nmspr: 1.223e-3       # c_m of Eq. 2.6
    torque_quadratic_Nms2pr2: 1.014e-7   # quadratic drag term
    torque_smoothing_radps: 5.0          # sign(Omega) smoothed over 5 rad/s  # assumed

  numerics:
    detailed_substep_s: 1.0e-4           # hydraulic sub-step of the detailed mode  # assumed
    flow_ripple: false                   # gerotor ripple (pulsation index) in the detailed mode
    resistance_update_step_K: 0.5        # winding R(T) re-evaluated when T moves this much (0.2 % of R)  # assumed

calibrations:
  prototype: {}
  design:
    # The design (CFD) model of Fig. 6.8: lower hydro-mechanical losses and no gear
    # pressure-balance change at 19 bar (that is the prototype's gear movement within the
    # clearances, which the design tools do not reproduce, §6.1.2): one leakage branch.
    # FITTED, 2 parameters (torque-loss scale with the prototype's shape, leakage slope) to
    # three thesis numbers that pull against each other in this model (least squares in
    # units of the tolerances; static bench of this repo, 11 speeds 0.3-0.8 m/s, map 0-1000 N
    # as Fig. 6.8; shunt study of Fig. 2.14, 20 s, 11 R_ext 0.01-1 ohm):
    #   target                                        fitted
    #   eta_t max 48.7 % (Fig. 6.8, +-3)              50.1 % (0.7 m/s, 1000 N; eta_v 88.3,
    #                                                 eta_hm 70.0, eta_e 81.1; means eta_v 89.6,
    #                                                 eta_hm 56.5, eta_e 76.3, eta_t 36.9)
    #   min force at 0.5 m/s, bridge off, ~200 N      235 N
    #   P_g maximum at R_ext ~0.14 ohm (Fig. 2.14)    0.164 ohm (P_g 23.7 W, eta_g 0.47 there)
    # Hitting 48.7 % with 200 N needs leakage 3.3e-11 (eta_v 82 % at the optimum), which
    # puts the Fig. 2.14 optimum at 0.20 ohm; the prototype's leakage gives 0.155 ohm but
    # eta_t max 55 %. Grid of the fit (torque scale, leakage) -> (eta_t max, F_min, R_opt):
    #   (0.45, 1.8e-11) 52.5 %, 212 N, 0.166; (0.50, 1.8e-11) 50.4 %, 235 N, 0.162;
    #   (0.50, 2.2e-11) 49.3 %, 234 N, 0.171; (0.55, 1.8e-11) 48.7 %, 258 N, 0.159;
    #   (0.434, 3.3e-11) 48.7 %, 200 N, 0.200.
    pump_losses:
      leak_coeff_low_m3psPa: 1.9e-11
      leak_coeff_high_m3psPa: 1.9e-11
      leak_jump_drop_m3ps: 0.0
      torque_static_Nm: 0.024595         # 0.5 x prototype
      torque_viscous_Nmspr: 6.115e-4     # 0.5 x prototype
      torque_quadratic_Nms2pr2: 5.07e-8  # 0.5 x prototype
