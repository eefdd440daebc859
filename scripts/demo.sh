#!/usr/bin/env bash
# The main job: fly the paper's Scenario 2 (Fig. 4: square -> line through the corridor ->
# square) as a swarm of separate OS processes over DDS on loopback -- per agent a plant, a
# follower and a planner, plus a recorder -- then stop everything cleanly and leave in results/:
#   results/flight.mcap            every topic, MCAP (Foxglove, ros2 bag info/play open it)
#   results/scenario2.png          the mission simulator's plot, drawn from the recording
#   results/scenario2_metrics.json the mission simulator's JSON metrics, from the recording
#   results/logs/                  one log per process, planner timing (JSON lines)
# Fresh machine: sets up .venv first (scripts/_venv.sh). ROS_DOMAIN_ID defaults to 42 here.
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
mkdir -p results
SCENARIO="${1:-config/scenarios/paper_scenario2.yaml}"
status=0
# Progress lines while it flies, then the metrics as one JSON line, then a one-line summary.
zeppelin-swarm swarm "$SCENARIO" --out results --domain "${ROS_DOMAIN_ID:-42}" \
    --json results/scenario2_metrics.json --plot results/scenario2.png || status=$?
echo "results/: $(cd results && ls | tr '\n' ' ')"
exit "$status"
