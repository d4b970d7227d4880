# Full internal state of one motor-pump damper corner (thesis §2.2, §5, §6.1).
# Signs: stroke/velocity + extension; force + resists extension; pump speed >= 0
# (rectified flow turns the pump one way); powers + in the direction of energy
# flow from the road to the battery; losses >= 0. Efficiencies are fractions
# (0..1, NaN when the denominator is ~0). Temperatures in degrees Celsius.
std_msgs/Header header
CornerId corner
ControlState control_state
string damping_mode        # active damping law: constant_ceq, linear, shunt, skyhook, groundhook, open_circuit, short_circuit
uint64 step                # last lockstep step index k handled [-]
float64 dt                 # last lockstep step length [s]

# Kinematics and force
float64 stroke             # [m], + extension
float64 stroke_velocity    # [m/s], + extension
float64 force              # step-mean damper force at the piston over the step [N], + resists extension
float64 force_slope        # dF/dv [N*s/m]
float64 force_friction     # piston friction F_f = c_p*v + F_st*sign(v) (Eq. 2.14) [N]

# Hydraulics (Eq. 2.7-2.15)
float64 pressure_rebound_chamber      # absolute [Pa]
float64 pressure_compression_chamber  # absolute [Pa]
float64 pressure_accumulator          # absolute gas pressure [Pa]
float64 pressure_pump_delta           # dP_g across the gerotor, inlet to outlet [Pa], + driving the pump
float64 flow_pump                     # Q_g delivered to the gerotor [m^3/s], >= 0
float64 flow_leakage                  # Q_leak = Q_g - V_g*Omega [m^3/s], >= 0
float64 accumulator_gas_volume        # [m^3]
bool cavitation                       # a chamber reached vapour pressure this step
bool relief_valve_open                # a pressure-relief valve is open
bool rotor_overrun                    # rotor freewheels faster than the pump flow drives it

# Machine and pump (Eq. 2.6, 5.19)
float64 pump_speed          # Omega, mechanical rotor speed [rad/s], >= 0
float64 pump_speed_estimate # Hall-latch estimate after the 50 Hz low-pass [rad/s]
float64 electrical_angle    # theta_e = p*theta_m, wrapped to [0, 2*pi) [rad]
float64 torque_hydraulic    # V_g*dP_g [N*m]
float64 torque_machine      # T_m = 3/2*K_e*i_q, braking torque on the rotor [N*m], + opposes rotation
float64 torque_loss         # T_loss = V_g*dP_g - T_m - J*dOmega/dt (Eq. 6.10) [N*m]
float64 current_d           # i_d [A]
float64 current_q           # i_q [A], + braking (generating)
float64 current_d_ref       # i_d,ref [A]
float64 current_q_ref       # i_q,ref = c_eq*Omega, saturated at 40 A [A]
float64 voltage_d           # v_d applied [V]
float64 voltage_q           # v_q applied [V]
float64 voltage_d_ref       # PI output before the SVM voltage limit [V]
float64 voltage_q_ref       # PI output before the SVM voltage limit [V]
float64 dc_bus_voltage      # V_dc [V]
float64 dc_bus_current      # I_dc [A], + into the battery (charging)
bool regenerative           # operating point is inside the regenerative region (Fig. 2.9)
bool voltage_limited        # |v_dq| reached V_dc/sqrt(3)
bool current_limited        # i_q,ref was saturated

# Powers (Eq. 2.16-2.19, 6.1-6.8) [W]
float64 power_damper        # P_d = F*v at the piston, + absorbed
float64 power_hydraulic     # P_h = dP_g*Q_g
float64 power_pump_mechanical  # P_m = V_g*dP_g*Omega
float64 power_electromagnetic  # P_em = 3/2*K_e*i_q*Omega
float64 power_dc            # P_dc = V_dc*I_dc, + charging
float64 power_loss_valves   # check valves, orifices, relief valves
float64 power_loss_friction # piston friction
float64 power_loss_leakage  # dP_g*Q_leak
float64 power_loss_pump_torque  # T_loss*Omega
float64 power_loss_copper   # 3/2*R*(i_d^2 + i_q^2)
float64 power_loss_inverter_conduction
float64 power_loss_inverter_switching
float64 power_loss_control_supply
float64 power_load          # dissipated in the dissipative load / shunt / diode-bridge resistor

# Efficiencies (fractions)
float64 eta_v               # volumetric V_g*Omega/Q_g
float64 eta_hm              # hydro-mechanical T_m/(V_g*dP_g)
float64 eta_e               # electrical P_dc/(T_m*Omega)
float64 eta_t               # total P_dc/(dP_g*Q_g)

# Thermal (Table 4.2) [degC]
float64 temperature_winding
float64 temperature_magnet
float64 temperature_housing

# Cumulative energies since start [J]
float64 energy_damper       # integral of P_d
float64 energy_dc           # integral of P_dc (+ to battery)
float64 energy_losses       # integral of every loss term
float64 energy_load         # integral of power_load

# Faults
uint32 fault_flags          # bit (1 << Fault.code) set for every active fault
