#!/usr/bin/env bash
# The Dockerfile's static check (no Docker engine runs here): a CTest entry.
#   tests/docker/check.sh [path/to/d4gr-server]   (or D4GR_SERVER=...)
# With a built server it also checks the runtime's shared libraries and runs
# the image's command outside a container.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
if [ $# -ge 1 ]; then export D4GR_SERVER=$(cd "$(dirname "$1")" && pwd)/$(basename "$1"); fi
"$repo/web/build.sh" >/dev/null   # dockerfile-ast comes from web/package-lock.json; web/dist is served
cd "$repo"
exec node --test --test-reporter=spec tests/docker/dockerfile.test.mjs
