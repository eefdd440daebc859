# Four heterogeneous followers track an oscillating leader over a digraph with a cycle.
# Leader (1): harmonic oscillator at 0.5 rad/s, y_0 = -Q w = w_1 = cos(0.5 t).
# Followers (2): a double integrator, an undamped oscillator at 1 rad/s, a damped oscillator,
# and a three-state chain with a stable pole; follower 4 also has two actuator channels.
# Follower 3 must push against its spring: its demand |Gamma w| is about 1.8, so p = 2.5.
# Graph: 0 -> 1, 1 -> 2 -> 3 -> 1 (a cycle), 1 -> 4, 3 -> 4: not a tree (4 hears 1 and 3).
# Short enough (25 s) to fly as 9 processes (leader + 4 x (follower, plant)).
kind: consensus
name: hetero4
leader: {S: [[0, 0.5], [-0.5, 0]], Q: [[-1, 0]], w0: [1.0, 0.0]}
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [0.5, 0.0], s0: [0.0]}
  - {id: 2, A: [[0, 1], [-1, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-0.5, 0.2], s0: [0.1]}
  - {id: 3, A: [[0, 1], [-2, -1]], B: [[0], [1]], C: [[1, 0]], x0: [0.0, -0.3], s0: [0.0],
     position_limit: 2.5, rate_limit: 2.0}
  - {id: 4, A: [[0, 1, 0], [0, 0, 1], [0, 0, -1]], B: [[0, 0], [0, 1], [1, 0]], C: [[1, 0, 0]],
     x0: [1.5, 0.0, 0.0], s0: [0.0, 0.0]}
graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 1], [1, 4], [3, 4]]}
actuator: {position_limit: 1.0, rate_limit: 1.0}
control: {epsilon: 0.5, mu: auto, observer_rate: 1.0}
sim: {duration: 25.0, dt: 0.001, tail: 5.0, tolerance: 0.01}
