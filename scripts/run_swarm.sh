#!/usr/bin/env bash
# Start a whole consensus swarm on this host: the leader and, for every follower of the
# scenario, scripts/run_agent.sh ID (follower + plant), all separate OS processes.
#
#   scripts/run_swarm.sh SCENARIO [name:=value | node:name:=value ...]
#
# Arguments after SCENARIO go to every agent (see run_agent.sh); leader:name:=value to the leader.
# Every process runs on one host, so ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST here
# (unicast discovery on loopback) unless it is already set; ROS_DOMAIN_ID is used as set.
# Ctrl-C stops every node with SIGINT and waits for them; the exit status is 0 when all exit 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ]; then
    echo "usage: $0 SCENARIO [name:=value | follower:name:=value | plant:name:=value | leader:name:=value ...]" >&2
    exit 2
fi
SCENARIO=$1; shift
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
PY="$ROOT/.venv/bin/python"; [ -x "$PY" ] || PY=python3
PARAMS_FILE="${ZEPPELIN_PARAMS:-$ROOT/config/swarm.yaml}"

# Follower ids from the scenario itself (its parser reports a bad file in one line, exit 2).
ids=$("$PY" -m zeppelin_swarm.nodes.scenario_ids "$SCENARIO")

leader_args=(); agent_args=()
for arg in "$@"; do
    case "$arg" in
        leader:*) leader_args+=(-p "${arg#leader:}") ;;
        *) agent_args+=("$arg") ;;
    esac
done
set -m   # each child in its own process group; this script forwards Ctrl-C to all of them
source "$ROOT/scripts/_nodes.sh"
# shellcheck disable=SC2046  # word splitting of the command is intended
start_child $(node_cmd leader) --ros-args --params-file "$PARAMS_FILE" -p scenario:="$SCENARIO" \
    "${leader_args[@]}"
for id in $ids; do
    start_child "$ROOT/scripts/run_agent.sh" "$id" scenario:="$SCENARIO" "${agent_args[@]}"
done
echo "run_swarm: leader and agents $(echo $ids) started (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}); Ctrl-C stops them" >&2
status=0
wait_children || status=$?
exit "$status"
