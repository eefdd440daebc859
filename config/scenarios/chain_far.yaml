# Theorem 1 is semi-global, and the eps search should answer "which eps converges from here?".
# Three double-integrator followers on a chain 0 -> 1 -> 2 -> 3 start 5, 10 and 15 m from a
# leader oscillating at 0.5 rad/s with amplitude 1 m (y_0 = cos(0.5 t)), so the leader demands
# up to |Gamma w| = 0.25 of the position limit p = 0.5 and |Gamma S w| = 0.125 of the rate
# limit r = 0.3 (Assumption 4 margins delta_p = 0.25, delta_r = 0.175). Every start may be off
# by 0.5 (m, m/s) (initial_set). eps = 0.1 diverges; 0.03 and 0.01 converge, but late: the
# low-gain condition of the proof holds only long after the observer has converged.
kind: consensus
name: chain_far
leader: {S: [[0, 0.5], [-0.5, 0]], Q: [[-1, 0]], w0: [1.0, 0.0]}
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-5.0, 0.0]}
  - {id: 2, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-10.0, 0.0]}
  - {id: 3, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-15.0, 0.0]}
graph: {edges: [[0, 1], [1, 2], [2, 3]]}
actuator: {position_limit: 0.5, rate_limit: 0.3}
control:
  epsilon: auto
  mu: auto
  initial_set: {x: 0.5, s: 0.0, seed: 0}
sim: {duration: 300.0, dt: 0.002, tail: 5.0, tolerance: 0.01}
