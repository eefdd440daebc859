# hetero4 flown by vehicles: the same leader, graph and gains, with four UAVs (19) (one axis).
# Leader (1): harmonic oscillator at 0.5 rad/s, y_0 = -Q w = w_1 = cos(0.5 t) [m].
# Followers (19), D = 1: x_i = [p, v] (east), actuator s_i = acceleration, input u_i = jerk;
# Section 5 limits p = 2 m/s^2, r = 1 m/s^3. Only (19) can be flown through the bridge, so this
# is the consensus scenario of the multi-process tests with bridges and MAVLink stand-ins
# (test/test_vehicle_consensus.py). The simulator converges to max |e| < 3e-3 by t = 15 s.
# Graph: 0 -> 1, 1 -> 2 -> 3 -> 1 (a cycle), 1 -> 4, 3 -> 4 (as hetero4).
kind: consensus
name: uav4
leader: {S: [[0, 0.5], [-0.5, 0]], Q: [[-1, 0]], w0: [1.0, 0.0]}
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [0.5, 0.0], s0: [0.0]}
  - {id: 2, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-0.5, 0.0], s0: [0.0]}
  - {id: 3, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [0.0, 0.0], s0: [0.0]}
  - {id: 4, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [1.5, 0.0], s0: [0.0]}
graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 1], [1, 4], [3, 4]]}
actuator: {position_limit: 2.0, rate_limit: 1.0}
control: {epsilon: 0.5, mu: auto, observer_rate: 1.0}
sim: {duration: 25.0, dt: 0.001, tail: 5.0, tolerance: 0.01}
