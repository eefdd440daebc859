# What a follower tracks, from its planner: law (6) on the shifted output (20) y_i - offset.
uint8 MODE_FORMATION=0      # track the agreed virtual leader with the formation offset
uint8 MODE_TRANSITION=1     # track the agent's own MPC plan to its slot (offset zero)
uint8 MODE_INDIVIDUAL=2     # track the agent's own MPC plan to the goal (offset zero)
uint8 MODE_HOLD=3           # come to rest

std_msgs/Header header
uint32 agent_id
uint32 cycle
uint8 mode
string formation            # template name ("" when none)
float64[] offset            # Delta p_i^f of (20), m, ENU
builtin_interfaces/Time start_time
float64[] start             # w(start_time) of (18): [p, v, a, j] blocks, D each
JerkSegment[] segments      # leader jerk after start_time
