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
# Every numeric flag is checked (issue 8).
expect 2 --trials -1
expect 2 --trials 1.5
expect 2 --trials nan
expect 2 --trials 1e10
expect 2 --case 1e10 --trials 1
expect 2 --case -3 --trials 1
expect 2 --case 2.5 --trials 1
expect 2 --simulations -3 --trials 1
expect 2 --simulations abc --trials 1
expect 2 --sweep-simulations 6,-1 --trials 1
expect 2 --reliability 0 --trials 1
expect 2 --reliability nan --trials 1
expect 2 --reliability inf --trials 1
expect 2 --seed -1 --trials 1
expect 2 --trials
expect 2 --preset clairvoyant --trials 1
expect 2 --noise loud --trials 1
expect 2 --domain kitchen,blocks --scenario /dev/null --trials 1
# --help prints the usage on stdout and succeeds.
expect 0 --help
grep -q "usage: d4gr-eval" /tmp/eval_cli.out || { echo "FAIL: --help prints no usage"; fail=1; }
# A malformed scenario is a message and exit 2, not an abort.
tmp=$(mktemp -d)
printf '{"format": "d4gr-scenario", "steps": [' >"$tmp/broken.json"
expect 2 --domain kitchen --scenario "$tmp/broken.json" --trials 1
printf '{"format": "d4gr-scenario", "version": 1, "domain": "kitchen", "case": 1, "category": "single_goal_correct_steps", "goals": ["wash_hand"], "steps": [{"step": "fly"}]}' >"$tmp/bad.json"
expect 2 --domain kitchen --scenario "$tmp/bad.json" --trials 1
grep -q "unknown step" /tmp/eval_cli.err || { echo "FAIL: no problem named for bad.json"; fail=1; }
mkdir -p "$tmp/domains/scenarios/kitchen"
cp "$(dirname "$0")/../../domains/kitchen.json" "$tmp/domains/"
cp "$tmp/bad.json" "$tmp/domains/scenarios/kitchen/case01.json"
expect 2 --domains "$tmp/domains" --domain kitchen --trials 1
# --trace: one JSON line per (trial, step); scripted and none noise are deterministic.
expect 0 --domain kitchen --case 7 --trials 2 --reliability 0.9 --noise none --preset paper --trace "$tmp/trace.jsonl"
[ "$(wc -l <"$tmp/trace.jsonl")" = 16 ] || { echo "FAIL: trace has $(wc -l <"$tmp/trace.jsonl") lines, want 2 trials x 8 steps"; fail=1; }
for key in trial t step readings goals next other_happen explanations wrong_step; do
  grep -q "\"$key\"" "$tmp/trace.jsonl" || { echo "FAIL: trace lacks $key"; fail=1; }
done
grep -q '"wrong_step":true' "$tmp/trace.jsonl" || { echo "FAIL: case 7 takes no wrong-step path"; fail=1; }
expect 0 --domain kitchen --case 1 --trials 1 --policy greedy --trace "$tmp/greedy.jsonl"
grep -q '"decision"' "$tmp/greedy.jsonl" || { echo "FAIL: a dialogue policy's trace has no decision"; fail=1; }
rm -rf "$tmp"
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
