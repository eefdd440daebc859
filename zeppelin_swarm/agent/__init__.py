"""What one agent is, shared by the simulators (:mod:`zeppelin_swarm.sim`) and the nodes
(:mod:`zeppelin_swarm.nodes`):

- :mod:`~zeppelin_swarm.agent.design` — its follower design (law (6), observer gain) and the
  vehicle model a plant simulates;
- :mod:`~zeppelin_swarm.agent.planning` — its planning composition (navigation functions, PSO
  planners, the Section 4.4 :class:`~zeppelin_swarm.planning.cycle.CycleMachine`);
- :mod:`~zeppelin_swarm.agent.tracking` — reference tracking and the brake/hold policy of a
  stale reference.
"""
