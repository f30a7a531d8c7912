#!/usr/bin/env bash
# Two d4gr-server replicas and nginx on loopback ports (deploy/test.mjs):
# a session's traffic always reaches its owner. A CTest entry.
#   deploy/test.sh [path/to/d4gr-server]   (or D4GR_SERVER=...; nginx: D4GR_NGINX)
# Exit 77 when nginx is not installed.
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
cd "$repo"
exec node --test --test-concurrency=1 --test-reporter=spec deploy/test.mjs
