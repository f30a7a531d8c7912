#!/usr/bin/env bash
# The load figure of docs/deploy.md: a private PostgreSQL, N d4gr-server replicas
# on it (default 2), nginx in front (deploy/nginx.conf.template), all on loopback,
# and d4gr-load through nginx. Extra arguments: replica flags, then -- and
# d4gr-load's. Prints the load client's summary, each replica's step/engine
# metrics, the load average and the commit.
#   bench/run_load_replicas.sh BUILD_DIR [SERVER_FLAGS...] -- [LOAD_FLAGS...]
# e.g. bench/run_load_replicas.sh build/release --threads 1 --workers 1 -- \
#        --sessions 1000 --rate 1 --duration 60 --warmup 10 --policy htn
# D4GR_REPLICAS=N (default 2); D4GR_NGINX (default /usr/sbin/nginx).
set -euo pipefail
build=$(cd "${1:?build directory}" && pwd); shift
server_flags=()
while [[ $# -gt 0 && $1 != "--" ]]; do server_flags+=("$1"); shift; done
[[ ${1:-} == "--" ]] && shift
root=$(cd "$(dirname "$0")/.." && pwd)
server=$build/server/d4gr-server
nginx=${D4GR_NGINX:-/usr/sbin/nginx}
n=${D4GR_REPLICAS:-2}
. "$root/deploy/private-postgres.sh"
dir=$(mktemp -d /tmp/d4gr-load-replicas-XXXXXX)
pids=()
cleanup() {
  [[ -f $dir/nginx.pid ]] && kill -QUIT "$(cat "$dir/nginx.pid")" 2>/dev/null || true
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  pg_private_stop
  [[ ${D4GR_KEEP_TMP:-0} == 1 ]] || rm -rf "$dir"
}
trap cleanup EXIT
ulimit -n "$(ulimit -Hn)"
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

pg_private_start d4gr
token=$("$server" token create --db "$PG_URL" --scope admin 2>/dev/null)
ownership=()
"$server" --help 2>&1 | grep -q advertise-url && ownership=(yes)
servers=""
for i in $(seq 0 $((n - 1))); do
  port=$(free_port)
  flags=(serve --bind 127.0.0.1 --port "$port" --db "$PG_URL" --domains "$root/domains"
         --access-log false --events-per-second 100 --events-burst 100)
  [[ ${#ownership[@]} -gt 0 ]] && flags+=(--replica-id "r$i" --advertise-url "http://127.0.0.1:$port")
  "$server" "${flags[@]}" "${server_flags[@]}" 2>"$dir/replica-$i.log" &
  pids+=($!)
  for _ in $(seq 300); do curl -sf "http://127.0.0.1:$port/readyz" >/dev/null && break; sleep 0.1; done
  curl -sf "http://127.0.0.1:$port/readyz" >/dev/null || { echo "replica $i did not start:"; tail -20 "$dir/replica-$i.log"; exit 1; }
  servers+="        server 127.0.0.1:$port max_fails=1 fail_timeout=5s;"$'\n'
  ports[$i]=$port
done
nport=$(free_port)
python3 - "$root/deploy/nginx.conf.template" "$dir/nginx.conf" "$dir" "$nport" "$servers" <<'PY'
import sys
src, dst, rundir, port, servers = sys.argv[1:]
t = open(src).read().replace('@RUNDIR@', rundir).replace('@PORT@', port).replace('@SERVERS@\n', servers)
open(dst, 'w').write(t)
PY
"$nginx" -p "$dir" -c "$dir/nginx.conf" -g "daemon on; user root; worker_rlimit_nofile 20000;"
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$nport/healthz" >/dev/null && break; sleep 0.1; done
echo "# $n replicas (ownership: ${ownership:-no}) on $(echo "$PG_URL" | sed 's#//[^@]*@#//#'), nginx on :$nport; commit $(git -C "$root" rev-parse --short HEAD)$(git -C "$root" diff --quiet HEAD -- server storage || echo '+dirty')"
echo "# replica flags: ${server_flags[*]:-}; load flags: $*"
status=0
"$build/bench/d4gr-load" --port "$nport" --token "$token" \
  --domain-file "$root/domains/kitchen.json" --scenario "$root/domains/scenarios/kitchen/case11.json" "$@" || status=$?
echo "# load average: $(cut -d' ' -f1-3 /proc/loadavg)"
for i in $(seq 0 $((n - 1))); do
  echo "# replica $i (:${ports[$i]}):"
  curl -s "http://127.0.0.1:${ports[$i]}/metrics" |
    grep -E '^d4gr_(step|engine)_duration_seconds_(sum|count)\{input="sensor"|^d4gr_sqlite_(commit_seconds_(sum|count)|transactions_total|events_committed_total)|^d4gr_http_requests_total\{.*status="307"' || true
done
echo "# nginx: $(grep -c ' : ' "$dir/access.log" 2>/dev/null || true) requests through a followed 307, $(grep -cE '" 5[0-9][0-9] ' "$dir/access.log" 2>/dev/null || true) 5xx"
exit $status
