# Full-car state published by /road_vehicle. Arrays are indexed by CornerId
# (FL, FR, RL, RR). Heave and vertical positions + up, pitch + nose up,
# roll + left side up (as regen_suspension.physics.vehicle), all relative to static equilibrium.
std_msgs/Header header
uint64 step                 # lockstep step index k [-]
float64 dt                  # [s]
float64 speed               # forward speed [m/s]
float64 distance            # travelled distance [m]
float64 heave               # body CG vertical position [m]
float64 pitch               # [rad]
float64 roll                # [rad]
float64 heave_velocity      # [m/s]
float64 pitch_rate          # [rad/s]
float64 roll_rate           # [rad/s]
float64 heave_acceleration  # [m/s^2]
float64[4] body_position    # body vertical position above each corner [m]
float64[4] body_acceleration  # [m/s^2]
float64[4] hub_position     # unsprung mass vertical position [m]
float64[4] hub_velocity     # [m/s]
float64[4] hub_acceleration # [m/s^2]
float64[4] road_height      # road under each tyre [m]
float64[4] stroke           # damper stroke [m], + extension
float64[4] stroke_velocity  # [m/s], + extension
float64[4] damper_force     # step-mean damper force applied over the last step [N], + resists extension
float64[4] spring_force     # dynamic spring force [N], + resists extension
float64[4] tyre_force       # dynamic tyre force over static [N], + pushing up; static + dynamic >= 0
bool[4] tyre_contact        # false while the tyre is off the road
bool[4] corner_failsafe     # true while the corner is replaced by fail-safe loss damping
float64 real_time_factor    # sim time advanced per wall-clock second [-]
