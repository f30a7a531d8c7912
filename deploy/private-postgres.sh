# A throwaway PostgreSQL server for deploy/test.sh and bench/run_load_replicas.sh, the
# shell twin of tests/support/postgres_server.cpp: initdb in a fresh directory (owned by
# a non-root user when run as root: $D4GR_TEST_PG_USER, else `postgres`, else `nobody`),
# pg_ctl start on a free loopback port (the socket in that directory), one database.
# Source it, then:
#   pg_private_start [DBNAME]   sets PG_URL=postgresql://d4gr@127.0.0.1:PORT/DBNAME (and
#                               PG_DIR, its own fresh temp dir, owned by the server's user)
#   pg_private_stop             fast shutdown, then PG_DIR goes (call it from your EXIT trap)
# Binaries: $D4GR_PG_BINDIR, else the newest /usr/lib/postgresql/*/bin.

pg_private_bindir() {
  if [ -n "${D4GR_PG_BINDIR:-}" ]; then echo "$D4GR_PG_BINDIR"; return; fi
  ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -t/ -k4 -n | tail -1
}

pg_private_as() {  # run as the server's user
  if [ -n "${PG_USER:-}" ]; then /usr/sbin/runuser -u "$PG_USER" -- "$@"; else "$@"; fi
}

pg_private_start() {
  local db=${1:-d4gr}
  PG_BIN=$(pg_private_bindir)
  if [ -z "$PG_BIN" ] || [ ! -x "$PG_BIN/initdb" ]; then
    echo "PostgreSQL server binaries not found: install Debian's postgresql package or set D4GR_PG_BINDIR" >&2
    return 1
  fi
  PG_USER=
  if [ "$(id -u)" = 0 ]; then
    PG_USER=${D4GR_TEST_PG_USER:-$(id -u postgres >/dev/null 2>&1 && echo postgres || echo nobody)}
  fi
  PG_DIR=$(mktemp -d /tmp/d4gr-pg-XXXXXX)
  [ -n "$PG_USER" ] && chown "$PG_USER" "$PG_DIR"
  pg_private_as "$PG_BIN/initdb" -D "$PG_DIR/data" -U d4gr -A trust -E UTF8 --locale=C.UTF-8 -N \
    >"$PG_DIR/initdb.log" 2>&1 || { cat "$PG_DIR/initdb.log" >&2; return 1; }
  local attempt
  for attempt in 1 2 3; do
    PG_PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
    if pg_private_as "$PG_BIN/pg_ctl" -D "$PG_DIR/data" -l "$PG_DIR/server.log" -w -t 120 -s \
         -o "-c listen_addresses=127.0.0.1 -p $PG_PORT -k $PG_DIR -c max_connections=${D4GR_PG_MAX_CONNECTIONS:-200}" start; then
      PG_URL=postgresql://d4gr@127.0.0.1:$PG_PORT/$db
      "$PG_BIN/psql" -q -X -h 127.0.0.1 -p "$PG_PORT" -U d4gr -d postgres -c "CREATE DATABASE $db" >/dev/null || return 1
      return 0
    fi
  done
  tail -20 "$PG_DIR/server.log" >&2
  return 1
}

pg_private_stop() {
  if [ -n "${PG_DIR:-}" ] && [ -f "$PG_DIR/data/postmaster.pid" ]; then
    pg_private_as "$PG_BIN/pg_ctl" -D "$PG_DIR/data" -m fast -w -s stop >/dev/null 2>&1 || true
  fi
  if [ -n "${PG_DIR:-}" ] && [ "${D4GR_KEEP_TMP:-0}" != 1 ]; then rm -rf "$PG_DIR"; fi
}
