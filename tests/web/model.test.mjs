// The session model the pages fold the log into (web/src/session-model.js),
// without a browser: when a question stops being current, what the task tree
// marks, and that a resume which repeats items changes nothing.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { newSessionModel, applyItem, applyAll, describe, goalSummary } from '../../web/src/session-model.js';

const belief = (seq, extra = {}) => ({
  seq, time: 1000 + seq, kind: 'belief',
  data: {
    step: 1, entropy: 1.2,
    goals: [{ goal: 'wash_hand', text: 'wash your hands', probability: 0.7 }, { goal: 'make_tea', text: 'make tea', probability: 0.3 }],
    current_step: { candidates: [{ step: 'turn_on_faucet_1', text: 'turn on the faucet', probability: 0.9 }], other_happen: 0.1, wrong_step_suspected: false },
    next_steps: [{ step: 'use_soap', text: 'use the soap', probability: 0.6 }],
    open_question: null,
    ...extra,
  },
});
const sensor = (seq) => ({ seq, time: 1000 + seq, kind: 'sensor', data: { readings: { 'faucet_1.state': 'on' }, source: 'http' } });
const question = (seq, step = 'turn_on_faucet_1') => ({ seq, time: 1000 + seq, kind: 'question', data: { step, text: 'Did you just turn on the faucet?' } });
const speech = (seq, answer) => ({ seq, time: 1000 + seq, kind: 'speech', data: { text: answer, answer, applied: true } });
const instruction = (seq) => ({ seq, time: 1000 + seq, kind: 'instruction', data: { step: 'use_soap', text: 'Please use the soap.', probability: 0.6 } });

test('a question is current until an answer arrives', () => {
  const m = newSessionModel();
  applyAll(m, [sensor(1), question(2), belief(3, { open_question: { step: 'turn_on_faucet_1', text: 'Did you just turn on the faucet?' } })]);
  assert.equal(m.question.text, 'Did you just turn on the faucet?');
  applyItem(m, speech(4, 'no'));
  assert.equal(m.question, null);
  applyAll(m, [instruction(5), belief(6)]);
  assert.equal(m.instruction.text, 'Please use the soap.');
  assert.equal(m.steps.get('turn_on_faucet_1').state, 'denied');
});

test('the next sensor event closes an open question unanswered and retires the instruction', () => {
  const m = newSessionModel();
  applyAll(m, [sensor(1), question(2), instruction(3), belief(4, { open_question: { step: 'turn_on_faucet_1', text: 'Did you just turn on the faucet?' } })]);
  assert.ok(m.question);
  applyItem(m, sensor(5));
  assert.equal(m.question, null);
  assert.equal(m.instruction, null);
});

test("the belief's open_question is the server's word", () => {
  const m = newSessionModel();
  applyAll(m, [sensor(1), question(2), belief(3)]);  // open_question: null
  assert.equal(m.question, null);
});

test('a yes answer confirms the asked step; a suspected wrong step raises the warning', () => {
  const m = newSessionModel();
  applyAll(m, [sensor(1), question(2), belief(3, { open_question: { step: 'turn_on_faucet_1', text: 'q' } }), speech(4, 'yes'), belief(5)]);
  assert.equal(m.steps.get('turn_on_faucet_1').state, 'confirmed');
  applyItem(m, sensor(6));
  applyItem(m, belief(7, { current_step: { candidates: [{ step: 'turn_off_faucet_1', text: 'turn off the faucet', probability: 0.8 }], wrong_step_suspected: true } }));
  assert.equal(m.warning.step, 'turn_off_faucet_1');
  assert.equal(m.steps.get('turn_off_faucet_1').state, 'wrong');
  applyAll(m, [sensor(8), belief(9)]);
  assert.equal(m.warning, null);
});

test('replayed items after a resume are ignored', () => {
  const m = newSessionModel();
  const items = [sensor(1), question(2), belief(3), speech(4, 'yes'), belief(5)];
  applyAll(m, items);
  const before = JSON.stringify({ q: m.question, n: m.items.length, s: m.series.length });
  assert.equal(applyAll(m, items.slice(2)), 0);
  assert.equal(JSON.stringify({ q: m.question, n: m.items.length, s: m.series.length }), before);
  assert.equal(m.series.length, 1, 'the belief after the answer replaces its step\'s point');
  assert.equal(m.series[0].seq, 5);
  assert.equal(m.lastSeq, 5);
});

test('an end item ends the session', () => {
  const m = newSessionModel();
  applyAll(m, [sensor(1), question(2), { seq: 3, time: 0, kind: 'end', data: { source: 'http' } }]);
  assert.equal(m.ended, true);
  assert.equal(m.question, null);
});

test('timeline lines say what happened in words', () => {
  assert.match(describe(sensor(1)).text, /faucet_1\.state = on/);
  assert.match(describe(speech(2, 'yes')).text, /understood: yes/);
  assert.equal(describe(question(3)).who, 'Asked');
  assert.match(describe(belief(4)).text, /wash your hands \(70%\)/);
});

test('a finished goal shows as done instead of "none in progress"', () => {
  const zero = [{ goal: 'wash_hand', text: 'wash your hands', probability: 0 }, { goal: 'make_tea', text: 'make tea', probability: 0 }];
  assert.equal(goalSummary({ goals: zero }).text, 'none in progress');
  const done = { goals: zero, finished_goals: [{ goal: 'wash_hand', text: 'wash your hands', step: 5, finished_by: 'dry_hand', probability: 0.97 }] };
  assert.equal(goalSummary(done).text, 'wash your hands: done');
  assert.equal(goalSummary(done).top, null);
  // A goal in progress still comes first; a finished goal is never "in progress".
  const both = { goals: [{ goal: 'wash_hand', text: 'wash your hands', probability: 0.6 }, { goal: 'make_tea', text: 'make tea', probability: 0.4 }],
    finished_goals: done.finished_goals };
  assert.equal(goalSummary(both).text, 'make tea');
});
