#!/usr/bin/env bash
# Quick start: set up a fresh machine, build, and run d4gr-server with the
# kitchen and blocks domains on an embedded SQLite file under ./data/.
# Prints where it listens and an admin token (created on first use, kept in
# data/admin-token with mode 600). Extra arguments go to `d4gr-server serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh
if [ -x web/build.sh ]; then ./web/build.sh; fi
cmake --preset release >/dev/null
cmake --build --preset release --target d4gr-server d4gr-eval
server=build/release/server/d4gr-server
mkdir -p data
db="${D4GR_DB:-data/d4gr.db}"
if [ ! -s data/admin-token ]; then
  (umask 077; "$server" token create --db "$db" --scope admin > data/admin-token)
fi
echo "admin token (keep it secret): $(cat data/admin-token)"
echo "person's page: http://127.0.0.1:${D4GR_PORT:-8080}/   caregiver: http://127.0.0.1:${D4GR_PORT:-8080}/caregiver.html"
exec "$server" serve --bind "${D4GR_BIND:-127.0.0.1}" --port "${D4GR_PORT:-8080}" --db "$db" \
  --domains domains --web web/dist "$@"
