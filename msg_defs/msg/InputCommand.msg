# Control input u_i of law (6) for one follower, before the rate saturation sigma_r of (2).
# UAV model (19): u = jerk (m/s^3), ENU.
uint8 MODE_TRACK=0          # law (6) tracking the leader (or the formation reference)
uint8 MODE_HOLD=1           # no path to the leader or stale reference: bring the vehicle to rest

std_msgs/Header header
uint32 agent_id
float64[] input             # u_i (q_i)
uint8 mode
