# Lockstep excitation from /road_vehicle to one corner for vehicle step k.
# Sign convention: stroke and stroke velocity are positive in extension
# (rebound: body moving away from hub); accelerations are positive upwards.
std_msgs/Header header   # stamp: sim time t_k of the state sent; frame_id: corner name
CornerId corner          # which corner this excitation is for
uint64 step              # lockstep step index k [-]; the reply echoes it
float64 dt               # step length t_{k+1} - t_k [s]
float64 stroke           # damper stroke x_p = (z_body - z_hub) - static [m], + extension
float64 stroke_velocity  # v_p = d(stroke)/dt [m/s], + extension
float64 hub_acceleration   # unsprung (hub) vertical acceleration [m/s^2], + up
float64 body_acceleration  # sprung-mass vertical acceleration above this corner [m/s^2], + up
float64 road_height      # road profile height under the tyre [m], + up
float64 vehicle_speed    # forward speed [m/s]
