#!/usr/bin/env bash
# The main job. Sets up .venv first when missing; results go to results/.
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
mkdir -p results
zeppelin-swarm simulate config/scenarios/uav_chain.yaml --json --plot results/uav_chain.png \
    | tee results/uav_chain.json
