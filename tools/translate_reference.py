#!/usr/bin/env python3
"""Dev-time translation of the reference knowledge bases and test cases into d4gr's own files.

Reads the reference data once (default: ../shared/reference relative to the repository) and
writes, under domains/:

  kitchen.json, blocks.json, wang2017-kitchen.json          (format: docs/domain-format.md)
  scenarios/kitchen/caseNN.json        F kitchen Cases 1-15
  scenarios/blocks/caseNN.json         F blocks Cases 1-30
  scenarios/wang2017-kitchen/caseNN.json   W kitchen Cases 1-12

The project never reads the reference data at run time; only this script does.
Python 3.11, standard library only. Output is deterministic (re-running it gives byte-identical
files). The labelling rules are documented in domains/scenarios/README.md.

Usage: tools/translate_reference.py [REFERENCE_DIR] [--out DOMAINS_DIR] [--check]
  --check   do not write; exit 1 if any output file would change.
"""

from __future__ import annotations

import argparse
import ast
import glob
import json
import os
import re
import sys
from collections import Counter

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# ----------------------------------------------------------------------------------------------
# Reading the reference files
# ----------------------------------------------------------------------------------------------


class KBFile:
    """A knowledge-base file: a sequence of concatenated JSON objects (not an array)."""

    def __init__(self, path: str):
        self.path = path
        self.duplicate_keys: list[str] = []
        text = open(path, encoding="utf-8").read()
        decoder = json.JSONDecoder(object_pairs_hook=self._pairs)
        self.objects = []
        i = 0
        while True:
            while i < len(text) and text[i].isspace():
                i += 1
            if i >= len(text):
                break
            obj, i = decoder.raw_decode(text, i)
            self.objects.append(obj)

    def _pairs(self, pairs):
        keys = [k for k, _ in pairs]
        for k, n in Counter(keys).items():
            if n > 1:
                self.duplicate_keys.append(k)
        return dict(pairs)


def read_lines(path: str) -> list[str]:
    with open(path, encoding="utf-8") as f:
        return [ln.strip() for ln in f.read().splitlines() if ln.strip()]


def read_case(path: str) -> tuple[list[str], list[int | None]]:
    """A test case: one step per line, optionally `step,label` (F)."""
    steps, labels = [], []
    for ln in read_lines(path):
        if "," in ln:
            name, label = ln.split(",", 1)
            steps.append(name.strip())
            labels.append(int(label.strip()))
        else:
            steps.append(ln)
            labels.append(None)
    return steps, labels


META = ("ob_name", "ob_type", "_id")

# ----------------------------------------------------------------------------------------------
# Texts (facts about the tasks, phrased for people)
# ----------------------------------------------------------------------------------------------

KITCHEN_OBJECT_TEXT = {
    "hand_1": "your hands",
    "faucet_1": "the faucet",
    "person_1": "the person",
    "kettle_1": "the kettle",
    "cup_1": "the cup",
    "tea_box_1": "the tea box",
    "coffee_box_1": "the coffee box",
}

KITCHEN_STEP_TEXT = {
    "use_soap": "use the soap",
    "rinse_hand": "rinse your hands",
    "turn_on_faucet_1": "turn on the faucet",
    "turn_off_faucet_1": "turn off the faucet",
    "dry_hand": "dry your hands",
    "switch_on_kettle_1": "switch on the kettle",
    "switch_off_kettle_1": "switch off the kettle",
    "add_water_kettle_1": "fill the kettle with water",
    "get_cup_1": "get a cup",
    "open_tea_box_1": "open the tea box",
    "add_tea_cup_1": "put tea in the cup",
    "close_tea_box_1": "close the tea box",
    "add_water_cup_1": "pour hot water into the cup",
    "open_coffee_box_1": "open the coffee box",
    "add_coffee_cup_1": "put coffee in the cup",
    "close_coffee_box_1": "close the coffee box",
    "drink": "drink",
}

KITCHEN_METHOD_TEXT = {
    "clean_hand": "clean your hands with soap",
    "wash_hand": "wash your hands",
    "kettle_1_heat_water": "heat the water in the kettle",
    "kettle_1_add_water": "put water in the kettle",
    "prepare_hot_water": "boil water",
    "add_tea": "add tea to the cup",
    "add_coffee": "add coffee to the cup",
    "mix_tea_water": "make the tea in the cup",
    "mix_coffee_water": "make the coffee in the cup",
    "make_tea": "make tea",
    "make_coffee": "make coffee",
}


def blocks_object_text(name: str) -> str:
    m = re.fullmatch(r"block([A-Z])", name)
    if m:
        return f"the letter {m.group(1)} block"
    if name == "hand_1":
        return "your hand"
    raise KeyError(name)


def blocks_step_text(name: str) -> str:
    m = re.fullmatch(r"pick_up_block([A-Z])", name)
    if m:
        return f"pick up the letter {m.group(1)}"
    m = re.fullmatch(r"put_down_([A-Z])([A-Z])", name)
    if m:
        return f"put the letter {m.group(1)} on {m.group(2)}"
    raise KeyError(name)


def blocks_method_text(name: str) -> str:
    m = re.fullmatch(r"stack_word_([A-Z])([A-Z])", name)
    if m:
        return f"put {m.group(1)} on {m.group(2)}"
    m = re.fullmatch(r"stack_word_([A-Z]{3,})", name)
    if m:
        return f"spell {m.group(1)}"
    raise KeyError(name)


# ----------------------------------------------------------------------------------------------
# Knowledge base -> domain document
# ----------------------------------------------------------------------------------------------

ABILITY_REQUIREMENT = [">=", "0", "0", "0"]
ABILITY_STORED = ">=, 0.4, 0.4, 0.4"


class Translation:
    def __init__(self, name: str):
        self.name = name
        self.notes: list[str] = []
        self.report: list[str] = []  # printed, not written

    def note(self, text: str):
        if text not in self.notes:
            self.notes.append(text)


def translate_kb(kb_dir, name, title, provenance, object_text, step_text, method_text,
                 belief_fixes, ability_person=None) -> tuple[dict, Translation]:
    tr = Translation(name)
    tr.note(provenance)
    state = KBFile(os.path.join(kb_dir, "state.json"))
    real = KBFile(os.path.join(kb_dir, "realState.json"))
    ops = KBFile(os.path.join(kb_dir, "operator.json"))
    meths = KBFile(os.path.join(kb_dir, "method.json"))
    sensor_paths = sorted(glob.glob(os.path.join(kb_dir, "sensor_reliability", "*.json")))
    sensors = [KBFile(p) for p in sensor_paths]
    for f in [state, real, ops, meths] + sensors:
        for k in f.duplicate_keys:
            tr.note(f"{os.path.basename(f.path)} repeats the key {k!r} inside one object; "
                    "the last occurrence was used.")

    real_by = {(o["ob_name"], a): v for o in real.objects for a, v in o.items() if a not in META}

    # --- sensors: classify each (object, attribute) as fixed 1.0 or nominal, over every file.
    sensor_kind: dict[tuple[str, str], str] = {}
    sensor_entries: dict[tuple[str, str], list[dict]] = {}
    for f in sensors:
        rels = [s["reliability"] for s in f.objects]
        nominal = Counter(r for r in rels if r != 1.0).most_common(1)
        nominal = nominal[0][0] if nominal else None
        seen = Counter()
        for s in f.objects:
            key = (s["ob_name"], s["attri_name"])
            seen[key] += 1
            kind = "fixed" if s["reliability"] == 1.0 else ("nominal" if s["reliability"] == nominal else "other")
            if kind == "other":
                raise SystemExit(f"{f.path}: {key} has reliability {s['reliability']}, neither 1.0 nor nominal")
            if sensor_kind.setdefault(key, kind) != kind:
                raise SystemExit(f"{key}: fixed in one sensor file, nominal in another")
            sensor_entries.setdefault(key, []).append(s)
        for key, n in sorted(seen.items()):
            if n > 1 and f is sensors[0]:
                tr.note(f"The sensor files list {key[0]}.{key[1]} {n} times (identical entries); "
                        "it is one sensor here.")
    files = ", ".join(os.path.basename(p) for p in sensor_paths)
    tr.note(f"Sensor reliabilities were read from every file in sensor_reliability/ ({files}): "
            "an attribute whose sensor has reliability 1.0 in all of them gets "
            "{\"reliability\": 1.0}; the others follow the file's nominal value and get "
            "{\"reliability\": \"nominal\"} (the session's r). default_reliability is 0.9.")

    # --- objects and attributes (state.json order; values in belief order)
    objects = []
    attr_values: dict[str, list[str]] = {}
    state_keys = set()
    for o in state.objects:
        oname = o["ob_name"]
        attrs = []
        for aname, belief in o.items():
            if aname in META:
                continue
            sid = f"{oname}.{aname}"
            state_keys.add((oname, aname))
            if aname == "ability" and oname == ability_person:
                if list(belief) != [ABILITY_STORED] or real_by.get((oname, aname)) != ABILITY_STORED:
                    raise SystemExit(f"unexpected ability data {belief}")
                values, probs, true = ["able"], {"able": 1.0}, "able"
                tr.note(f"{sid}: the source stores one opaque value \"{ABILITY_STORED}\" (belief 1.0) "
                        f"and every step and method requires {json.dumps(ABILITY_REQUIREMENT)}, a "
                        "threshold that the stored 0.4, 0.4, 0.4 always meets. This is translated "
                        "exactly as a single value \"able\" (belief 1.0, true \"able\") and every such "
                        f"requirement as \"{sid}\": \"able\".")
            else:
                values = list(belief)
                probs = {v: float(p) for v, p in belief.items()}
                for (fo, fa, fv), (new, why) in belief_fixes.items():
                    if (fo, fa) == (oname, aname) or (fo == "*" and fa == aname):
                        old = probs[fv]
                        probs[fv] = new
                        tr.note(why.format(sid=sid, old=old, new=new, value=fv))
                if abs(sum(probs.values()) - 1.0) > 1e-9:
                    raise SystemExit(f"{name}: belief of {sid} sums to {sum(probs.values())} after fixes")
                if (oname, aname) in real_by:
                    true = real_by[(oname, aname)]
                else:
                    true = max(values, key=lambda v: probs[v])
                    tr.note(f"{sid} has no entry in realState.json; its true value is the belief's "
                            f"most likely value \"{true}\".")
                if true not in values:
                    raise SystemExit(f"{sid}: true value {true} not among {values}")
            attr = {"name": aname, "values": values, "belief": probs, "true": true}
            key = (oname, aname)
            if key in sensor_kind:
                attr["sensor"] = {"reliability": 1.0 if sensor_kind[key] == "fixed" else "nominal"}
                for s in sensor_entries[key][:1]:
                    reading, n = s["value"]
                    if aname == "ability" and oname == ability_person:
                        reading = "able"
                    if reading != true:
                        tr.note(f"The sensor files start {sid} with the reading \"{reading}\" although the "
                                f"true value and the belief say \"{true}\"; that reading is dropped and "
                                "the sensor starts at the true value (every initial reading here is "
                                "the true value).")
                    if n != len(values):
                        tr.note(f"The sensor files give {sid} {n} possible values; it has "
                                f"{len(values)} ({', '.join(values)}); the value list is what counts.")
            else:
                attr["sensor"] = None
                tr.note(f"{sid} has no sensor in the source's sensor files and gets none here "
                        "(its evidence is uninformative); no step or method refers to it."
                        if not attr_used_later(ops, meths, oname, aname) else
                        f"{sid} has no sensor in the source's sensor files and gets none here.")
            attrs.append(attr)
            attr_values[sid] = values
        objects.append({"name": oname, "text": object_text(oname), "attributes": attrs})

    for key in sorted(set(real_by) - state_keys):
        tr.note(f"realState.json has {key[0]}.{key[1]}, which the belief (state.json) does not have; "
                "it is dropped (the belief's attribute set is used).")
    for key in sorted(set(sensor_kind) - state_keys):
        tr.note(f"The sensor files have {key[0]}.{key[1]}, which the belief does not have; dropped.")

    def convert_conditions(cond: dict, where: str, allow_lists: bool) -> dict:
        out = {}
        for oname, attrs in cond.items():
            for aname, v in attrs.items():
                sid = f"{oname}.{aname}"
                if sid not in attr_values:
                    raise SystemExit(f"{where}: unknown attribute {sid}")
                if aname == "ability" and oname == ability_person:
                    if v != ABILITY_REQUIREMENT:
                        raise SystemExit(f"{where}: unexpected ability requirement {v}")
                    v = "able"
                if v not in attr_values[sid]:
                    raise SystemExit(f"{where}: {sid} has no value {v}")
                out[sid] = v
        return out

    # --- steps (operator.json order)
    steps = []
    step_parents_declared = {}
    for op in ops.objects:
        sname = op["st_name"]
        steps.append({
            "name": sname,
            "text": step_text(sname),
            "precondition": convert_conditions(op["precondition"], sname, True),
            "effect": convert_conditions(op["effect"], sname, False),
        })
        step_parents_declared[sname] = list(op.get("parent", []))

    # --- methods (method.json order)
    methods = []
    method_parents_declared = {}
    dec_mismatches = []
    for m in meths.objects:
        mname = m["m_name"]
        pres, subs = m["precondition"], m["subtasks"]
        if len(pres) != len(subs):
            raise SystemExit(f"{mname}: {len(pres)} preconditions for {len(subs)} subtask lists")
        branches = []
        for bi, (pre, body) in enumerate(zip(pres, subs)):
            subtasks = []
            for child, rel in body.items():
                st = {"task": child}
                if rel.get("pre"):
                    st["after"] = list(rel["pre"])
                subtasks.append(st)
                inverse = [c for c, r in body.items() if child in r.get("pre", [])]
                if sorted(rel.get("dec", [])) != sorted(inverse):
                    dec_mismatches.append(
                        f"{mname} branch {bi}: {child} lists dec {json.dumps(rel.get('dec', []))} "
                        f"but the siblings that must follow it (the inverse of pre) are {json.dumps(inverse)}")
            branches.append({"precondition": convert_conditions(pre, f"{mname}/{bi}", True),
                             "subtasks": subtasks})
        meth = {"name": mname, "text": method_text(mname), "goal": bool(m.get("start_action"))}
        if meth["goal"]:
            meth["start_steps"] = list(m["start_action"])
        meth["branches"] = branches
        methods.append(meth)
        method_parents_declared[mname] = list(m.get("parent", []))

    if dec_mismatches:
        tr.note("The source's `dec` lists (successors) are not kept: they are derived as the inverse "
                "of `after` (the source's `pre`). Checking them against that inverse found "
                f"{len(dec_mismatches)} mismatch(es); the `pre` lists were kept: "
                + "; ".join(dec_mismatches) + ".")
    else:
        tr.note("The source's `dec` lists (successors) are not kept: they are derived as the inverse "
                "of `after` (the source's `pre`). Every `dec` list in the source is exactly that "
                "inverse.")

    # --- parents: derived from the method trees; compare with the source's declared fields.
    derived: dict[str, list[str]] = {}
    for meth in methods:
        for br in meth["branches"]:
            for st in br["subtasks"]:
                lst = derived.setdefault(st["task"], [])
                if meth["name"] not in lst:
                    lst.append(meth["name"])
    quirks = []
    for sname, declared in step_parents_declared.items():
        if sorted(declared) != sorted(derived.get(sname, [])):
            quirks.append(f"{sname} declares {json.dumps(declared)}, its methods are "
                          f"{json.dumps(derived.get(sname, []))}")
    for mname, declared in method_parents_declared.items():
        if sorted(declared) != sorted(derived.get(mname, [])):
            quirks.append(f"method {mname} declares {json.dumps(declared)}, its methods are "
                          f"{json.dumps(derived.get(mname, []))}")
    text = ("The source's `parent` fields are not used: a task's parents are derived from the "
            "method trees (the methods whose branches list it).")
    if quirks:
        text += " The declared fields differ from the trees for: " + "; ".join(quirks) + "."
    else:
        text += " The declared fields agree with the trees."
    tr.note(text)
    tr.note("Method branches: the source's precondition[i] pairs with subtasks[i]; a child's `pre` "
            "list became `after`. Goals are the methods with a non-empty start_action, whose list "
            "became start_steps.")

    doc = {
        "format": "d4gr-domain",
        "version": 1,
        "name": name,
        "title": title,
        "notes": tr.notes,
        "default_reliability": 0.9,
        "objects": objects,
        "steps": steps,
        "methods": methods,
    }
    return doc, tr


def attr_used_later(ops: KBFile, meths: KBFile, oname: str, aname: str) -> bool:
    for op in ops.objects:
        for part in ("precondition", "effect"):
            if aname in op[part].get(oname, {}):
                return True
    for m in meths.objects:
        for pre in m["precondition"]:
            if aname in pre.get(oname, {}):
                return True
    return False


# ----------------------------------------------------------------------------------------------
# Partial-order plan tracker over a translated domain
# ----------------------------------------------------------------------------------------------
#
# A goal instance's progress is a set of "paths": a path names one primitive slot in the goal's
# tree as a tuple of (branch index, slot index) pairs, from the goal down to the step. A method
# node's branch is the one its done paths go through (free while none does).


class Model:
    def __init__(self, doc: dict):
        self.name = doc["name"]
        self.steps = {s["name"]: s for s in doc["steps"]}
        self.step_order = [s["name"] for s in doc["steps"]]
        self.methods = {m["name"]: m for m in doc["methods"]}
        self.goals = [m["name"] for m in doc["methods"] if m["goal"]]
        self.initial = {f"{o['name']}.{a['name']}": a["true"] for o in doc["objects"] for a in o["attributes"]}
        # per method, per branch: the subtask names and the transitive `after` closure
        self.subs, self.after, self.follows = {}, {}, {}
        for m in doc["methods"]:
            self.subs[m["name"]], self.after[m["name"]], self.follows[m["name"]] = [], [], []
            for br in m["branches"]:
                names = [st["task"] for st in br["subtasks"]]
                after = [[names.index(a) for a in st.get("after", [])] for st in br["subtasks"]]
                closure = []
                for i in range(len(names)):
                    seen, todo = set(), list(after[i])
                    while todo:
                        j = todo.pop()
                        if j not in seen:
                            seen.add(j)
                            todo.extend(after[j])
                    closure.append(seen)  # the slots that must precede slot i
                self.subs[m["name"]].append(names)
                self.after[m["name"]].append(after)
                self.follows[m["name"]].append(closure)

    def is_step(self, task: str) -> bool:
        return task in self.steps

    def holds(self, cond: dict, world: dict) -> bool:
        for sid, v in cond.items():
            allowed = v if isinstance(v, list) else [v]
            if world[sid] not in allowed:
                return False
        return True

    # -- tree walking
    def node(self, goal: str, prefix: tuple) -> str:
        m = goal
        for b, i in prefix:
            m = self.subs[m][b][i]
        return m

    def branch_of(self, prefix: tuple, done) -> int | None:
        k = len(prefix)
        for p in done:
            if p[:k] == prefix:
                return p[k][0]
        return None

    def complete(self, goal: str, prefix: tuple, done) -> bool:
        m = self.node(goal, prefix)
        if self.is_step(m):
            return prefix in done
        b = self.branch_of(prefix, done)
        if b is None:
            return False
        return all(self.complete(goal, prefix + ((b, i),), done) for i in range(len(self.subs[m][b])))

    def enabled(self, goal: str, done, prefix: tuple = ()) -> list[tuple[str, tuple]]:
        """The (step, path) pairs that may come next in this instance."""
        m = self.node(goal, prefix)
        b0 = self.branch_of(prefix, done)
        branches = [b0] if b0 is not None else range(len(self.subs[m]))
        out = []
        for b in branches:
            names = self.subs[m][b]
            for i, child in enumerate(names):
                p = prefix + ((b, i),)
                if self.complete(goal, p, done):
                    continue
                if not all(self.complete(goal, prefix + ((b, j),), done) for j in self.after[m][b][i]):
                    continue
                if self.is_step(child):
                    out.append((child, p))
                else:
                    out.extend(self.enabled(goal, done, p))
        return out

    def occurrences(self, goal: str, step: str, done, prefix: tuple = ()) -> list[tuple]:
        """Paths of `step` in the goal's tree, under the branches already chosen."""
        m = self.node(goal, prefix)
        b0 = self.branch_of(prefix, done)
        branches = [b0] if b0 is not None else range(len(self.subs[m]))
        out = []
        for b in branches:
            for i, child in enumerate(self.subs[m][b]):
                p = prefix + ((b, i),)
                if self.is_step(child):
                    if child == step:
                        out.append(p)
                else:
                    out.extend(self.occurrences(goal, step, done, p))
        return out

    def goal_branch_ok(self, goal: str, path: tuple, world: dict) -> bool:
        """The goal's own branch precondition (the branch the path goes through) holds."""
        b = path[0][0]
        return self.holds(self.methods[goal]["branches"][b]["precondition"], world)

    def follows_path(self, goal: str, s: tuple, d: tuple) -> bool:
        """True if path d must come after path s in the goal's partial order."""
        k = 0
        while k < min(len(s), len(d)) and s[k] == d[k]:
            k += 1
        if k >= len(s) or k >= len(d) or s[k][0] != d[k][0]:
            return False
        m = self.node(goal, s[:k])
        return s[k][1] in self.follows[m][d[k][0]][d[k][1]]

    def replay(self, goal: str, steps: list[str], world0: dict) -> list[frozenset]:
        """Every progress state of `goal` that executes exactly `steps` in order."""
        states = [frozenset()]
        for i, s in enumerate(steps):
            nxt = []
            for done in states:
                for step, p in self.enabled(goal, done):
                    if step == s and (i > 0 or self.goal_branch_ok(goal, p, world0)):
                        nd = done | {p}
                        if nd not in nxt:
                            nxt.append(nd)
            states = nxt
            if not states:
                break
        return states


class Inst:
    """One goal instance of the person's true plan."""

    def __init__(self, goal: str):
        self.goal = goal
        self.done: dict[tuple, int] = {}  # path -> time it was done
        self.world0: dict | None = None  # world just before its first (current) step
        self.ever: list[str] = []

    def copy(self) -> "Inst":
        c = Inst(self.goal)
        c.done = dict(self.done)
        c.world0 = self.world0
        c.ever = list(self.ever)
        return c

    def history(self) -> list[str]:
        return [p for p, _ in sorted(self.done.items(), key=lambda kv: kv[1])]


class TState:
    def __init__(self, model: Model):
        self.insts: list[Inst] = []
        self.next_goal = 0
        self.world = dict(model.initial)
        self.setter: dict[str, list[tuple[int, tuple]]] = {}

    def copy(self) -> "TState":
        c = TState.__new__(TState)
        c.insts = [i.copy() for i in self.insts]
        c.next_goal = self.next_goal
        c.world = dict(self.world)
        c.setter = {k: list(v) for k, v in self.setter.items()}
        return c


class Tracker:
    """Finds the parse of a case: which true goal instance(s) each step advances, and which steps
    are mistakes. A step is a mistake exactly when it fits no instance (ongoing, or the next goal
    to start); among the ways to fit the steps, the parse with the fewest mistakes that completes
    every true goal wins, preferring single assignments over shared ones and ongoing goals over
    new ones."""

    def __init__(self, model: Model, true_goals: list[str], steps: list[str]):
        self.m = model
        self.goals = true_goals
        self.steps = steps
        self.best = None

    def complete(self, inst: Inst) -> bool:
        return self.m.complete(inst.goal, (), inst.done)

    def options(self, st: TState, step: str):
        per_inst = []
        for k, inst in enumerate(st.insts):
            if self.complete(inst):
                continue
            paths = [p for s, p in self.m.enabled(inst.goal, inst.done) if s == step]
            if paths:
                per_inst.append((k, paths))
        starts = []
        j = st.next_goal
        while j < len(self.goals):
            g = self.goals[j]
            if step not in self.m.methods[g].get("start_steps", []):
                break
            paths = [p for s, p in self.m.enabled(g, frozenset()) if s == step
                     and self.m.goal_branch_ok(g, p, st.world)]
            if not paths:
                break
            starts.append(paths)
            j += 1
        # combinations: each ongoing instance skipped or given one path; plus 0..len(starts)
        # consecutive new goals. Fewer assignments first; ongoing before new.
        combos = [[]]
        for k, paths in per_inst:
            combos = [c + [(k, None)] for c in combos] + [c + [(k, p)] for c in combos for p in paths]
        start_combos = [[]]
        for n in range(1, len(starts) + 1):
            nxt = []
            for c in start_combos:
                if len(c) == n - 1:
                    nxt.extend(c + [p] for p in starts[n - 1])
            start_combos.extend(nxt)
        out = []
        for c in combos:
            assigned = [(k, p) for k, p in c if p is not None]
            for s in start_combos:
                if assigned or s:
                    out.append((assigned, s))
        out.sort(key=lambda o: (len(o[0]) + len(o[1]), len(o[1])))
        return out

    def apply_correct(self, st: TState, t: int, step: str, assigned, starts) -> TState:
        st = st.copy()
        targets = list(assigned)
        for p in starts:
            st.insts.append(Inst(self.goals[st.next_goal]))
            st.next_goal += 1
            targets.append((len(st.insts) - 1, p))
        for k, p in targets:
            inst = st.insts[k]
            if not inst.done:
                inst.world0 = dict(st.world)
            inst.done[p] = t
            inst.ever.append(step)
        for sid, v in self.m.steps[step]["effect"].items():
            st.world[sid] = v
            st.setter[sid] = list(targets)
        return st

    def premature_in(self, st: TState, step: str) -> list[int]:
        out = []
        for k, inst in enumerate(st.insts):
            if self.complete(inst):
                continue
            occ = [p for p in self.m.occurrences(inst.goal, step, inst.done) if p not in inst.done]
            if occ:
                out.append(k)
        return out

    def apply_wrong(self, st: TState, step: str) -> TState:
        st = st.copy()
        premature = self.premature_in(st, step)
        for sid, v in self.m.steps[step]["effect"].items():
            if st.world[sid] != v:
                for k, p in st.setter.get(sid, []):
                    inst = st.insts[k]
                    if k in premature and p in inst.done:
                        # the mistake undoes a done step of this instance: that step and every
                        # done step that had to follow it are no longer done.
                        for d in [d for d in inst.done if d == p or self.m.follows_path(inst.goal, p, d)]:
                            del inst.done[d]
                st.setter[sid] = []
            st.world[sid] = v
        return st

    def search(self):
        self.best = None
        self._dfs(TState(self.m), 0, 0, [])
        if self.best is None:
            raise SystemExit(f"{self.m.name}: no parse of {self.steps} with goals {self.goals}")
        return self.best

    def _dfs(self, st: TState, t: int, wrongs: int, trail: list):
        if self.best is not None and wrongs >= self.best[0]:
            return
        if t == len(self.steps):
            if st.next_goal == len(self.goals) and all(self.complete(i) for i in st.insts):
                self.best = (wrongs, list(trail))
            return
        step = self.steps[t]
        options = self.options(st, step)
        for assigned, starts in options:
            ns = self.apply_correct(st, t, step, assigned, starts)
            trail.append(("ok", assigned, len(starts), ns))
            self._dfs(ns, t + 1, wrongs, trail)
            trail.pop()
        if options:
            return  # a step that fits the plan is never counted as a mistake
        ns = self.apply_wrong(st, step)
        trail.append(("wrong", [], 0, ns))
        self._dfs(ns, t + 1, wrongs + 1, trail)
        trail.pop()


def label_goals(model: Model, label: int | None, goal_numbers: dict[int, list[str]]) -> list[str] | None:
    if label is None:
        return None
    if label in (0, 9):
        return []
    return list(goal_numbers[label])


class CaseLabels:
    """Per-step labels of one case from its best parse."""

    def __init__(self, model: Model, true_goals, steps, f_labels, goal_numbers):
        self.m = model
        self.goals = true_goals
        self.steps = steps
        tracker = Tracker(model, true_goals, steps)
        self.tracker = tracker
        self.wrong_count, trail = tracker.search()
        self.trail = trail
        self.states = [TState(model)] + [x[3] for x in trail]  # states[t+1] = after step t
        self.wrong = [x[0] == "wrong" for x in trail]
        self.derived = [self.derive_goals(t) for t in range(len(steps))]
        given = [label_goals(model, lab, goal_numbers) for lab in f_labels]
        self.goal_labels = [g if g is not None else d for g, d in zip(given, self.derived)]
        self.next = [self.next_steps(t) for t in range(len(steps))]

    # which instances a correct step advanced (indices into states[t+1].insts)
    def targets(self, t: int) -> list[int]:
        kind, assigned, n_start, after = self.trail[t]
        if kind != "ok":
            return []
        before = self.states[t]
        return [k for k, _ in assigned] + list(range(len(before.insts), len(before.insts) + n_start))

    def alternatives(self, st: TState, k: int) -> list[str]:
        """Other goals the instance's done steps are consistent with (the recogniser cannot tell)."""
        inst = st.insts[k]
        if not inst.done:
            return []
        hist = [self.stepname(inst, p) for p in inst.history()]
        busy = {o.goal for j, o in enumerate(st.insts) if j != k and not self.tracker.complete(o)}
        out = []
        for g in self.m.goals:
            if g == inst.goal or g in busy:
                continue
            if self.m.replay(g, hist, inst.world0):
                out.append(g)
        return out

    def stepname(self, inst: Inst, path: tuple) -> str:
        return self.m.node(inst.goal, path)

    def derive_goals(self, t: int) -> list[str]:
        """F's labelling rule, reconstructed: 0 (undetermined) on a step that begins a goal
        instance, 9 (undetermined) on the step that completes one, otherwise the goals the
        advanced instance could still be (e.g. -1 = tea or coffee)."""
        before, after = self.states[t], self.states[t + 1]
        kind = self.trail[t][0]
        if kind == "wrong":
            # a mistake: what the interrupted instance could be, judged before the mistake
            pre = self.tracker.premature_in(before, self.steps[t])
            ks = pre or [max((k for k, i in enumerate(before.insts) if i.done and not self.tracker.complete(i)),
                             key=lambda k: max(before.insts[k].done.values()), default=None)]
            ks = [k for k in ks if k is not None]
            return self.order({before.insts[k].goal for k in ks} |
                              {g for k in ks for g in self.alternatives(before, k)})
        ks = self.targets(t)
        if any(k >= len(before.insts) or not before.insts[k].done for k in ks):
            return []
        if any(self.tracker.complete(after.insts[k]) for k in ks):
            return []
        return self.order({after.insts[k].goal for k in ks} | {g for k in ks for g in self.alternatives(after, k)})

    def order(self, goals) -> list[str]:
        return [g for g in self.m.goals if g in goals]

    def future_paths(self, t: int, k: int) -> list[tuple]:
        """Paths instance k will take after time t (to keep only the branch the person uses)."""
        final = self.states[-1]
        if k >= len(final.insts):
            return []
        out = []
        for st in self.states[t + 1:]:
            if k < len(st.insts):
                out.extend(p for p, when in st.insts[k].done.items() if when > t)
        return out

    @staticmethod
    def conflicts(e: tuple, f: tuple) -> bool:
        for (eb, ei), (fb, fi) in zip(e, f):
            if eb != fb:
                return True
            if ei != fi:
                return False
        return False

    def effects_hold(self, step: str, world: dict) -> bool:
        return all(world[sid] == v for sid, v in self.m.steps[step]["effect"].items())

    def next_steps(self, t: int) -> list[str]:
        if t == len(self.steps) - 1:
            return []
        before, st = self.states[t], self.states[t + 1]
        # Goals whose plans may supply the prediction besides the true one: those the step's goal
        # label allows; any goal when the label is undetermined or the step begins an instance.
        begins = self.trail[t][0] == "ok" and any(
            k >= len(before.insts) or not before.insts[k].done for k in self.targets(t))
        allowed = set(self.m.goals) if begins else (set(self.goal_labels[t]) or set(self.m.goals))
        out = set()
        completed_now = []
        for k, inst in enumerate(st.insts):
            was_complete = k < len(before.insts) and self.tracker.complete(before.insts[k])
            if self.tracker.complete(inst):
                if not was_complete:
                    completed_now.append(k)
                continue
            fut = self.future_paths(t, k)
            for s, p in self.m.enabled(inst.goal, inst.done):
                if not any(self.conflicts(p, f) for f in fut):
                    out.add(s)
        for k, inst in enumerate(st.insts):
            if self.tracker.complete(inst) and k not in completed_now:
                continue
            hist = [self.stepname(inst, p) for p in inst.history()]
            for g in self.alternatives(st, k):
                if g not in allowed:
                    continue
                for done in self.m.replay(g, hist, inst.world0):
                    for s, _ in self.m.enabled(g, done):
                        if not self.effects_hold(s, st.world):
                            out.add(s)
        ongoing = [i for i in st.insts if not self.tracker.complete(i)]
        if (completed_now or not ongoing) and st.next_goal < len(self.goals):
            g = self.goals[st.next_goal]
            k = len(st.insts)
            fut = self.future_paths(t, k)
            for s, p in self.m.enabled(g, frozenset()):
                if not any(self.conflicts(p, f) for f in fut):
                    out.add(s)
        return [s for s in self.m.step_order if s in out]


# ----------------------------------------------------------------------------------------------
# Case tables (facts read from the case files, §6.1/§6.2 of the spec and the .md notes)
# ----------------------------------------------------------------------------------------------

SC, MC, SW, MW = ("single_goal_correct_steps", "multiple_goals_correct_steps",
                  "single_goal_wrong_steps", "multiple_goals_wrong_steps")

W_, T_, C_ = "wash_hand", "make_tea", "make_coffee"
KITCHEN_CASES = {
    # case: (true goals in the order pursued, category, expected wrong indices, title)
    1: ([W_], SC, [], "wash hands"),
    2: ([T_], SC, [], "make tea"),
    3: ([C_], SC, [], "make coffee"),
    4: ([W_, C_], MC, [], "wash hands while making coffee; the faucet is shared by both"),
    5: ([W_, C_], MC, [], "wash hands, then make coffee; the faucet goes on for the kettle before drying"),
    6: ([C_, W_], MC, [], "make coffee, washing hands while the kettle heats"),
    7: ([W_], SW, [2], "wash hands; the faucet is turned off too early"),
    8: ([W_], SW, [2, 3], "wash hands; the soap is used three times"),
    9: ([W_], SW, [2, 3, 7], "wash hands; soap repeated, faucet turned off too early, rinse repeated"),
    10: ([T_], SW, [1, 9, 10], "make tea; faucet turned off too early, tea box reopened and closed too early"),
    11: ([W_, C_], MW, [3, 14], "wash hands, then make coffee; rinse repeated, coffee box closed too early"),
    12: ([C_, W_], MW, [5, 8, 10],
         "make coffee, washing hands meanwhile; faucet turned off too early, soap and rinse repeated"),
    13: ([C_], SW, [3, 4, 5], "make coffee; the kettle is filled a second time"),
    14: ([T_], SW, [7, 8], "make tea; the tea box is opened three times"),
    15: ([C_], SW, [7, 8], "make coffee; the coffee box is opened three times"),
}
W_CASE9_TITLE = ("wash hands; soap repeated, faucet turned off too early, rinse repeated, "
                 "hands dried before the faucet is off")

R_, O_, U_, H_, P_ = ("stack_word_ROTE", "stack_word_TONE", "stack_word_TUNE", "stack_word_HAWK",
                      "stack_word_CAPSTONE")
BLOCKS_CASES = {
    1: ([R_], SC, [], "spell ROTE"),
    2: ([O_], SC, [], "spell TONE"),
    3: ([U_], SC, [], "spell TUNE"),
    4: ([H_], SC, [], "spell HAWK"),
    5: ([P_], SC, [], "spell CAPSTONE"),
    6: ([O_, H_], MC, [], "spell TONE, then HAWK"),
    7: ([R_, H_], MC, [], "spell ROTE, then HAWK"),
    8: ([U_, H_], MC, [], "spell TUNE, then HAWK"),
    9: ([P_, H_], MC, [], "spell CAPSTONE, then HAWK"),
    10: ([H_, P_], MC, [], "spell HAWK, then CAPSTONE"),
    11: ([U_], SW, [4, 5], "spell TUNE; W is put on K after U on N"),
    12: ([O_], SW, [4, 5], "spell TONE; W is put on K after O on N"),
    13: ([P_], SW, [4, 5], "spell CAPSTONE; W is put on K after O on N"),
    14: ([U_, H_], MW, [4, 5, 11, 12], "spell TUNE, then HAWK; U is put down three times, A picked up three times"),
    15: ([P_], SW, [4, 5, 11, 12], "spell CAPSTONE; O is put down three times, P picked up three times"),
    16: ([U_, H_], MW, [2, 3], "spell TUNE, then HAWK; R is put on O after N on E"),
    17: ([U_, H_], MW, [10, 11], "spell TUNE, then HAWK; R is put on O after A on W"),
    18: ([U_, H_], MW, [8, 9], "spell TUNE, then HAWK; R is put on O after W on K"),
    19: ([U_, H_], MW, [4, 5], "spell TUNE, then HAWK; R is put on O after U on N"),
    20: ([O_, H_], MW, [5, 6, 9, 10], "spell TONE, then HAWK; T and W are picked up three times"),
    21: ([R_, H_], MW, [5, 6, 13, 14], "spell ROTE, then HAWK; R and H are picked up three times"),
    22: ([P_, H_], MW, [7, 8, 15, 16], "spell CAPSTONE, then HAWK; S and C are picked up three times"),
    23: ([U_], SW, [2, 3], "spell TUNE; W is put on K after N on E"),
    24: ([O_], SW, [2, 3], "spell TONE; W is put on K after N on E"),
    25: ([R_], SW, [2, 3], "spell ROTE; W is put on K after T on E"),
    26: ([R_], SW, [4, 5], "spell ROTE; W is put on K after O on T"),
    27: ([H_], SW, [4, 5], "spell HAWK; T is put on E after A on W"),
    28: ([H_], SW, [2, 3], "spell HAWK; T is put on E after W on K"),
    29: ([P_], SW, [4, 5], "spell CAPSTONE; O is put on N a second time"),
    30: ([O_, H_], MW, [4, 5], "spell TONE, then HAWK; R is put on O after O on N"),
}

KITCHEN_NUMBERS = {1: [W_], 2: [T_], 3: [C_], -1: [T_, C_]}
BLOCKS_NUMBERS = {1: [R_], 2: [O_], 3: [U_], 4: [H_], 5: [P_]}


# ----------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------


def dumps(value, indent: int = 0) -> str:
    """2-space indented JSON; arrays of scalars and small flat objects stay on one line."""
    pad = "  " * indent

    def scalar(v):
        return json.dumps(v, ensure_ascii=False)

    def is_scalar(v):
        return not isinstance(v, (dict, list))

    def flat(v):
        if isinstance(v, list):
            return all(is_scalar(x) for x in v)
        return all(is_scalar(x) or (isinstance(x, list) and flat(x)) for x in v.values())

    def inline(v):
        if isinstance(v, list):
            return "[" + ", ".join(inline(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{scalar(k)}: {inline(x)}" for k, x in v.items()) + "}"
        return scalar(v)

    if is_scalar(value):
        return scalar(value)
    if not value:
        return "[]" if isinstance(value, list) else "{}"
    if flat(value) and len(pad) + len(inline(value)) <= 100:
        return inline(value)
    if isinstance(value, list):
        items = [pad + "  " + dumps(x, indent + 1) for x in value]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    items = [pad + "  " + scalar(k) + ": " + dumps(x, indent + 1) for k, x in value.items()]
    return "{\n" + ",\n".join(items) + "\n" + pad + "}"


class Writer:
    def __init__(self, out_dir: str, check: bool):
        self.out_dir = out_dir
        self.check = check
        self.changed: list[str] = []
        self.written: list[str] = []

    def write(self, rel: str, doc):
        path = os.path.join(self.out_dir, rel)
        text = dumps(doc) + "\n"
        json.loads(text)  # sanity: valid JSON
        old = open(path, encoding="utf-8").read() if os.path.exists(path) else None
        if old != text:
            self.changed.append(rel)
            if not self.check:
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "w", encoding="utf-8", newline="\n") as f:
                    f.write(text)
        self.written.append(rel)


def scenario_doc(domain: str, case: int, title: str, category: str, goals, labels: CaseLabels, notes):
    doc = {"format": "d4gr-scenario", "version": 1, "domain": domain, "case": case, "title": title,
           "category": category, "goals": list(goals)}
    if notes:
        doc["notes"] = notes
    steps = []
    for t, s in enumerate(labels.steps):
        item = {"step": s}
        if labels.wrong[t]:
            item["wrong"] = True
        item["goals"] = labels.goal_labels[t]
        item["next"] = labels.next[t]
        steps.append(item)
    doc["steps"] = steps
    return doc


def read_desired(path: str):
    out = []
    for ln in read_lines(path):
        g, n = ln.split("#", 1)
        out.append((ast.literal_eval(g), ast.literal_eval(n)))
    return out


def desired_goal_set(ids) -> list[str] | None:
    names = {1: [W_], 2: [T_], 3: [C_], -1: [T_, C_]}
    out = []
    for i in ids:
        if i not in names:
            return None  # e.g. the [-3] typo
        out.extend(names[i])
    return [g for g in (W_, T_, C_) if g in out]


def compare_desired(tag: str, case: int, labels: CaseLabels, desired, out: list[str], w_steps=None):
    """Compares with a DesiredResult file (written for W's sequence: where F's sequence departs
    from W's, only the common prefix is compared)."""
    if len(desired) != len(labels.steps):
        out.append(f"  {tag} Case{case}: {len(desired)} desired lines for {len(labels.steps)} steps")
        return
    for t, (dg, dn) in enumerate(desired):
        if w_steps is not None and labels.steps[:t + 1] != w_steps[:t + 1]:
            out.append(f"  {tag} Case{case} from step {t}: sequence differs from W's; not compared")
            break
        ours_n, ours_g = labels.next[t], labels.goal_labels[t]
        if sorted(dn) != sorted(ours_n):
            out.append(f"  {tag} Case{case} step {t} {labels.steps[t]}: next desired {sorted(dn)} ours {ours_n}")
        dgs = desired_goal_set(dg)
        if dgs is None:
            out.append(f"  {tag} Case{case} step {t} {labels.steps[t]}: desired goal ids {dg} not interpretable")
        elif dgs != ours_g:
            out.append(f"  {tag} Case{case} step {t} {labels.steps[t]}: goals desired {dgs} ours {ours_g}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reference", nargs="?", default=os.path.join(REPO, "..", "shared", "reference"))
    ap.add_argument("--out", default=os.path.join(REPO, "domains"))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    ref = os.path.abspath(args.reference)
    F = os.path.join(ref, "d4gr-2023")
    W = os.path.join(ref, "wang2017-kitchen")
    writer = Writer(os.path.abspath(args.out), args.check)
    report: list[str] = []

    # --- domains
    kitchen, kt = translate_kb(
        os.path.join(F, "KnowledgeBase_kitchen_domain"), "kitchen",
        "Kitchen: wash hands, make tea or coffee",
        "Translated from the final D4GR code's kitchen knowledge base (F, 2023: "
        "KnowledgeBase_kitchen_domain) by tools/translate_reference.py.",
        lambda o: KITCHEN_OBJECT_TEXT[o], lambda s: KITCHEN_STEP_TEXT[s], lambda m: KITCHEN_METHOD_TEXT[m],
        {}, ability_person="person_1")
    blocks, bt = translate_kb(
        os.path.join(F, "KnowledgeBase_block_domain"), "blocks",
        "Blocks: spell ROTE, TONE, TUNE, HAWK or CAPSTONE",
        "Translated from the final D4GR code's blocks knowledge base (F, 2023: "
        "KnowledgeBase_block_domain: method.json, operator.json, state.json, realState.json, "
        "sensor_reliability/) by tools/translate_reference.py. The unused alternatives "
        "method_all.json, operator_all.json and method_no_tone.json are not translated.",
        blocks_object_text, blocks_step_text, blocks_method_text,
        {("*", "on_table", "no"): (0.001, "{sid}: the source belief is yes 0.999, no {old} (sum 0.9991); "
                                   "no is set to {new} so that it sums to 1."),
         ("*", "clear", "no"): (0.001, "{sid}: the source belief is yes 0.999, no {old} (sum 0.9991); "
                                "no is set to {new} so that it sums to 1.")})
    wang, wt = translate_kb(
        os.path.join(W, "KnowledgeBase"), "wang2017-kitchen",
        "Kitchen, Wang & Hoey 2017 knowledge base: wash hands, make tea or coffee",
        "Translated from Wang's original HTN-GRP-PO kitchen knowledge base (W, 2017: KnowledgeBase/) "
        "by tools/translate_reference.py. It differs from the kitchen domain in wash_hand's "
        "ordering: dry_hand only needs clean_hand, so turning the faucet off and drying the "
        "hands may come in either order.",
        lambda o: KITCHEN_OBJECT_TEXT[o], lambda s: KITCHEN_STEP_TEXT[s], lambda m: KITCHEN_METHOD_TEXT[m],
        {("kettle_1", "water_hot", "no"): (0.999, "{sid}: the source belief is yes 0.001, no {old} "
                                           "(sum 0.01, a typo); no is set to {new} as in the later "
                                           "knowledge bases.")},
        ability_person="person_1")
    # Compact the per-attribute notes of the blocks domain (26 identical sentences otherwise).
    bt.notes[:] = compact_blocks_notes(bt.notes)
    bt.note("Goals are in method.json order (ROTE, TONE, CAPSTONE, TUNE, HAWK). The source's "
            "test-case labels number them 1-5 as ROTE, TONE, TUNE, HAWK, CAPSTONE, which is also "
            "the order in which its output lists the goal probabilities.")
    blocks["notes"] = bt.notes

    for doc in (kitchen, blocks, wang):
        check_domain(doc)
        writer.write(f"{doc['name']}.json", doc)
        sensors = sum(1 for o in doc["objects"] for a in o["attributes"] if a["sensor"])
        fixed = sum(1 for o in doc["objects"] for a in o["attributes"] if a["sensor"] and a["sensor"]["reliability"] == 1.0)
        report.append(f"{doc['name']}: {len(doc['objects'])} objects, "
                      f"{sum(len(o['attributes']) for o in doc['objects'])} attributes, {sensors} sensors "
                      f"({fixed} fixed 1.0, {sensors - fixed} nominal), {len(doc['steps'])} steps, "
                      f"{len(doc['methods'])} methods, {sum(1 for m in doc['methods'] if m['goal'])} goals, "
                      f"{len(doc['notes'])} notes")

    km, bm, wm = Model(kitchen), Model(blocks), Model(wang)
    diffs: list[str] = []
    mismatch_f: list[str] = []

    # --- kitchen scenarios (F)
    f_kitchen = {}
    for case, (goals, category, expect_wrong, title) in KITCHEN_CASES.items():
        steps, labels = read_case(os.path.join(F, "TestCases_kitchen", f"Case{case}"))
        cl = CaseLabels(km, goals, steps, labels, KITCHEN_NUMBERS)
        check_wrong("kitchen", case, cl, expect_wrong)
        compare_labels("kitchen", case, cl, labels, mismatch_f)
        notes = []
        if case == 4:
            notes.append("F's Case4 has no goal labels (F never runs it); the per-step goals were "
                         "reconstructed from the sequence with the rule in scenarios/README.md. "
                         "turn_on_faucet_1 and turn_off_faucet_1 serve both goals at once.")
        if case == 12:
            notes.append("The wrong steps are indices 5, 8 and 10; the list [6, 8, 10] kept by an "
                         "earlier version of the code is off by one at its first entry.")
        f_kitchen[case] = cl
        writer.write(f"scenarios/kitchen/case{case:02d}.json",
                     scenario_doc("kitchen", case, title, category, goals, cl, notes))

    # --- W kitchen scenarios (W sequences, W knowledge base, labels of the same F sequences)
    w_kitchen = {}
    for case in range(1, 13):
        goals, category, expect_wrong, title = KITCHEN_CASES[case]
        steps = read_lines(os.path.join(W, "TestCases", f"Case{case}"))
        f_steps, f_labels = read_case(os.path.join(F, "TestCases_kitchen", f"Case{case}"))
        notes = ["Step sequence from W's TestCases; per-step goal labels taken from the same "
                 "sequence in F's TestCases_kitchen (position by position)."]
        if steps != f_steps:
            if case != 9 or len(steps) != len(f_steps):
                raise SystemExit(f"W Case{case} differs from F's unexpectedly")
            notes.append("W's sequence ends \"dry_hand, turn_off_faucet_1\" where F's ends "
                         "\"turn_off_faucet_1, dry_hand\"; the labels are F's by position (1 then 9).")
            title = W_CASE9_TITLE
        if case == 4:
            notes = ["No goal labels exist for this case in either source; the per-step goals "
                     "were reconstructed from the sequence (scenarios/README.md)."]
        cl = CaseLabels(wm, goals, steps, f_labels, KITCHEN_NUMBERS)
        check_wrong("wang2017-kitchen", case, cl, expect_wrong)
        w_kitchen[case] = cl
        if case == 12:
            notes.append("The wrong steps are indices 5, 8 and 10 (see the kitchen domain's Case12).")
        writer.write(f"scenarios/wang2017-kitchen/case{case:02d}.json",
                     scenario_doc("wang2017-kitchen", case, title, category, goals, cl, notes))

    # --- blocks scenarios (F)
    for case, (goals, category, expect_wrong, title) in BLOCKS_CASES.items():
        steps, labels = read_case(os.path.join(F, "TestCases_block", f"Case{case}"))
        cl = CaseLabels(bm, goals, steps, labels, BLOCKS_NUMBERS)
        check_wrong("blocks", case, cl, expect_wrong)
        compare_labels("blocks", case, cl, labels, mismatch_f)
        notes = []
        if case in (20, 21):
            notes.append("F's README category table leaves this case out; it is a multiple-goal "
                         "case with repeated steps, so it is filed as multiple_goals_wrong_steps.")
        writer.write(f"scenarios/blocks/case{case:02d}.json",
                     scenario_doc("blocks", case, title, category, goals, cl, notes))

    # --- cross-check against W's DesiredResult files
    for case in range(1, 13):
        path = os.path.join(W, "PerformanceEvaluation", f"Case{case}_DesiredResult.txt")
        if not os.path.exists(path):
            continue
        desired = read_desired(path)
        compare_desired("wang2017-kitchen", case, w_kitchen[case], desired, diffs)
        compare_desired("kitchen", case, f_kitchen[case], desired, diffs, w_kitchen[case].steps)

    print("\n".join(report))
    print(f"Differences from W's DesiredResult files ({len(diffs)}):")
    print("\n".join(diffs) if diffs else "  none")
    print(f"Steps where F's goal label differs from the reconstruction rule ({len(mismatch_f)}):")
    print("\n".join(mismatch_f) if mismatch_f else "  none")
    if args.check:
        if writer.changed:
            print("out of date: " + ", ".join(writer.changed))
            return 1
        print(f"{len(writer.written)} files up to date")
    else:
        print(f"{len(writer.written)} files written, {len(writer.changed)} changed")
    return 0


def compact_blocks_notes(notes: list[str]) -> list[str]:
    out, merged = [], {}
    for n in notes:
        m = re.fullmatch(r"(block[A-Z])\.(on_table|clear): the source belief is yes 0\.999, no 0\.0001 "
                         r"\(sum 0\.9991\); no is set to 0\.001 so that it sums to 1\.", n)
        if m:
            merged.setdefault(m.group(2), []).append(m.group(1))
            if len(merged) == 1 and len(merged[m.group(2)]) == 1:
                out.append("@belief@")
            continue
        out.append(n)
    text = ("Every block's on_table and clear beliefs are yes 0.999, no 0.0001 in the source "
            "(sum 0.9991); no is set to 0.001 so that they sum to 1 (" +
            ", ".join(f"{attr}: {len(blocks)} blocks" for attr, blocks in merged.items()) + ").")
    return [text if n == "@belief@" else n for n in out]


def check_domain(doc: dict):
    """Light self-check of the written document (the C++ loader is the real validator)."""
    attrs = {f"{o['name']}.{a['name']}": a for o in doc["objects"] for a in o["attributes"]}
    tasks = {s["name"] for s in doc["steps"]} | {m["name"] for m in doc["methods"]}
    for a in attrs.values():
        assert abs(sum(a["belief"].values()) - 1) < 1e-6, a
        assert a["true"] in a["values"]
    for s in doc["steps"]:
        for sid, v in list(s["precondition"].items()) + list(s["effect"].items()):
            assert v in attrs[sid]["values"], (s["name"], sid, v)
    for m in doc["methods"]:
        for br in m["branches"]:
            names = [st["task"] for st in br["subtasks"]]
            for st in br["subtasks"]:
                assert st["task"] in tasks
                for a in st.get("after", []):
                    assert a in names and a != st["task"]
        for s in m.get("start_steps", []):
            assert s in {x["name"] for x in doc["steps"]}


def check_wrong(domain: str, case: int, cl: CaseLabels, expect: list[int]):
    got = [t for t, w in enumerate(cl.wrong) if w]
    if got != expect:
        raise SystemExit(f"{domain} Case{case}: the tracker finds wrong steps {got}, expected {expect}")


def compare_labels(domain: str, case: int, cl: CaseLabels, labels, out: list[str]):
    for t, lab in enumerate(labels):
        if lab is None:
            continue
        given = label_goals(cl.m, lab, KITCHEN_NUMBERS if domain == "kitchen" else BLOCKS_NUMBERS)
        if given != cl.derived[t]:
            out.append(f"  {domain} Case{case} step {t} {cl.steps[t]}: F label {lab} -> {given}, rule gives {cl.derived[t]}")


if __name__ == "__main__":
    sys.exit(main())
