# Algorithm 2: the halfspaces {x : n . x <= b} an agent has not sent before in this cycle.
std_msgs/Header header
uint32 agent_id
uint32 cycle                # planner cycle number, counted from the shared clock epoch
uint32 round                # communication round k = 0 .. d-1
uint32 dimension            # D, the length of one normal
float64[] normals           # k x D, row-major
float64[] offsets           # k
