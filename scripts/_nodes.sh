# Sourced by run_agent.sh and run_swarm.sh: how a node is started, and the children's stop.
#
# node_cmd NODE      prints the command that starts NODE (or the zeppelin-swarm command):
#                    `ros2 run zeppelin_swarm NODE` with ros2 on PATH, else the package's
#                    console script, else `$PY -m` (PY default python3).
# start_child CMD... runs CMD in the background in its own process group (the caller has
#                    `set -m`) and appends its pid to the array `pids`; nothing once stopping.
# wait_children      waits for every child; returns 0 when each exited 0 (else the last failing
#                    status).
# From the moment this file is sourced, SIGINT (Ctrl-C) and SIGTERM are forwarded, as received,
# to every child's process group (each node then exits 0 by itself).
# With ZEPPELIN_LINKS=1, sourcing it also puts the Cyclone timing for lossy links
# (zeppelin_swarm/ros/cyclonedds_links.xml, docs/middleware.md "Lossy links") first in
# CYCLONEDDS_URI, before any files of the user's, which win; either backend reads it there.

_links="file://$ROOT/zeppelin_swarm/ros/cyclonedds_links.xml"
if [ "${ZEPPELIN_LINKS:-}" = 1 ]; then
    case ",${CYCLONEDDS_URI:-}," in
        *",$_links,"*) ;;
        *) export CYCLONEDDS_URI="$_links${CYCLONEDDS_URI:+,$CYCLONEDDS_URI}" ;;
    esac
fi

node_cmd() {
    if command -v ros2 >/dev/null 2>&1; then
        echo ros2 run zeppelin_swarm "$1"
    elif [ -x "$ROOT/.venv/bin/$1" ]; then
        echo "$ROOT/.venv/bin/$1"
    elif [ "$1" = zeppelin-swarm ]; then
        echo "${PY:-python3}" -m zeppelin_swarm.cli
    else
        echo "${PY:-python3}" -m "zeppelin_swarm.nodes.$1"
    fi
}

pids=() _stopping=''
start_child() {
    [ -z "$_stopping" ] || return 0
    "$@" &
    pids+=($!)
}

_stop_children() {    # $1: the signal received, forwarded as it came (a child script
    _stopping=1         # started with SIGINT ignored still traps SIGTERM)
    for p in "${pids[@]}"; do kill "-$1" -- "-$p" 2>/dev/null || kill "-$1" "$p" 2>/dev/null || true; done
}
trap '_stop_children INT' INT
trap '_stop_children TERM' TERM

wait_children() {
    local status=0 p rc
    for p in "${pids[@]}"; do
        while true; do
            set +e; wait "$p"; rc=$?; set -e
            # wait returns >128 when interrupted by a trapped signal while the child still runs
            if kill -0 "$p" 2>/dev/null; then continue; fi
            break
        done
        [ "$rc" -eq 0 ] || status=$rc
    done
    return "$status"
}
