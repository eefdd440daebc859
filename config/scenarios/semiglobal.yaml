# Theorem 1 is semi-global: the farther the followers start, the smaller eps must be.
# The UAV chain (18)/(19) of uav_chain.yaml, but follower 3 starts 40 m behind the leader and
# every start may be off by up to 0.5 m and 0.2 m/s (initial_set). With eps = 0.1 (Section 5)
# follower 3 winds up its saturated actuator and diverges; `epsilon: auto` finds the largest eps
# on the grid for which every corner of the set converges ('zeppelin-swarm tune' shows why the
# larger ones fail).
kind: consensus
name: semiglobal
leader:
  S: [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]]
  Q: [[-1, 0, 0, 0]]
  w0: [0.0, 0.5, 0.0, 0.0]
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-0.6, 0.0]}
  - {id: 2, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [1.0, 0.0]}
  - {id: 3, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-40.0, 0.0]}
graph: {edges: [[0, 1], [1, 2], [0, 3], [2, 3]]}
actuator: {position_limit: 4.0, rate_limit: 1.0}   # an agile UAV: a_max = 4 m/s^2
control:
  epsilon: auto
  mu: 2.0
  initial_set: {x: 0.5, s: 0.0, max_corners: 4, seed: 0}
  epsilon_grid: [0.1, 0.05, 0.03, 0.02]
sim: {duration: 200.0, dt: 0.001, tail: 5.0, tolerance: 0.01}
