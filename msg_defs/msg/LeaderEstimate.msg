# Follower i's estimate eta_i of the leader state, observer (5), sent to its out-neighbours.
std_msgs/Header header                    # stamp: the time at which eta holds
uint32 agent_id
float64[] eta                             # (s)
bool leader_path                          # the estimate rests on a live path from the leader
builtin_interfaces/Time leader_stamp      # newest leader sample this estimate rests on
