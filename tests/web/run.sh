#!/usr/bin/env bash
# The web tests, one entry for CTest: the session model (Node only), the
# OpenAPI check against the real server, and the end-to-end tests in headless
# Chromium. Exit 77 (CTest SKIP_RETURN_CODE) only when Chromium is missing;
# any failure exits non-zero.
#
#   tests/web/run.sh [path/to/d4gr-server]      (or D4GR_SERVER=...)
# Screenshots and the server's log: artifacts/web/.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
chromium=${D4GR_CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$chromium" ]; then
  echo "tests/web: $chromium is missing (D4GR_WITH_BROWSER=1 tools/install-deps.sh); skipping"
  exit 77
fi
if [ $# -ge 1 ]; then export D4GR_SERVER=$(cd "$(dirname "$1")" && pwd)/$(basename "$1"); fi
command -v node >/dev/null || { echo "tests/web: node is missing" >&2; exit 1; }
# The pages under test are the built assets the server serves; the test tools
# (playwright-core, axe-core, yaml) come from the same lockfile.
"$repo/web/build.sh"
mkdir -p "$repo/artifacts/web"
cd "$repo"
exec node --test --test-concurrency=1 --test-reporter=spec \
  tests/web/model.test.mjs tests/web/openapi.test.mjs tests/web/e2e.test.mjs
