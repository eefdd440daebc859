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
uint32 target               # index of the mission target the proposer aims at (0 = the first)
string formation            # the template the proposer flies or switches to ("" individual)
bool joining                # the proposer's planner (re)started and has not joined the swarm
                            # yet: it proposes nothing of its own, and its peers stop for it
bool isolated               # the proposer heard no in-neighbour in this cycle's hyperplane
                            # rounds, so it hears no proposal either: it wins the agreement
bool failsafe               # the leader is the proposer's vehicle's failsafe brake less its
                            # slot offset (its follower died): it wins, the slots brake with it
