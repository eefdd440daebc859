# An agent's view of which template formations fit the common region at t0 + dt3.
std_msgs/Header header
uint32 agent_id
uint32 cycle
uint32 round
string current              # the template flown now ("" when flying individually)
bool[] fits                 # one per template, in priority order
