#!/usr/bin/env bash
# The main job: fly the paper's Scenario 2 (Fig. 4: square -> line through the corridor ->
# square) as a swarm of separate OS processes over DDS on loopback -- per agent a plant, a
# follower and a planner, plus a recorder -- then stop everything cleanly and leave in results/:
#   results/flight.mcap            every topic, MCAP (Foxglove, ros2 bag info/play open it)
#   results/view.mcap              the live view's scene channels (Foxglove: as the live view)
#   results/scenario2.png          the mission simulator's plot, drawn from the recording
#   results/scenario2_metrics.json the mission simulator's JSON metrics, from the recording
#   results/logs/                  one log per process, planner timing (JSON lines)
# While it flies, the live view (zeppelin-swarm view, docs/view.md) serves the flight on
# http://127.0.0.1:${VIEW_PORT:-8080}/ and Foxglove on ws://127.0.0.1:${FOXGLOVE_PORT:-8765}; it runs at
# nice 10 so that it never takes CPU the flight needs. VIEW=0 leaves it out.
# Fresh machine: sets up .venv first (scripts/_venv.sh). ROS_DOMAIN_ID defaults to 42 here.
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
mkdir -p results
SCENARIO="${1:-config/scenarios/paper_scenario2.yaml}"
status=0
DOMAIN="${ROS_DOMAIN_ID:-42}"
view_pid=""
if [ "${VIEW:-1}" != "0" ]; then
    # a view that cannot start (a port taken) says why and the demo flies without it
    nice -n 10 zeppelin-swarm view --scenario "$SCENARIO" --domain "$DOMAIN" \
        --port "${VIEW_PORT:-8080}" --foxglove-port "${FOXGLOVE_PORT:-8765}" \
        --record results/view.mcap \
        > results/view.log 2>&1 &
    view_pid=$!
    for _ in $(seq 1 300); do          # its address line, or its exit (readiness, not a delay)
        grep -q 'zeppelin-swarm view: page' results/view.log 2>/dev/null && break
        kill -0 "$view_pid" 2>/dev/null || break
        sleep 0.1
    done
    if kill -0 "$view_pid" 2>/dev/null; then
        echo "[demo] live view: http://127.0.0.1:${VIEW_PORT:-8080}/  (Foxglove: ws://127.0.0.1:${FOXGLOVE_PORT:-8765}, layout config/foxglove_view.json)"
    else
        echo "[demo] the live view did not start: $(tail -1 results/view.log)"; view_pid=""
    fi
fi
# SIGTERM: a background job of a script has SIGINT ignored; the view stops cleanly on either
stop_view() {
    if [ -n "$view_pid" ]; then kill -TERM "$view_pid" 2>/dev/null || true; wait "$view_pid" 2>/dev/null || true; fi
    view_pid=""
}
trap stop_view EXIT
# Progress lines while it flies, then the metrics as one JSON line, then a one-line summary.
zeppelin-swarm swarm "$SCENARIO" --out results --domain "$DOMAIN" \
    --json results/scenario2_metrics.json --plot results/scenario2.png || status=$?
stop_view
echo "results/: $(cd results && ls | tr '\n' ' ')"
exit "$status"
