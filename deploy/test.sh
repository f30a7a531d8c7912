#!/usr/bin/env bash
# Two d4gr-server replicas on one private PostgreSQL, behind nginx, all on
# loopback ports (deploy/test.mjs): sessions created and driven through nginx,
# whichever replica owns them; a replica killed, its sessions served by the
# other. A CTest entry.
#   deploy/test.sh [path/to/d4gr-server]   (or D4GR_SERVER=...; nginx: D4GR_NGINX)
# Exit 77 when nginx is not installed. PostgreSQL's server binaries are
# required (Debian's postgresql package; D4GR_PG_BINDIR to choose).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/.." && pwd)
nginx=${D4GR_NGINX:-/usr/sbin/nginx}
if [ ! -x "$nginx" ]; then
  echo "deploy/test.sh: $nginx is missing (D4GR_WITH_BROWSER=1 tools/install-deps.sh installs nginx); skipping"
  exit 77
fi
if [ $# -ge 1 ]; then export D4GR_SERVER=$(cd "$(dirname "$1")" && pwd)/$(basename "$1"); fi
"$repo/web/build.sh" >/dev/null   # the pages the replicas serve
. "$here/private-postgres.sh"
work=$(mktemp -d /tmp/d4gr-deploy-pg-XXXXXX)
trap 'pg_private_stop; rm -rf "$work"' EXIT
pg_private_start d4gr
export D4GR_DEPLOY_DB=$PG_URL
cd "$repo"
node --test --test-concurrency=1 --test-reporter=spec deploy/test.mjs
