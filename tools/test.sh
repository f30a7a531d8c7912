#!/usr/bin/env bash
# Sets up a fresh machine (Debian packages, web assets), builds the release
# preset and runs every test. The README's test command and .ci/run use it.
set -euo pipefail
cd "$(dirname "$0")/.."
D4GR_WITH_BROWSER=1 ./tools/install-deps.sh
if [ -x web/build.sh ]; then ./web/build.sh; fi
cmake --preset release >/dev/null
cmake --build --preset release
ctest --preset release --output-on-failure "$@"
