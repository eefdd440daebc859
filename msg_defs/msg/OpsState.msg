# Operational state of one vehicle (zeppelin_swarm.agent.ops), latched: published on every
# change and at a low rate while the height changes. /uavN/ops_state.
uint8 IDLE=0            # on the ground, disarmed, never flown
uint8 TAKING_OFF=1      # armed, climbing on the take-off primitive
uint8 FLYING=2          # armed at height, the follower drives it
uint8 LANDING=3         # armed, descending on the landing primitive
uint8 LANDED=4          # on the ground, disarmed
uint8 STOPPED=5         # emergency stop: setpoints cut (final)

std_msgs/Header header  # stamp: when this state holds (for STOPPED: when the stop was applied)
uint32 agent_id
uint8 state
bool armed
float64 height          # m above the take-off ground, ENU z
string message          # what happened last (the reason of a refusal is in the service reply)
