#!/usr/bin/env bash
# Start one agent: its follower and its plant, each a separate OS process, in namespace /uavID.
#
#   scripts/run_agent.sh ID [--link plant|MAVLINK_URL|CRAZYFLIE_URI] [name:=value | node:name:=value ...]
#
# --link chooses the vehicle: plant (default, the simulated plant), a MAVLink URL such as
# udpin:0.0.0.0:14540 or a Crazyflie URI such as radio://0/80/2M/E7E7E7E701; with a link the
# bridge node replaces the plant (bridge:name:=value goes to it only; docs/vehicles.md).
#
# name:=value goes to both nodes as `-p name:=value`; follower:name:=value or plant:name:=value
# to that node only. Parameters come first from $ZEPPELIN_PARAMS (default config/swarm.yaml),
# then agent_id:=ID, then the arguments. With `ros2` on PATH the nodes start with
# `ros2 run zeppelin_swarm <node>`, otherwise with the package's console scripts.
# Ctrl-C (SIGINT) or SIGTERM stops both nodes cleanly; the exit status is 0 when both exit 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ] || ! [[ "$1" =~ ^[1-9][0-9]*$ ]]; then
    echo "usage: $0 ID [name:=value | follower:name:=value | plant:name:=value ...]" >&2
    exit 2
fi
ID=$1; shift
PARAMS_FILE="${ZEPPELIN_PARAMS:-$ROOT/config/swarm.yaml}"
VEHICLE=plant LINK=plant
if [ "${1:-}" = "--link" ]; then
    [ $# -ge 2 ] || { echo "$0: --link needs plant, a MAVLink URL or a Crazyflie URI" >&2; exit 2; }
    LINK=$2; shift 2
    [ "$LINK" = plant ] || VEHICLE=bridge
fi
NODES=(follower "$VEHICLE")

declare -A extra=([follower]="" [plant]="" [bridge]="")
[ "$VEHICLE" = bridge ] && extra[bridge]=" -p link:=$LINK"
for arg in "$@"; do
    case "$arg" in
        follower:*|plant:*|bridge:*) extra[${arg%%:*}]+=" -p ${arg#*:}" ;;
        *:=*) for n in "${NODES[@]}"; do extra[$n]+=" -p $arg"; done ;;
        *) echo "$0: expected name:=value or node:name:=value, got '$arg'" >&2; exit 2 ;;
    esac
done

set -m   # each node in its own process group: Ctrl-C reaches this script, which forwards it
source "$ROOT/scripts/_nodes.sh"
for n in "${NODES[@]}"; do
    # shellcheck disable=SC2086  # word splitting of the command and the -p list is intended
    start_child $(node_cmd "$n") --ros-args -r __ns:=/uav"$ID" --params-file "$PARAMS_FILE" \
        -p agent_id:="$ID" ${extra[$n]}
done
status=0
wait_children || status=$?
exit "$status"
