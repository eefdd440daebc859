# Node parameters of a consensus swarm, in the ROS 2 parameter-file format
# (`--params-file config/swarm.yaml`; scripts/run_agent.sh and run_swarm.sh pass it).
# `/**` holds what every node shares; `/<namespace>/<node>` what one node of one agent sets.
# Precedence is rcl's: a `-p name:=value` on the command line joins this file's `/**` section,
# so it overrides `/**` but NOT a value set in a node's own section below (that section comes
# later). Hence the node sections set nothing the scripts pass with -p (rate_hz, timeouts): the
# values in comments are the nodes' defaults.
# Every node declares `scenario` and reads the leader (1), its follower model (2), the graph,
# epsilon and mu from that one file, the same file `zeppelin-swarm simulate` reads. A relative
# path is taken from the working directory (after `colcon build` use the installed
# share/zeppelin_swarm/config/scenarios/... or an absolute path).
# Parameter reference: docs/nodes.md.
/**:
  ros__parameters:
    scenario: config/scenarios/hetero4.yaml
    frame_id: world

/leader:
  ros__parameters:
    frame_id: world
    # rate_hz: 200.0            # leader_state publication [Hz]

/uav1/follower:
  ros__parameters:
    agent_id: 1                 # follower id in the scenario (0 = from the namespace /uavN)
    # rate_hz: 200.0            # observer (5) + law (6) [Hz]
    # neighbor_timeout: 0.25    # [s] older in-neighbour estimates leave the sum of (5)
    # leader_timeout: 1.0       # [s] no leader sample this recent on any path -> hold
    # state_timeout: 0.25       # [s] no command while the own state is older
/uav1/plant:
  ros__parameters:
    agent_id: 1
    # rate_hz: 400.0            # integration of (2) and state publication [Hz]
    # command_timeout: 0.25     # [s] older commands count as zero input

/uav2/follower:
  ros__parameters: {agent_id: 2}
/uav2/plant:
  ros__parameters: {agent_id: 2}
/uav3/follower:
  ros__parameters: {agent_id: 3}
/uav3/plant:
  ros__parameters: {agent_id: 3}
/uav4/follower:
  ros__parameters: {agent_id: 4}
/uav4/plant:
  ros__parameters: {agent_id: 4}
