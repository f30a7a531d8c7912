#!/usr/bin/env python3
"""Replays the research code's HTN traces (tests/engine/traces, from tools/translate_traces.py)
through d4gr-eval --preset paper --noise scripted --trace and compares every step: goal masses,
next-step masses and other_happen within TOL, explanation counts exactly.

Usage: replay_traces.py D4GR_EVAL [TRACE_DIR] [--preset P] [--tol X] [--verbose]
Exit 0 if every step of every trace matches, else 1 (with the first mismatch of each trace).
"""

import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


MAX = {"goals": 0.0, "next": 0.0, "other_happen": 0.0}


def compare(expected, got, tol):
    """The first difference of one step as text, or None; tracks the largest deviations."""
    MAX["other_happen"] = max(MAX["other_happen"], abs(got["other_happen"] - expected["other_happen"]))
    for kind in ("goals", "next"):
        for n in set(expected[kind]) | set(got[kind]):
            MAX[kind] = max(MAX[kind], abs(got[kind].get(n, 0.0) - expected[kind].get(n, 0.0)))
    if got["explanations"] != expected["explanations"]:
        return f"explanations {got['explanations']} != {expected['explanations']}"
    if abs(got["other_happen"] - expected["other_happen"]) > tol:
        return f"other_happen {got['other_happen']:.6f} != {expected['other_happen']}"
    for kind in ("goals", "next"):
        names = set(expected[kind]) | set(got[kind])
        for n in sorted(names):
            a, b = got[kind].get(n, 0.0), expected[kind].get(n, 0.0)
            if abs(a - b) > tol:
                return f"{kind} {n} {a:.8f} != {b:.8f}"
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("eval_bin")
    ap.add_argument("trace_dir", nargs="?", default=os.path.join(HERE, "..", "engine", "traces"))
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    files = sorted(glob.glob(os.path.join(args.trace_dir, "*", "case*_r*.json")))
    if not files:
        print(f"no traces under {args.trace_dir}")
        return 1
    traces_ok = steps_ok = steps_total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            doc = json.load(open(f))
            scen = os.path.join(tmp, "scenario.json")
            out = os.path.join(tmp, "trace.jsonl")
            json.dump(doc["scenario"], open(scen, "w"))
            cmd = [args.eval_bin, "--domain", doc["domain"], "--scenario", scen, "--preset", args.preset,
                   "--noise", "scripted", "--trials", "1", "--policy", "htn",
                   "--reliability", repr(doc["reliability"]), "--trace", out, "--format", "csv"]
            run = subprocess.run(cmd, capture_output=True, text=True)
            name = os.path.relpath(f, args.trace_dir)
            if run.returncode != 0:
                print(f"{name}: d4gr-eval exited {run.returncode}: {run.stderr.strip()}")
                steps_total += len(doc["expected"])
                continue
            lines = [json.loads(l) for l in open(out)]
            first = None
            ok = 0
            for t, exp in enumerate(doc["expected"]):
                problem = "missing" if t >= len(lines) else compare(exp, lines[t], args.tol)
                if problem is None:
                    ok += 1
                elif first is None:
                    first = f"step {t} ({doc['scenario']['steps'][t]['step']}): {problem}"
            steps_total += len(doc["expected"])
            steps_ok += ok
            if first is None and len(lines) == len(doc["expected"]):
                traces_ok += 1
                if args.verbose:
                    print(f"{name}: {ok} steps match")
            else:
                print(f"{name}: {ok}/{len(doc['expected'])} steps match; first mismatch at {first}")
    print("largest deviation: " + ", ".join(f"{k} {v:.2e}" for k, v in MAX.items()))
    print(f"{traces_ok}/{len(files)} traces and {steps_ok}/{steps_total} steps match (preset {args.preset}, tolerance {args.tol})")
    return 0 if traces_ok == len(files) else 1


if __name__ == "__main__":
    sys.exit(main())
