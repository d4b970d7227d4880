# Electric machine, power stage, current controller and thermal network of one
# motor-pump corner (thesis §4, §5.2, §6.1; MODEL.md §1 "Electric machine").
# Loaded by regen_suspension.physics.machine.load_machine_params(calibration) and
# regen_suspension.physics.thermal.load_thermal_params(calibration).
# Values not in the thesis are marked "# assumed"; fitted values say what they fit.
#
# Layout: `common` holds every parameter; `calibrations.<name>` overrides any of
# them (same nesting) for that calibration. The calibrations match
# config/corners.yaml ("prototype": the measured bench prototype, "design": the
# CFD/design model); the machine and power stage are the same hardware in both.

common:
  machine:                                # SPM, 12 slots, 10 magnets, N45SH (Table 4.1)
    back_emf_constant_Vs_per_rad: 0.02112 # K_e, mechanical, amplitude-invariant dq (§6.1.1, Eq. 6.3)
    phase_resistance_ohm: 0.020           # R (Table 6.3: wiring 2.3-3.2 mOhm is 0.12-0.16 of the winding), at the reference temperature
    # R(T) = R (1 + alpha (T_winding - T_ref)) when the corner's thermal network runs
    resistance_reference_temperature_C: 20.0      # assumed (R above taken as the 20 C value)
    resistance_temperature_coefficient_per_K: 0.00393  # copper  # assumed (not in the thesis)
    inductance_H: 30.0e-6                 # L_d = L_q  # assumed
    pole_pairs: 5                         # p (10 magnets)
    rotor_inertia_kgm2: 4.0e-5            # J rotor + gerotor  # assumed (Eq. 3.15 geometry)
    current_limit_A: 40.0                 # i_q,ref saturation (Algorithm 2)
    winding_limit_C: 180.0                # Table 4.2
    magnet_limit_C: 150.0                 # Table 4.2

  kinematics:
    # tau = v_p / Omega_g = 1.5 m/s / 12 krpm (Eq. 3.2-3.5): THE transmission ratio of the
    # project. config/corners.yaml sizes the rod area to V_g/tau and Corner.from_config checks it.
    transmission_ratio_m_per_rad: 1.193662e-3

  inverter:                               # MPPM, three IXYS FMM150-0075X2F MOSFET legs (§5.2.3)
    dc_bus_voltage_V: 48.0                # battery array, |v_dq| <= V_dc/sqrt(3) with SVM
    switching_frequency_Hz: 40000.0       # inner loop and PWM (§5.2.3)
    outer_loop_frequency_Hz: 4000.0       # one tenth of the inner loop (§5.2.3)
    # Loss model, fitted to the electrical efficiency of Table 6.2 on the static bench (see `bench`):
    #   conduction  P_cond = 3/2 * R_cond * |i_dq|^2         (one switch per phase conducts)
    #   switching   P_sw   = (3/pi) * f_sw * t_sw * V_dc * |i_dq|   (mean |i_phase| = 2/pi |i_dq|)
    #   control     P_ctrl = constant
    conduction_resistance_ohm: 0.0047     # R_ds,on 2.0 mOhm  # assumed; + phase wiring 2.7 mOhm (Table 6.3 mean)
    switching_time_s: 9.465e-7            # t_sw = t_rise + t_fall, FITTED (`regen-suspension bench static --fit-inverter-loss`) to the Table 6.2 mean eta_e (78.3 %) on the static bench
    control_supply_W: 3.0                 # DSP, gate drivers, sensors  # assumed
    # The control side is fed from the 12 V car supply (§6.3.1), so on the bench and in the
    # car the control supply is not drawn from the 48 V bus (Table 6.2 reaches eta_e = 100 %
    # at zero current, which a bus-fed constant loss would forbid). Set true to charge it to P_dc.
    control_supply_from_dc_bus: false
    diode_forward_voltage_V: 0.8          # MOSFET body diodes and road-test rectifier diodes  # assumed
    overcurrent_A: 60.0                   # trip threshold of transition c (Table 5.1)  # assumed
    dc_overvoltage_V: 60.0                # DC bus trip  # assumed
    # Road-test alternative power stage (§6.3.2): three-phase diode bridge into a resistor.
    road_test_load_resistances_ohm: [0.055, 0.135, 0.465]

  controller:                             # FOC of §5.2.1, Algorithms 1-2
    # PI gains from pole placement on L di/dt = -(R + R_cond) i + v:
    #   L s^2 + (R + R_cond + K_p) s + K_i = 0 with natural frequency f_n, damping zeta.
    current_loop_natural_frequency_Hz: 800.0   # assumed
    current_loop_damping_ratio: 0.8            # assumed
    speed_filter_cutoff_Hz: 50.0               # 50 Hz low-pass on the Hall speed (§5.2.1)
    hall_timeout_s: 0.2                        # capture timeout (§5.2.1)
    hall_min_speed_rpm: 60.0                   # estimates below are reported as zero (§5.2.1)

  # Static bench of §6.1 (regen_suspension.studies.bench_static) and the Table 6.2 targets
  # the inverter loss is fitted to there (front right prototype, map 0.3-0.8 m/s, 0-1400 N).
  bench:
    # Winding held at 300 K, the oil temperature of Table 3.2 the viscosity is given at
    # (the thesis does not state the bench temperature): R(T) = 20.54 mOhm  # assumed
    temperature_C: 26.85
    target_eta_e_mean: 0.783            # Table 6.2 (calibration target of the inverter loss)
    target_eta_e_std: 0.075             # Table 6.2 (validation)
    target_eta_e_min: 0.501             # Table 6.2 (validation)
    target_eta_e_at_max: 0.782          # Table 6.2, at the eta_t-max point (validation)

  # The Table 6.2 loss beyond copper and conduction is not split by the thesis into current-
  # and speed-proportional parts. inverter.switching_time_s is the "current" end (used by the
  # plant); the "speed" end below (t_sw = 0, P = k_Omega |Omega| while the bridge conducts) is
  # FITTED to the same mean eta_e on the same bench and gives the uncertainty band of the
  # harvested power (regen_suspension.studies.uncertainty). Refit both with
  # `regen-suspension bench static --fit-inverter-loss` (bench_static.fit_inverter_loss).
  loss_split:
    speed_loss_W_per_radps: 0.02994     # FITTED (form "speed", t_sw = 0) to the mean eta_e 78.3 %

  thermal:                              # lumped network, calibrated to Table 4.2
    # THE ambient of a road run (simulate, up, study): every corner's network starts in
    # equilibrium with it (initial_C omitted = ambient_C). 25 C: a mild road day, the reference
    # temperature of the component datasheets  # assumed (the thesis gives no road ambient).
    # Benches are not at this temperature: they hold the winding at bench.temperature_C
    # (300 K of Table 3.2); the Table 4.2 worst case starts at its 50 C (studies.thermal).
    ambient_C: 25.0                     # assumed
    # Heat capacities from the masses of Table 4.1 geometry  # assumed
    capacity_winding_J_per_K: 60.0      # ~0.15 kg copper + insulation  # assumed
    capacity_magnet_J_per_K: 40.0       # magnets + rotor iron + shaft  # assumed
    capacity_housing_J_per_K: 600.0     # casing, stator iron, oil, manifold  # assumed
    # Conductances CALIBRATED (regen_suspension.studies.thermal.calibrate_table_4_2) so the
    # Table 4.2 worst case settles at winding 137.7 C and magnet 123.5 C from 50 C. Data: the
    # plant's corner (fast) in the front quarter car, ISO C, 120 km/h, 30 s, seed 1, drive in the
    # short_circuit law, R(137.7 C) = 29.25 mOhm + R_cond 4.7 mOhm in the current path: copper
    # 44.98 W + iron 0.46 W in the winding node, magnet 0.015 W (damping capped by the 60 bar
    # relief: P_d 167 W, v 0.219 m/s RMS; with the corner's coupling correction). Chosen: housing 110 C  # assumed,
    # winding-magnet (oil-filled air gap) 0.5 W/K  # assumed.
    conductance_winding_housing_W_per_K: 1.3839
    conductance_winding_magnet_W_per_K: 0.5
    conductance_magnet_housing_W_per_K: 0.5270
    conductance_housing_ambient_W_per_K: 0.7575
    # Iron (stator, Bertotti-type) and magnet eddy losses vs electrical frequency f = p*Omega/2pi:
    #   P_fe = k_h f + k_e f^2 (in the winding/stator node), P_pm = k_pm f^2 (magnet node)
    iron_hysteresis_W_per_Hz: 5.0e-3    # assumed (≈ 5 W at 1 kHz)
    iron_eddy_W_per_Hz2: 5.0e-6         # assumed (≈ 5 W at 1 kHz)
    magnet_eddy_W_per_Hz2: 1.0e-6       # assumed (≈ 1 W at 1 kHz)

calibrations:
  prototype: {}
  design: {}
