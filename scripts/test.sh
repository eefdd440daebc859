#!/usr/bin/env bash
# Run every test (unit, simulator, multi-process over DDS). Sets up .venv first when missing.
# Extra arguments go to pytest, e.g. ./scripts/test.sh -k graph
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
set +e
python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "test.sh: pytest collected no tests; that is a failure" >&2
    exit 1
fi
exit "$rc"
