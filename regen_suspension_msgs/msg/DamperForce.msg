# Reply of a corner to CornerExcitation step k (one per excitation).
# Sign convention: force > 0 resists extension (F = c*v for a linear damper with
# v = stroke velocity > 0 in extension); it pulls body down and hub up.
std_msgs/Header header   # stamp: sim time t_k of the excitation answered
CornerId corner
uint64 step              # echo of CornerExcitation.step [-]
float64 force            # damper force at the piston over step k [N], + resists extension
float64 force_slope      # local slope dF/dv at the operating point [N*s/m], >= 0 for a passive damper
float64 power_damper     # mechanical power absorbed P_d = F*v [W], + into the damper
float64 power_dc         # electrical power to the 48 V bus P_dc [W], + charging
ControlState control_state  # state the step was computed in
bool failsafe            # true if only passive loss damping acted (bridge off)
