"""The swarm's topics: the ROS type name of each (relative) topic name, written once.

Nodes, tools and tests look the type of a topic up here (``TYPES['state']``) rather than spell
``zeppelin_swarm_msgs/msg/AgentState`` themselves; the types are those of ``msg_defs/`` and of
the standard interfaces the DDS backend ships.
"""
__all__ = ['TYPES', 'QOS', 'SERVICES', 'MISSION_START', 'MISSION_PAUSED', 'SCENARIO_ATTACHMENT']

#: the recording's attachment holding the scenario flown (``record --scenario`` writes it,
#: ``plot`` reads it)
SCENARIO_ATTACHMENT = 'scenario.yaml'

#: relative topic name -> ROS type name (agents' topics under ``/uavN/``, the leader's at root).
TYPES = dict(
    state='zeppelin_swarm_msgs/msg/AgentState',
    command='zeppelin_swarm_msgs/msg/InputCommand',
    leader_state='zeppelin_swarm_msgs/msg/LeaderState',
    leader_estimate='zeppelin_swarm_msgs/msg/LeaderEstimate',
    reference='zeppelin_swarm_msgs/msg/Reference',
    hyperplanes='zeppelin_swarm_msgs/msg/Hyperplanes',
    leader_proposal='zeppelin_swarm_msgs/msg/LeaderProposal',
    formation_vote='zeppelin_swarm_msgs/msg/FormationVote',
    plan='zeppelin_swarm_msgs/msg/PlannedTrajectory',
    pose='geometry_msgs/msg/PoseStamped',
    plan_path='nav_msgs/msg/Path',
    leader_path='nav_msgs/msg/Path',
    markers='visualization_msgs/msg/MarkerArray',
    ops_state='zeppelin_swarm_msgs/msg/OpsState',          # latched (docs/operations.md)
    mission_start='builtin_interfaces/msg/Time',            # /mission_start, latched: the epoch
    mission_starts='zeppelin_swarm_msgs/msg/MissionStart',  # /mission_starts: agents' starts
    mission_paused='std_msgs/msg/Bool',                     # /mission_paused, latched
    ping='zeppelin_swarm_msgs/msg/LeaderState',             # the echo node's pair (ros/echo.py,
    pong='zeppelin_swarm_msgs/msg/LeaderEstimate',          # bench dds-latency)
)

#: the QoS profile (:mod:`.qos`) each topic is published with, where it is not ``default``
#: (``QOS.get(name, 'default')``; readers choose theirs, e.g. ``newest`` on ``state``)
QOS = dict(state='sensor', ops_state='latched', mission_start='latched',
           mission_starts='gathered', mission_paused='latched')

#: the swarm-wide mission topics (at the root)
MISSION_START, MISSION_PAUSED = '/mission_start', '/mission_paused'

#: service name -> ROS service type (per agent under ``/uavN/``, swarm-wide under ``/all/``)
SERVICES = dict(
    takeoff='zeppelin_swarm_msgs/srv/Takeoff',
    land='zeppelin_swarm_msgs/srv/Land',
    emergency_stop='std_srvs/srv/Trigger',
    start='std_srvs/srv/Trigger',
    pause='std_srvs/srv/Trigger',
    resume='std_srvs/srv/Trigger',
    abort='std_srvs/srv/Trigger',
)
