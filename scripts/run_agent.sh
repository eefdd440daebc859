#!/usr/bin/env bash
# Start one agent, each node a separate OS process in namespace /uavID: its vehicle (the
# simulated plant, or a bridge to a real one), its follower and, for a kind: mission file, its
# planner. With --container the vehicle and the follower run as one process instead (the
# `container` node: one spin loop, messages between them handed over without serialisation on
# the DDS backend); a mission's planner stays a process of its own: composed with them, its
# cycle (tens of ms of PSO in one callback) held their 100 Hz loop up to 90 ms (docs/nodes.md).
#
#   scripts/run_agent.sh ID SCENARIO [--link plant|MAVLINK_URL|CRAZYFLIE_URI] [--container] [name:=value | node:name:=value ...]
#
# SCENARIO is a consensus or mission file (the form `scenario:=FILE` among the arguments also
# works). --link chooses the vehicle: plant (default, the simulated plant), a MAVLink URL such
# as udpin:0.0.0.0:14540 or a Crazyflie URI such as radio://0/80/2M/E7E7E7E701; with a link the
# bridge node replaces the plant (docs/vehicles.md).
#
# name:=value goes to every node as `-p name:=value`; follower:, plant:, bridge: or
# planner:name:=value to that node only. Parameters come first from $ZEPPELIN_PARAMS (default
# config/swarm.yaml), then agent_id:=ID and scenario:=SCENARIO (and, for a mission, the
# mission's control.rate_hz as the follower's and plant's rate_hz), then the arguments. With
# `ros2` on PATH the nodes start with `ros2 run zeppelin_swarm <node>`, otherwise with the
# package's console scripts. $ZEPPELIN_BACKEND (dds or rclpy) chooses the middleware of the
# nodes (default: rclpy when it imports).
#
# The planners of a mission agree on its start on the latched topic /mission_starts (docs/nodes.md,
# "Mission start"): agents started by hand, on one machine or many, in any order, fly together
# once every agent runs.
# Ctrl-C (SIGINT) or SIGTERM stops every node cleanly; the exit status is 0 when all exit 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage="usage: $0 ID SCENARIO [--link plant|URL|URI] [--container] [name:=value | follower:name:=value | plant:name:=value | planner:name:=value ...]"
if [ $# -lt 1 ] || ! [[ "$1" =~ ^[1-9][0-9]*$ ]]; then
    echo "$usage" >&2
    exit 2
fi
ID=$1; shift
SCENARIO=""
if [ $# -ge 1 ] && [ "${1#--}" = "$1" ] && [ "${1%%:=*}" = "$1" ]; then
    SCENARIO=$1; shift
fi
PARAMS_FILE="${ZEPPELIN_PARAMS:-$ROOT/config/swarm.yaml}"
VEHICLE=plant LINK=plant CONTAINER=""
while [ $# -ge 1 ]; do
    case "$1" in
        --link)
            [ $# -ge 2 ] || { echo "$0: --link needs plant, a MAVLink URL or a Crazyflie URI" >&2; exit 2; }
            LINK=$2; shift 2
            [ "$LINK" = plant ] || VEHICLE=bridge ;;
        --container) CONTAINER=1; shift ;;
        *) break ;;
    esac
done
args=()
for arg in "$@"; do
    case "$arg" in
        scenario:=*) SCENARIO=${arg#scenario:=} ;;
        *:=*) args+=("$arg") ;;
        *) echo "$0: expected name:=value or node:name:=value, got '$arg'" >&2; exit 2 ;;
    esac
done
[ -n "$SCENARIO" ] || { echo "$0: no SCENARIO given"$'\n'"$usage" >&2; exit 2; }

# The scenario's kind, control rate and agent ids (its parser reports a bad file, exit 2).
PY="$ROOT/.venv/bin/python"; [ -x "$PY" ] || PY=python3
desc=$("$PY" -m zeppelin_swarm.nodes.scenario_ids --describe "$SCENARIO") || exit 2
read -r KIND RATE IDS <<<"$desc"
if ! [[ " $IDS " == *" $ID "* ]]; then
    echo "$0: agent $ID is not in $SCENARIO (agents: $IDS)" >&2
    exit 2
fi
NODES=("$VEHICLE" follower)
[ "$KIND" = mission ] && NODES+=(planner)

declare -A extra=([follower]="" [plant]="" [bridge]="" [planner]="")
[ "$VEHICLE" = bridge ] && extra[bridge]=" -p link:=$LINK"
if [ "$KIND" = mission ]; then
    extra[follower]+=" -p rate_hz:=$RATE"
    extra[plant]+=" -p rate_hz:=$RATE"
fi
for arg in "${args[@]}"; do
    case "$arg" in
        follower:*|plant:*|bridge:*|planner:*) extra[${arg%%:*}]+=" -p ${arg#*:}" ;;
        *) for n in "${NODES[@]}"; do extra[$n]+=" -p $arg"; done ;;
    esac
done

set -m   # each node in its own process group: Ctrl-C reaches this script, which forwards it
source "$ROOT/scripts/_nodes.sh"
common=(--ros-args -r __ns:=/uav"$ID" --params-file "$PARAMS_FILE" -p agent_id:="$ID"
        -p scenario:="$SCENARIO")
if [ -n "$CONTAINER" ]; then
    each=()
    # shellcheck disable=SC2206  # word splitting of the -p list is intended
    for n in "$VEHICLE" follower; do each+=(--node "$n" --ros-args ${extra[$n]}); done
    # shellcheck disable=SC2046
    start_child $(node_cmd container) "${common[@]}" "${each[@]}"
    if [ "$KIND" = mission ]; then
        # shellcheck disable=SC2086  # word splitting of the command and the -p list is intended
        start_child $(node_cmd planner) "${common[@]}" ${extra[planner]}
    fi
else
    for n in "${NODES[@]}"; do
        # shellcheck disable=SC2086  # word splitting of the command and the -p list is intended
        start_child $(node_cmd "$n") "${common[@]}" ${extra[$n]}
    done
fi
status=0
wait_children || status=$?
exit "$status"
