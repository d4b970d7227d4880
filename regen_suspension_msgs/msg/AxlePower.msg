# Power and energy of one axle ECU's two channels (thesis §6.3, Fig. 6.19).
uint8 FRONT=0
uint8 REAR=1

std_msgs/Header header
uint8 axle                 # FRONT or REAR
CornerId left              # corner on channel 1 (FL or RL)
CornerId right             # corner on channel 2 (FR or RR)
float64 power_left         # P_dc of the left corner [W], + charging
float64 power_right        # [W]
float64 power_sum          # left + right [W]
float64 energy_left        # cumulative [J]
float64 energy_right       # [J]
float64 energy_sum         # [J]
float64 power_damper_sum   # mechanical suspension power P_d of both corners [W]
float64 energy_damper_sum  # [J]
float64 eta_g              # energy_sum / energy_damper_sum [-], NaN before any input
ControlState state_left
ControlState state_right
bool dissipative_load      # corners switched to the dissipative load (battery full, §2.1.2)
uint32 fault_flags_left    # bit (1 << Fault.code) per active fault
uint32 fault_flags_right
