#!/usr/bin/env bash
# Installs every build and test dependency from Debian's packages. Idempotent.
# Used by the README quick start and by .ci/run, so both see the same machine.
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libboost1.81-dev            # Beast/Asio (Beast needs >= 1.80)
  nlohmann-json3-dev libeigen3-dev libsqlite3-dev sqlite3
  libpq-dev                   # the PostgreSQL backend (libpq)
  postgresql                  # initdb/pg_ctl: the storage tests start their own server
  libgtest-dev libgmock-dev libbenchmark-dev
  gnuplot-nox                 # d4gr-eval --plot
  clang libclang-rt-14-dev    # cmake --preset fuzz: clang++ and libFuzzer + sanitizer runtimes
  ca-certificates curl
)
if [ "${D4GR_WITH_BROWSER:-0}" = "1" ]; then
  packages+=(chromium nginx prometheus)   # prometheus: promtool checks /metrics in the tests
  command -v npm >/dev/null || packages+=(nodejs npm)
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
