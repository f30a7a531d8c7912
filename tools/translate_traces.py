#!/usr/bin/env python3
"""Dev-time translation of the research code's per-step HTN traces into d4gr's own test data.

Reads REFERENCE_DIR/unshared/<domain>/caseNN_r<setting>.json (default: ../shared/reference/
d4gr-2023-traces relative to the repository) and writes tests/engine/traces/<domain>/
caseNN_r<setting>.json: a d4gr scenario (the case's steps from domains/scenarios/, each with
the sensor updates the run missed; the kitchen faucet sensor first reads "on", as in the
research code's sensor file) plus the expected recognizer output after every step.

The project never reads the reference data at run time or in tests; only this script does.
Python 3.11, standard library only; output is deterministic.

Usage: tools/translate_traces.py [REFERENCE_DIR] [--out DIR] [--check]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Sensors whose first reading in the research code's sensor file differs from the truth.
INITIAL_READINGS = {"kitchen": {"faucet_1.state": "on"}, "blocks": {}}


def translate(path: str) -> tuple[str, dict]:
    src = json.load(open(path, encoding="utf-8"))
    domain, case = src["domain"], src["case"]
    scen_path = os.path.join(REPO, "domains", "scenarios", domain, f"case{case:02d}.json")
    scen = json.load(open(scen_path, encoding="utf-8"))
    if [s["step"] for s in scen["steps"]] != [s["step"] for s in src["steps"]]:
        raise SystemExit(f"{path}: steps differ from {scen_path}")
    steps = []
    for mine, theirs in zip(scen["steps"], src["steps"]):
        st = dict(mine)
        if theirs["missed"]:
            st["missed"] = list(theirs["missed"])
        steps.append(st)
    scenario = {k: v for k, v in scen.items() if k != "steps"}
    if INITIAL_READINGS[domain]:
        scenario["initial_readings"] = INITIAL_READINGS[domain]
    scenario["steps"] = steps
    expected = [{"other_happen": s["other_happen"], "goals": s["goals"], "next": s["next"],
                 "explanations": s["explanations"]} for s in src["steps"]]
    name = os.path.join(domain, os.path.basename(path))
    return name, {
        "format": "d4gr-trace-expectation",
        "version": 1,
        "notes": ["The research code's HTN recognizer on this case (trial 1, task networks copied "
                  "before a wrong-step repair), translated by tools/translate_traces.py. Goal and "
                  "next-step masses are as printed (8 decimals), other_happen to 4 decimals."],
        "domain": domain,
        "case": case,
        "source_setting": src["source_setting"],
        "reliability": src["nominal_reliability"],
        "scenario": scenario,
        "expected": expected,
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("reference", nargs="?",
                    default=os.path.join(REPO, "..", "shared", "reference", "d4gr-2023-traces"))
    ap.add_argument("--out", default=os.path.join(REPO, "tests", "engine", "traces"))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    files = sorted(glob.glob(os.path.join(args.reference, "unshared", "*", "case*_r*.json")))
    if not files:
        raise SystemExit(f"no traces under {args.reference}/unshared")
    changed = 0
    for f in files:
        name, doc = translate(f)
        text = json.dumps(doc, indent=1) + "\n"
        out = os.path.join(args.out, name)
        old = open(out, encoding="utf-8").read() if os.path.exists(out) else None
        if old == text:
            continue
        changed += 1
        if args.check:
            print(f"would change: {out}")
            continue
        os.makedirs(os.path.dirname(out), exist_ok=True)
        open(out, "w", encoding="utf-8").write(text)
    print(f"{len(files)} traces, {changed} {'would change' if args.check else 'written'}")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
