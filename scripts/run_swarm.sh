#!/usr/bin/env bash
# Start a whole swarm on this host, every node a separate OS process: for every agent of the
# scenario scripts/run_agent.sh ID SCENARIO (vehicle + follower, + planner for a mission file),
# the leader for a consensus file, and optionally an MCAP recorder.
#
#   scripts/run_swarm.sh SCENARIO [--record FILE.mcap] [--container] [name:=value | node:name:=value ...]
#
# Arguments after SCENARIO go to every agent (see run_agent.sh); leader:name:=value to the
# leader. --record FILE.mcap starts `zeppelin-swarm record -o FILE.mcap --scenario SCENARIO`
# (every topic, and the scenario for `zeppelin-swarm plot`) first.
# --container runs each agent's vehicle and follower as one process, its planner apart
# (run_agent.sh --container).
# With `ros2` on PATH every node starts with `ros2 run zeppelin_swarm <node>`.
# Every process runs on one host, so ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST here
# (unicast discovery on loopback) unless it is already set; ROS_DOMAIN_ID is used as set.
# Ctrl-C stops every node with SIGINT and waits for them; the exit status is 0 when all exit 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ]; then
    echo "usage: $0 SCENARIO [--record FILE.mcap] [--container] [name:=value | follower:name:=value | plant:name:=value | planner:name:=value | leader:name:=value ...]" >&2
    exit 2
fi
SCENARIO=$1; shift
RECORD="" CONTAINER=()
while [ $# -ge 1 ]; do
    case "$1" in
        --record)
            [ $# -ge 2 ] || { echo "$0: --record needs FILE.mcap" >&2; exit 2; }
            RECORD=$2; shift 2 ;;
        --container) CONTAINER=(--container); shift ;;
        *) break ;;
    esac
done
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
PY="$ROOT/.venv/bin/python"; [ -x "$PY" ] || PY=python3
PARAMS_FILE="${ZEPPELIN_PARAMS:-$ROOT/config/swarm.yaml}"

# Kind and agent ids from the scenario itself (its parser reports a bad file in one line, exit 2).
desc=$("$PY" -m zeppelin_swarm.nodes.scenario_ids --describe "$SCENARIO") || exit 2
read -r KIND _ IDS <<<"$desc"

leader_args=(); agent_args=()
for arg in "$@"; do
    case "$arg" in
        leader:*) leader_args+=(-p "${arg#leader:}") ;;
        *) agent_args+=("$arg") ;;
    esac
done
set -m   # each child in its own process group; this script forwards Ctrl-C to all of them
source "$ROOT/scripts/_nodes.sh"
if [ -n "$RECORD" ]; then
    # shellcheck disable=SC2046  # word splitting of the command is intended
    start_child $(node_cmd zeppelin-swarm) record -o "$RECORD" --scenario "$SCENARIO"
fi
started="agents $IDS"
if [ "$KIND" = consensus ]; then
    # shellcheck disable=SC2046
    start_child $(node_cmd leader) --ros-args --params-file "$PARAMS_FILE" -p scenario:="$SCENARIO" \
        "${leader_args[@]}"
    started="leader and $started"
fi
for id in $IDS; do
    start_child "$ROOT/scripts/run_agent.sh" "$id" "$SCENARIO" "${CONTAINER[@]}" "${agent_args[@]}"
done
echo "run_swarm: $started started (${KIND}${CONTAINER:+, vehicle and follower of each agent in one process}, ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}${RECORD:+, recording to $RECORD}); Ctrl-C stops them" >&2
status=0
wait_children || status=$?
exit "$status"
