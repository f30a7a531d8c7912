#!/usr/bin/env bash
# d4gr-eval: bad arguments exit 2 with a message; a small run succeeds and is
# byte-identical for the same seed (runtime columns aside).
set -u
eval_bin="$1"
fail=0
expect() {  # expect CODE ARGS...
  local want="$1"; shift
  "$eval_bin" "$@" >/tmp/eval_cli.out 2>/tmp/eval_cli.err
  local got=$?
  if [ "$got" != "$want" ]; then echo "FAIL: d4gr-eval $* exited $got, want $want"; cat /tmp/eval_cli.err; fail=1; fi
  if [ "$want" = 2 ] && ! grep -q "d4gr-eval:" /tmp/eval_cli.err; then echo "FAIL: no message for $*"; fail=1; fi
}
expect 2 --domain nowhere --trials 1
expect 2 --domain kitchen --case 99 --trials 1
expect 2 --policy psychic --trials 1
expect 2 --reliability 0.5 --trials 1
expect 2 --reliability 1.2 --trials 1
expect 2 --reliability abc --trials 1
expect 2 --trials 0
expect 2 --frobnicate
expect 2 --policy random_ask --trials 1
expect 2 --policy d4gr,random_ask --ask-rate 1.5 --trials 1
expect 0 --domain kitchen --case 1 --trials 2 --reliability 0.9 --policy htn,greedy
a=$("$eval_bin" --domain kitchen --case 7 --trials 2 --seed 5 --policy htn,d4gr --simulations 20 --format csv | cut -d, -f1-11)
b=$("$eval_bin" --domain kitchen --case 7 --trials 2 --seed 5 --policy htn,d4gr --simulations 20 --format csv | cut -d, -f1-11)
[ "$a" = "$b" ] || { echo "FAIL: same seed, different output"; fail=1; }
json=$("$eval_bin" --domain blocks --case 1 --trials 1 --format json)
for key in domain policy reliability category case trials steps goal_accuracy plan_accuracy question_frequency cumulative_reward runtime_ms_per_step needs_help_steps question_precision question_recall; do
  echo "$json" | grep -q "\"$key\"" || { echo "FAIL: json lacks $key"; fail=1; }
done
# Issue 9: one truth for every policy; the oracle asks exactly when needed; random_ask asks at its rate.
csv=$("$eval_bin" --domain kitchen --case 9 --trials 20 --reliability 0.8 --policy htn,greedy,ask_when_needed,random_ask --ask-rate 0.3 --format csv)
[ "$(echo "$csv" | tail -n +2 | cut -d, -f13 | sort -u | wc -l)" = 1 ] || { echo "FAIL: needs_help_steps differ between policies"; fail=1; }
echo "$csv" | awk -F, '$2=="ask_when_needed" && ($14!="1.000000" || $15!="1.000000") {bad=1} END {exit bad}' || { echo "FAIL: the oracle's precision / recall is not 1"; fail=1; }
echo "$csv" | awk -F, '$2=="random_ask" && ($10<0.2 || $10>0.4) {bad=1} END {exit bad}' || { echo "FAIL: random_ask does not ask at its rate"; fail=1; }
exit $fail
