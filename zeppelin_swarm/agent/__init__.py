"""What one agent is, shared by the simulators (:mod:`zeppelin_swarm.sim`) and the nodes
(:mod:`zeppelin_swarm.nodes`):

- :mod:`~zeppelin_swarm.agent.design` — its follower design (law (6), observer gain) and the
  vehicle model a plant simulates;
- :mod:`~zeppelin_swarm.agent.planning` — its planning composition,
  :class:`~zeppelin_swarm.agent.planning.PlanningAssembly` (navigation functions, the leader's
  and its own :class:`~zeppelin_swarm.planning.pso.TrajectoryPSO`, the Section 4.4
  :class:`~zeppelin_swarm.planning.cycle.CycleMachine`);
- :mod:`~zeppelin_swarm.agent.rounds` — the round scheduler of its cycles (and the in-process
  driver of many);
- :mod:`~zeppelin_swarm.agent.targets` — target sequencing;
- :mod:`~zeppelin_swarm.agent.tracking` — reference tracking and the brake/hold policy of a
  stale reference;
- :mod:`~zeppelin_swarm.agent.cycle_log` and :mod:`~zeppelin_swarm.agent.display` — the
  records a planner keeps of its cycles, and the paths and marker shapes people see.
"""
