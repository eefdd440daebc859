# An agent's PSO proposal for the virtual-leader trajectory of one cycle (Section 4.4, step 3).
std_msgs/Header header
uint32 agent_id
uint32 cycle
uint32 round
float64 cost                # PSO cost; the minimum (ties: lowest agent_id) is agreed
bool feasible
bool stop                   # a swarm-wide stop (the proposer lost a peer): wins the agreement
float64[] start             # w(t0) of (18): [p, v, a, j] blocks, D each
JerkSegment[] segments
