# The planner-cycle bench map (issue 11 done-when: 8 m x 6 m, 8 obstacles): the clutter
# layout's draw with its obstacle count fixed at 8 (numpy rng [8, 8, 11], attempt 1),
# feasible: a 0.15 m disc connects the start and both targets, least target room 0.70 m;
# the paper's settings (zeppelin_swarm.tools.maps_cli.PAPER_SETTINGS).
kind: mission
resolution: 0.05
target_radius: 0.2
limits: {v_max: 2.0, a_max: 2.0, j_max: 1.0}
agent_radius: 0.1
sensing_radius: 2.0
formations:
- name: square
  offsets:
  - [-0.3, -0.3]
  - [0.3, -0.3]
  - [0.3, 0.3]
  - [-0.3, 0.3]
- name: line
  offsets:
  - [-0.45, 0.0]
  - [0.15, 0.0]
  - [0.45, 0.0]
  - [-0.15, 0.0]
graph:
  edges:
  - [0, 1]
  - [1, 2]
  - [2, 3]
  - [3, 4]
  - [4, 1]
control: {epsilon: 0.1, mu: 8.0, rate_hz: 100}
planner: {rate_hz: 4, formation_rate_hz: 2, horizon_s: 2.0, particles: 20, iterations: 20, seed: 0}
sim: {duration: 60.0, settle_s: 2.0}
area:
  min: [0.0, 0.0]
  max: [8.0, 6.0]
obstacles:
- polygon:
  - [2.804, 1.74]
  - [3.366, 1.666]
  - [3.11, 2.254]
- polygon:
  - [3.466, 3.737]
  - [2.387, 3.042]
  - [3.394, 2.69]
- polygon:
  - [2.91, 4.737]
  - [4.197, 4.975]
  - [3.444, 5.922]
- polygon:
  - [4.135, 3.368]
  - [3.494, 3.566]
  - [3.582, 2.884]
- polygon:
  - [7.923, 2.724]
  - [7.079, 2.751]
  - [7.538, 2.008]
- box:
    min: [2.993, 2.162]
    max: [3.806, 2.969]
- polygon:
  - [4.419, 2.311]
  - [5.042, 1.466]
  - [5.271, 2.488]
- box:
    min: [2.999, 4.683]
    max: [4.106, 5.687]
targets:
- [5.937, 1.086]
- [3.282, 0.703]
agents:
- id: 1
  start: [0.628, 4.409]
- id: 2
  start: [1.228, 4.409]
- id: 3
  start: [1.228, 5.009]
- id: 4
  start: [0.628, 5.009]
