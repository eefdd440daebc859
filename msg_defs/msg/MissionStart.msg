# The shared clock epoch of a mission: cycle c of every planner starts at epoch + c / planner rate.
# Published latched (reliable, transient local, keep last 1) on /mission_starts, once per sender:
# by every planner (agent_id = its id: its own proposal, the time it started) or by an operator
# (agent_id = 0, e.g. a start service). The epoch the swarm flies by is the earliest operator
# epoch when there is one, else the earliest proposal once every agent of the mission has sent
# its own (docs/nodes.md, "Mission start").
std_msgs/Header header
uint32 agent_id             # the sender: an agent id of the mission, or 0 for an operator
string mission              # name of the mission file (its stem); others' starts are ignored
builtin_interfaces/Time epoch
