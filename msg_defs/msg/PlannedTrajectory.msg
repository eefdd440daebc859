# What an agent flies from start_time on, for peers' constraint (25): its own plan (own MPC of a
# transition or individual flight, a hold, a brake) or its slot along the agreed leader.
std_msgs/Header header
uint32 agent_id
uint32 cycle
builtin_interfaces/Time start_time
float64[] start             # [p, v, a] blocks at start_time, D each
JerkSegment[] segments
bool on_slot                # true: the agent's slot along the agreed leader (formation, or a
                            # switch's moving slot); false: its own plan, which the agents
                            # flying slots check theirs against (a slot path does not avoid it)
