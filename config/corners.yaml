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
    rod_diameter_m: 0.02475              # assumed: piston/sqrt(2), rod area = annulus area = A_p
    displacement_m3prad: 5.72958e-7      # V_g = 3.6 cm3/rev (§3.4); tau = V_g/A_p = 1.1937e-3 m/rad
    oil_volume_m3: 340.0e-6              # §6.2.1 fill
    manifold_volume_m3: 115.0e-6         # §6.2.1 valve + manifold
    high_side_volume_m3: 170.0e-6        # rebound chamber + manifold lumped at the pump inlet  # assumed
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

calibrations:
  prototype: {}
  design: {}
