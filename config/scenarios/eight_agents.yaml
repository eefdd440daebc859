# Eight agents (issue 17, item 3): Scenario 2's corridor (0.65 m wide, 1.2 m long) in a 9 m x
# 6 m area, flown as a 2 x 4 block (1.5 m x 0.5 m, too wide for the corridor) and a line of
# eight (2.1 m long, 0.2 m wide); block -> line -> block. Slots are numbered round the block
# and the line takes them in the same left-to-right order, so the switches move no agent across
# another.
# sensing_radius: a template fits only where all its agents' sensed areas overlap; the line of 8
# needs R >= 2.38 m (the loader checks it: planning.safety.sensing_shortfall), 3 m leaves room.
kind: mission
area: {min: [0.0, 0.0], max: [9.0, 6.0]}
resolution: 0.05
obstacles:
  - {box: {min: [3.9, 0.0], max: [5.1, 2.675]}}
  - {box: {min: [3.9, 3.325], max: [5.1, 6.0]}}
  - {polygon: [[0.6, 4.6], [1.4, 4.4], [1.1, 5.3]]}
targets: [[2.0, 3.0], [7.2, 3.0], [7.2, 4.8], [7.2, 1.2]]
target_radius: 0.2
limits: {v_max: 2.0, a_max: 2.0, j_max: 1.0}
agent_radius: 0.1
sensing_radius: 3.0
formations:
  - {name: block, offsets: [[-0.75, -0.25], [-0.25, -0.25], [0.25, -0.25], [0.75, -0.25],
                            [0.75, 0.25], [0.25, 0.25], [-0.25, 0.25], [-0.75, 0.25]]}
  - {name: line, offsets: [[-1.05, 0.0], [-0.45, 0.0], [0.15, 0.0], [0.75, 0.0],
                           [1.05, 0.0], [0.45, 0.0], [-0.15, 0.0], [-0.75, 0.0]]}
agents: [{id: 1, start: [0.5, 0.75]}, {id: 2, start: [1.0, 0.75]}, {id: 3, start: [1.5, 0.75]},
         {id: 4, start: [2.0, 0.75]}, {id: 5, start: [2.0, 1.25]}, {id: 6, start: [1.5, 1.25]},
         {id: 7, start: [1.0, 1.25]}, {id: 8, start: [0.5, 1.25]}]
# a ring both ways: diameter 4 among the followers (a one-way ring of 8 has 7, and the rounds
# of a cycle grow with it: 2 d, 3 d on formation cycles)
graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 8], [8, 1],
                [2, 1], [3, 2], [4, 3], [5, 4], [6, 5], [7, 6], [8, 7], [1, 8]]}
control: {epsilon: 0.1, mu: 8.0, rate_hz: 100}
planner: {rate_hz: 4, formation_rate_hz: 2, horizon_s: 2.0, particles: 20, iterations: 20, seed: 0}
sim: {duration: 60.0, settle_s: 2.0}
