# An agent's own planned trajectory (transition or individual MPC), for peers' constraint (25).
std_msgs/Header header
uint32 agent_id
uint32 cycle
builtin_interfaces/Time start_time
float64[] start             # [p, v, a] blocks at start_time, D each
JerkSegment[] segments
