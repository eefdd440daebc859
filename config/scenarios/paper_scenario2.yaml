# Scenario 2 of Section 5 (Fig. 4): a wall with a corridor 0.65 m wide and 1.2 m long, too
# narrow for the square (0.6 m + 2 agent radii = 0.8 m) but wide enough for the line (0.2 m);
# square -> line -> square.
kind: mission
area: {min: [0.0, 0.0], max: [6.0, 5.0]}
resolution: 0.05
obstacles:
  - {box: {min: [2.4, 0.0], max: [3.6, 2.175]}}
  - {box: {min: [2.4, 2.825], max: [3.6, 5.0]}}
  - {polygon: [[0.4, 3.6], [1.2, 3.4], [0.9, 4.3]]}
  - {box: {min: [5.2, 2.9], max: [6.0, 3.3]}}
targets: [[1.5, 2.5], [4.6, 2.5], [4.8, 4.0], [4.8, 1.0]]
target_radius: 0.2
limits: {v_max: 2.0, a_max: 2.0, j_max: 1.0}
agent_radius: 0.1
sensing_radius: 2.0
formations:
  - {name: square, offsets: [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]}
  # slots ordered so that square -> line moves no agent across another (1, 4 left; 2, 3 right)
  - {name: line, offsets: [[-0.45, 0.0], [0.15, 0.0], [0.45, 0.0], [-0.15, 0.0]]}
agents: [{id: 1, start: [0.5, 0.5]}, {id: 2, start: [1.1, 0.5]},
         {id: 3, start: [1.1, 1.1]}, {id: 4, start: [0.5, 1.1]}]
graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 4], [4, 1]]}
# 100 Hz control (a Crazyflie's setpoint rate): the low-gain loop (eps = 0.1) is far slower, the
# mission simulator flies both scenarios alike at 100 and 200 Hz (same targets and template
# sequence; min clearance 0.207 / 0.207 m and 0.231 / 0.230 m), and 12 processes at 100 Hz
# leave the planners CPU on 2 cores.
# mu, the gain of observer (5) (fed the reference directly: any mu > 0 is Hurwitz), sets the
# slot error, not eps: Scenario 2's p95 slot error is 0.116 m at mu = 2 (eps 0.03-0.1 alike,
# eps 0.3 worse), 0.044 m at 4, 0.022 m at 8 -- inside the 5 cm tracking margin below
control: {epsilon: 0.1, mu: 8.0, rate_hz: 100}
# the virtual leader is planned well inside the vehicle limits (Assumption 4), so the low-gain
# followers (eps = 0.1) keep authority to correct their tracking error; a_max/j_max this low make
# the leader turn slowly
# (docs/planning.md, 'Safety margin': min clearance 0.12 -> 0.195 m in Scenario 1)
planner: {rate_hz: 4, formation_rate_hz: 2, horizon_s: 2.0, particles: 20, iterations: 20, seed: 0,
          leader_limits: {v_max: 0.6, a_max: 0.35, j_max: 0.22}}
sim: {duration: 60.0, settle_s: 2.0}
