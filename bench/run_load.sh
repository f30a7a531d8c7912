#!/usr/bin/env bash
# Starts a fresh d4gr-server on a temporary database, runs d4gr-load against it,
# and stops the server. Extra arguments go to d4gr-load.
#   bench/run_load.sh BUILD_DIR [SERVER_FLAGS...] -- [LOAD_FLAGS...]
# e.g. bench/run_load.sh build/release --threads 1 --workers 2 -- --sessions 1000 --rate 1 --duration 60 --policy htn
set -euo pipefail
build=${1:?build directory}; shift
server_flags=()
while [[ $# -gt 0 && $1 != "--" ]]; do server_flags+=("$1"); shift; done
[[ ${1:-} == "--" ]] && shift
root=$(cd "$(dirname "$0")/.." && pwd)
dir=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$dir"' EXIT
ulimit -n "$(ulimit -Hn)"
token=$("$build/server/d4gr-server" token create --db "$dir/d4gr.db" --scope admin 2>/dev/null)
"$build/server/d4gr-server" serve --port 0 --port-file "$dir/port" --db "$dir/d4gr.db" --domains "$root/domains" \
  --access-log false --events-per-second 100 --events-burst 100 "${server_flags[@]}" 2>"$dir/server.log" &
pid=$!
for _ in $(seq 300); do [[ -s $dir/port ]] && break; sleep 0.1; done
port=$(cat "$dir/port")
status=0
"$build/bench/d4gr-load" --port "$port" --token "$token" \
  --domain-file "$root/domains/kitchen.json" --scenario "$root/domains/scenarios/kitchen/case11.json" "$@" || status=$?
curl -s "http://127.0.0.1:$port/metrics" | grep -E '^d4gr_(step|engine)_duration_seconds_(sum|count)|^d4gr_sqlite_(commit_seconds_(sum|count)|transactions_total)' || true
kill -TERM "$pid"; wait "$pid" || true
exit $status
