#!/bin/sh
# The container's entrypoint: on the first start the volume is empty, so the
# built-in domains are copied next to the database (PUT /v1/domains writes
# there); then the server replaces this shell (exec), so SIGTERM reaches it
# directly and its graceful shutdown runs. The two paths can be overridden for
# tests/docker (which runs this script outside a container).
set -eu
server=${D4GR_SERVER_BIN:-/usr/local/bin/d4gr-server}
builtin=${D4GR_BUILTIN_DOMAINS:-/usr/share/d4gr/domains}
domains=${D4GR_DOMAINS:-/var/lib/d4gr/domains}
if [ "${1:-serve}" = "serve" ] && [ ! -d "$domains" ]; then
  mkdir -p "$domains"
  cp "$builtin"/*.json "$domains/"
fi
exec "$server" "$@"
