#!/usr/bin/env bash
# `make test-stress`: the suite as CI runs it, on a cold inductor cache (a fresh TORCHINDUCTOR_CACHE_DIR)
# with a CPU-burning process beside it for the whole run, stopped afterwards; prints the wall time.
set -uo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-.venv/bin/python}
cache=$(mktemp -d -t r900ssl-inductor-XXXXXX)
"$python" -c "while True: pass" &
burner=$!
trap 'kill "$burner" 2>/dev/null; rm -rf "$cache"' EXIT
echo "test-stress: inductor cache $cache (empty), CPU burner pid $burner"
start=$(date +%s)
TORCHINDUCTOR_CACHE_DIR="$cache" "$python" -m pytest -n 3 --dist loadfile --no-loadscope-reorder -q "$@"
rc=$?
echo "test-stress: wall time $(( $(date +%s) - start )) s, exit status $rc"
exit $rc
