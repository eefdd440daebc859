#!/usr/bin/env bash
# Run every test (unit, simulator, multi-process over DDS). Sets up .venv first when missing.
# Extra arguments go to pytest as they are, e.g. ./scripts/test.sh -k graph (one pytest run).
#
# With no arguments, the whole suite in two parts: the tests not marked `multiprocess` on two
# workers (pytest-xdist, `--dist loadfile`: one file's tests on one worker, so a file's own
# ROS_DOMAIN_ID is never in use twice), then the `multiprocess` ones one at a time (each
# starts its own processes, whose timing would suffer from a neighbour). WORKERS=1 runs the
# first part in one process too. A part that collects no test is a failure.
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
# byte-compile the package once: with PYTHONDONTWRITEBYTECODE set (as on these machines) every
# node process of every multi-process test would compile it again at start (~0.2 s CPU each)
python -m compileall -q zeppelin_swarm >/dev/null || true
run() {
    set +e
    python -m pytest "$@"
    local rc=$?
    set -e
    if [ "$rc" -eq 5 ]; then
        echo "test.sh: pytest collected no tests ($*); that is a failure" >&2
        rc=1
    fi
    return "$rc"
}
if [ $# -gt 0 ]; then
    run "$@" && exit 0 || exit $?
fi
WORKERS=${WORKERS:-2}
status=0
if [ "$WORKERS" -gt 1 ]; then
    run -m "not multiprocess" -n "$WORKERS" --dist loadfile || status=$?
else
    run -m "not multiprocess" || status=$?
fi
run -m multiprocess || { rc=$?; [ "$status" -ne 0 ] || status=$rc; }
echo "test.sh: unit and in-process part, then multi-process part: exit $status" >&2
exit "$status"
