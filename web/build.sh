#!/usr/bin/env bash
# Builds the web client into web/dist (what the server serves at `/` with
# --web web/dist). Idempotent and quick when nothing changed: `npm ci` runs
# only when package-lock.json changed, and the Vite build only when a source,
# the lockfile or a scenario file changed (hashes kept in stamp files).
# Needs Node.js >= 20.19 and npm (tools/install-deps.sh with D4GR_WITH_BROWSER=1).
set -euo pipefail
cd "$(dirname "$0")"

command -v node >/dev/null && command -v npm >/dev/null || {
  echo "web/build.sh: node and npm are needed (D4GR_WITH_BROWSER=1 tools/install-deps.sh)" >&2
  exit 1
}

hash_of() { sha256sum "$@" | sha256sum | cut -d' ' -f1; }

lock_hash=$(hash_of package.json package-lock.json)
if [ ! -d node_modules ] || [ "$(cat node_modules/.d4gr-lock.sha 2>/dev/null)" != "$lock_hash" ]; then
  echo "web/build.sh: npm ci"
  npm ci --no-audit --no-fund --loglevel=error
  echo "$lock_hash" > node_modules/.d4gr-lock.sha
fi

mapfile -t inputs < <(find index.html caregiver.html vite.config.js src ../domains/scenarios -type f \
  \( -name '*.html' -o -name '*.js' -o -name '*.css' -o -name '*.json' \) 2>/dev/null | LC_ALL=C sort)
src_hash=$(hash_of package-lock.json "${inputs[@]}")
if [ -f dist/index.html ] && [ "$(cat dist/.d4gr-build.sha 2>/dev/null)" = "$src_hash" ]; then
  echo "web/build.sh: web/dist is up to date"
  exit 0
fi
echo "web/build.sh: vite build"
node node_modules/vite/bin/vite.js build --logLevel warn
echo "$src_hash" > dist/.d4gr-build.sha
echo "web/build.sh: built web/dist"
