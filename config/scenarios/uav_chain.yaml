# The paper's UAV case, Sections 4.1 and 5: virtual leader (18), followers (19), per axis.
# One axis: w = [p, v, a, j], x_i = [p, v], actuator s_i = a, input u_i = jerk.
# Section 5 limits: p = a_max = 2 m/s^2, r = j_max = 1 m/s^3; eps = 0.1 as in Section 5.
# The leader cruises at 0.5 m/s (constant velocity: Gamma w = a = 0, Gamma S w = j = 0).
kind: consensus
name: uav_chain
leader:
  S: [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]]
  Q: [[-1, 0, 0, 0]]                       # y_0 = -Q w = p_0
  w0: [0.0, 0.5, 0.0, 0.0]
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-0.6, 0.0], s0: [0.0]}
  - {id: 2, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-1.2, 0.0], s0: [0.0]}
  - {id: 3, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [0.6, 0.2], s0: [0.0]}
  - {id: 4, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [1.2, -0.2], s0: [0.0]}
graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 4]]}  # a chain: only follower 1 hears the leader
actuator: {position_limit: 2.0, rate_limit: 1.0}
control: {epsilon: 0.1, mu: 2.0}
sim: {duration: 60.0, dt: 0.001, tail: 5.0, tolerance: 0.01}
