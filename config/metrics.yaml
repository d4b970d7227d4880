# Constants of the metrics (thesis §2.3.2). Loaded by regen_suspension.physics.metrics.
co2:                             # Eq. 2.47-2.48, European eco-innovation guidelines
  eta_conv: 0.9                  # power-stage conversion efficiency
  V_pe_l_per_kWh: 0.22           # fuel consumption of effective power, reference diesel engine
  C_f_g_per_l: 2640.0            # fuel to CO2 conversion factor
  eta_a: 0.67                    # alternator efficiency
  eta_g_default: 0.54            # conversion efficiency used for Table 2.3
