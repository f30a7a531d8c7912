#!/usr/bin/env bash
# The fuzz stage: builds `cmake --preset fuzz` and runs every fuzz_* target for
# N seconds (default 30) from its checked-in seeds (tests/fuzz/corpus/<target>)
# on a temporary copy, so the repository's corpus is never changed. Fails when
# any target crashes, leaks, times out or fails an invariant; the reproducer
# is kept in artifacts/fuzz/<target>/. Prints the executions of each target.
#   tests/fuzz/run.sh [seconds]     D4GR_FUZZ_JOBS=N: build parallelism (default 2)
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-30}
targets=(fuzz_rest_bodies fuzz_ws_frames fuzz_domain_documents fuzz_scenario_documents fuzz_request_target)

cmake --preset fuzz >/dev/null
cmake --build --preset fuzz -j "${D4GR_FUZZ_JOBS:-2}"

TIMEFORMAT='%U+%S'  # user+system CPU seconds of one run (bash `time`)
work=$(mktemp -d "${TMPDIR:-/tmp}/d4gr-fuzz.XXXXXX")
trap 'rm -rf "$work"' EXIT
export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
# One target: fuzz it, record its status and CPU seconds in its work dir.
run_one() {
  local t=$1 dict=tests/fuzz/json.dict
  mkdir -p "$work/$t/corpus" "$work/$t/crashes"
  cp tests/fuzz/corpus/"$t"/* "$work/$t/corpus/"
  [ "$t" = fuzz_request_target ] && dict=tests/fuzz/request_target.dict
  # -timeout: one input may take 10 s at most (a hang is a finding too).
  # The CPU seconds it got are recorded too: on a shared machine they, not
  # the wall time, explain the execution count.
  if { time ./build/fuzz/tests/fuzz/"$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 -dict="$dict" -artifact_prefix="$work/$t/crashes/" \
      "$work/$t/corpus" >"$work/$t/log" 2>&1; } 2>"$work/$t/cpu"; then
    echo ok >"$work/$t/status"
  else
    echo FAILED >"$work/$t/status"
  fi
}
# As many targets at once as there are cores (D4GR_FUZZ_PARALLEL): each gets a
# core of its own, and the stage takes seconds x targets / cores.
parallel=${D4GR_FUZZ_PARALLEL:-$(nproc)}
running=0
for t in "${targets[@]}"; do
  run_one "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$parallel" ]; then wait -n || true; running=$((running - 1)); fi
done
wait || true

total=0
failed=()
for t in "${targets[@]}"; do
  status=$(cat "$work/$t/status" 2>/dev/null || echo FAILED)
  if [ "$status" != ok ]; then
    failed+=("$t")
    mkdir -p artifacts/fuzz/"$t"
    cp "$work/$t/crashes/"* artifacts/fuzz/"$t"/ 2>/dev/null || true
    cp "$work/$t/log" artifacts/fuzz/"$t"/log 2>/dev/null || true
    tail -n 60 "$work/$t/log" 2>/dev/null || true
  fi
  execs=$(awk '/stat::number_of_executed_units/ {print $2}' "$work/$t/log" 2>/dev/null | tail -n 1)
  execs=${execs:-0}
  total=$((total + execs))
  printf '%-26s %-7s %12s executions in %ss (%s CPU s)\n' "$t" "$status" "$execs" "$seconds" "$(awk -F+ '{printf "%.1f", $1 + $2}' "$work/$t/cpu" 2>/dev/null)"
done
printf '%-26s %-7s %12s executions\n' total "" "$total"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: ${failed[*]} failed; reproducers in artifacts/fuzz/" >&2
  exit 1
fi
