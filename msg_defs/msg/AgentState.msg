# State of one follower, (2): plant state x_i, actuator state s_i and output y_i = C_i x_i.
# UAV model (19) in D = 2 or 3 axes: state = [p (m), v (m/s)] axis by axis blocks
# (p_x, p_y[, p_z], v_x, v_y[, v_z]), actuator = a (m/s^2), output = p (m); frame ENU (REP 103).
std_msgs/Header header      # stamp: measurement time; frame_id: world frame, e.g. "world"
uint32 agent_id
float64[] state             # x_i (n_i)
float64[] actuator          # s_i (q_i), the actuator state as the vehicle reports it
float64[] output            # y_i (m)
bool stale                  # true when the vehicle link is lost; followers hold on stale state
