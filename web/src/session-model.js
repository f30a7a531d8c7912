// session-model.js — what a page knows about one session, folded from its
// ordered log: event objects {seq, time, kind, id?, data}, the one shape the
// server emits them in (history items, WebSocket frames, the `events` of a
// step reply; docs/server.md "Events"). Pure: no DOM, no network; tests/web/model.test.mjs runs it
// under Node.
//
// The rules the pages rely on (docs/server.md, spec/product.md):
//  - a question is open until it is answered (speech) or until the next
//    sensor event closes it unanswered; a belief's `open_question` is the
//    server's own word on it and wins;
//  - an instruction is for the step after the one that prompted it: the next
//    sensor event means the person acted, so it is no longer current;
//  - a session ends with an `end` item.

export function newSessionModel() {
  return {
    lastSeq: 0,
    items: [],            // every applied item, in seq order
    question: null,       // {step, text, seq} when one is open
    lastAnswer: null,     // {text, answer, seq, question} for the most recent speech
    instruction: null,    // {step, text, probability, seq} when current
    belief: null,         // the latest belief event's data
    beliefSeq: 0,
    series: [],           // [{seq, step, entropy, top, topGoal}] one per belief
    steps: new Map(),     // step name -> {state: 'likely'|'confirmed'|'wrong'|'denied', seq}
    warning: null,        // {seq, step, text} while a wrong step is suspected
    ended: false,
    lastInputSeq: 0,
    stepBeliefDue: false, // a sensor event's belief is still to come
  };
}

export function goalsOf(belief) {
  return Array.isArray(belief?.goals) ? belief.goals : [];
}

// Goals the belief holds finished (issue 9), in the order they finished.
export function finishedOf(belief) {
  return Array.isArray(belief?.finished_goals) ? belief.finished_goals : [];
}

// The dashboard's "Most likely goal": the top goal in progress; once every
// goal's mass is spent, the finished ones ("wash your hands: done") rather than
// "none in progress".
export function goalSummary(belief) {
  const goals = goalsOf(belief);
  const done = finishedOf(belief);
  const top = goals.find((g) => g.probability > 0 && !done.some((f) => f.goal === g.goal)) || null;
  if (top) return { top, text: top.text || top.goal };
  if (done.length) return { top: null, text: done.map((f) => `${f.text || f.goal}: done`).join('; ') };
  return { top: null, text: goals.length ? 'none in progress' : '–' };
}

function topCandidate(belief) {
  const c = belief?.current_step?.candidates;
  return Array.isArray(c) && c.length > 0 ? c[0] : null;
}

function answerOf(data) {
  const a = data.answer ?? data.classification ?? data.understood ?? data.result;
  if (typeof a === 'string') return a;
  if (a && typeof a.answer === 'string') return a.answer;
  return null;
}

// Applies one item; returns false when it was already applied.
export function applyItem(m, item) {
  if (typeof item.seq === 'number') {
    if (item.seq <= m.lastSeq) return false;
    m.lastSeq = item.seq;
  }
  const p = item.data && typeof item.data === 'object' ? item.data : {};
  m.items.push(item);
  switch (item.kind) {
    case 'sensor':
      m.lastInputSeq = item.seq;
      m.stepBeliefDue = true;
      if (m.question) m.question = null;  // closed unanswered
      m.instruction = null;
      break;
    case 'speech': {
      m.lastInputSeq = item.seq;
      const answer = answerOf(p);
      const asked = m.question;
      m.lastAnswer = { text: p.text ?? '', answer, seq: item.seq, question: asked };
      // Speech answers the latest open question. "unclear" leaves it open only
      // if the server asks again, which it does with a new question item.
      m.question = null;
      if (asked && answer === 'yes') m.steps.set(asked.step, { state: 'confirmed', seq: item.seq });
      if (asked && answer === 'no') {
        const prev = m.steps.get(asked.step);
        if (!prev || prev.state === 'likely') m.steps.set(asked.step, { state: 'denied', seq: item.seq });
      }
      break;
    }
    case 'question': {
      const q = p.question ?? p;
      m.question = { step: q.step, text: q.text, seq: item.seq };
      break;
    }
    case 'instruction': {
      const i = p.instruction ?? p;
      m.instruction = { step: i.step, text: i.text, probability: i.probability, seq: item.seq };
      break;
    }
    case 'belief': {
      const b = p.belief ?? p;
      m.belief = b;
      m.beliefSeq = item.seq;
      if ('open_question' in b) {
        const oq = b.open_question;
        if (!oq) m.question = null;
        else if (!m.question || m.question.step !== oq.step) m.question = { step: oq.step, text: oq.text, seq: item.seq };
      }
      // One point per time step: a belief after an answer (same step) replaces
      // that step's point.
      const goals = goalsOf(b);
      const point = {
        seq: item.seq,
        step: typeof b.step === 'number' ? b.step : m.series.length + 1,
        entropy: typeof b.entropy === 'number' ? b.entropy : null,
        top: goals.length ? goals[0].probability : null,
        topGoal: goals.length ? goals[0].goal : null,
      };
      const lastPoint = m.series[m.series.length - 1];
      if (lastPoint && lastPoint.step === point.step) m.series[m.series.length - 1] = point;
      else m.series.push(point);
      // The belief right after a sensor event says which step that event was;
      // a belief after an answer repeats the same candidates, so only the
      // first one marks the tree.
      const cand = topCandidate(b);
      const wrong = !!b.current_step?.wrong_step_suspected;
      const fresh = m.stepBeliefDue;
      m.stepBeliefDue = false;
      if (fresh && cand && b.current_step) {
        const prev = m.steps.get(cand.step);
        if (!prev || prev.state !== 'confirmed' || wrong) {
          m.steps.set(cand.step, { state: wrong ? 'wrong' : 'likely', seq: item.seq });
        }
      }
      if (fresh && wrong) {
        m.warning = { seq: item.seq, step: cand?.step ?? null, text: cand?.text ?? null };
        item.wrongStep = true;  // the timeline marks this item
      }
      else if (fresh && b.current_step) m.warning = null;
      break;
    }
    case 'end':
      m.ended = true;
      m.question = null;
      m.instruction = null;
      break;
    default:
      break;
  }
  return true;
}

export function applyAll(m, items) {
  let n = 0;
  for (const it of [...items].sort((a, b) => a.seq - b.seq)) if (applyItem(m, it)) n++;
  return n;
}

// The step names the belief expects next, most likely first.
export function expectedNext(m, k = 2) {
  const next = Array.isArray(m.belief?.next_steps) ? m.belief.next_steps : [];
  return next.slice(0, k);
}

// One line of the dialogue timeline for an item.
export function describe(item, sensorText = (id) => id) {
  const p = item.data && typeof item.data === 'object' ? item.data : {};
  switch (item.kind) {
    case 'sensor': {
      const r = p.readings && typeof p.readings === 'object' ? p.readings : {};
      const parts = Object.entries(r).map(([k, v]) => `${sensorText(k)} = ${v}`);
      return { who: 'Sensors', text: parts.length ? parts.join(', ') : 'an action with no sensor change' };
    }
    case 'speech': {
      const a = answerOf(p);
      return { who: 'Person said', text: `“${p.text ?? ''}”` + (a ? ` (understood: ${a})` : '') };
    }
    case 'question':
      return { who: 'Asked', text: (p.question ?? p).text ?? '' };
    case 'instruction':
      return { who: 'Instructed', text: (p.instruction ?? p).text ?? '' };
    case 'belief': {
      const b = p.belief ?? p;
      const g = goalsOf(b)[0];
      const wrong = b.current_step?.wrong_step_suspected ? ' — wrong step suspected' : '';
      return {
        who: 'Belief',
        text: g ? `most likely ${g.text ?? g.goal} (${pct(g.probability)})${wrong}` : 'updated' + wrong,
      };
    }
    case 'end':
      return { who: 'Session', text: 'ended' };
    default:
      return { who: item.kind, text: JSON.stringify(p).slice(0, 120) };
  }
}

export function pct(p) {
  if (typeof p !== 'number' || !Number.isFinite(p)) return '–';
  return Math.round(p * 100) + '%';
}
