#!/usr/bin/env bash
# docs/results.csv must reproduce at HEAD (issue 9): a few rows, recomputed
# with the same seed and trials, must equal the published ones in every
# column but the runtime. Fails when the engine changed and
# tools/make-results.sh was not rerun, so published figures cannot go stale.
#   results_reproduce_test.sh path/to/d4gr-eval path/to/docs/results.csv
set -u
eval_bin="$1"
csv="$2"
[ -f "$csv" ] || { echo "FAIL: $csv is missing"; exit 1; }
seed=$(sed -n 's/.*seed \([0-9]*\).*/\1/p' "$(dirname "$csv")/results.md" | head -1)
seed=${seed:-1}
fail=0
# domain policy reliability case: both domains, the planner, a control, the oracle, a baseline.
rows=("kitchen d4gr 0.8 11" "blocks d4gr 0.8 9" "kitchen random_ask 0.8 7" "blocks ask_when_needed 1.0 4" "kitchen htn 0.99 3")
strip() { cut -d, -f1-11,13-; }  # every column but runtime_ms_per_step (the 12th)
for row in "${rows[@]}"; do
  read -r domain policy r case_number <<<"$row"
  want=$(awk -F, -v d="$domain" -v p="$policy" -v r="$r" -v c="$case_number" '$1==d && $2==p && $3==r && $5==c' "$csv")
  if [ -z "$want" ]; then echo "FAIL: no row $row in $csv"; fail=1; continue; fi
  trials=$(echo "$want" | cut -d, -f6)
  extra=()
  rate=$(echo "$want" | cut -d, -f16)
  [ -n "$rate" ] && extra=(--ask-rate "$rate")
  got=$("$eval_bin" --domain "$domain" --policy "$policy" --reliability "$r" --case "$case_number" --trials "$trials" \
        --seed "$seed" --format csv "${extra[@]}" | tail -n +2)
  if [ "$(echo "$got" | strip)" != "$(echo "$want" | strip)" ]; then
    echo "FAIL: $row differs from $csv (rerun tools/make-results.sh)"
    echo "  published: $want"
    echo "  at HEAD:   $got"
    fail=1
  fi
done
[ $fail = 0 ] && echo "docs/results.csv reproduces (${#rows[@]} rows)"
exit $fail
