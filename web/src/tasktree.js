// tasktree.js — the domain document as a tree a caregiver can read:
// goal → ways (branches) → subtasks (steps and sub-methods), each step
// marked done / done (confirmed) / expected next / wrong step suspected.
// Marks are words and symbols, never colour alone. The domain reply of
// GET /v1/domains/{name} is the domain document (docs/domain-format.md).

export function indexDomain(doc) {
  const d = doc?.domain && typeof doc.domain === 'object' && !Array.isArray(doc.domain) ? doc.domain : doc || {};
  const steps = new Map();
  for (const s of d.steps || []) steps.set(s.name, s);
  const methods = new Map();
  for (const m of d.methods || []) methods.set(m.name, m);
  let goals = (d.methods || []).filter((m) => m.goal);
  if (!goals.length && Array.isArray(d.goals)) {
    goals = d.goals.map((g) => (typeof g === 'string' ? methods.get(g) || { name: g, text: g } : g));
  }
  const sensors = new Map();  // id -> {id, text, values, sensed}
  for (const o of d.objects || []) {
    for (const a of o.attributes || []) {
      const id = `${o.name}.${a.name}`;
      sensors.set(id, {
        id,
        text: `${o.text || o.name} ${a.name}`,
        values: a.values || [],
        sensed: a.sensor !== undefined && a.sensor !== null,
        initial: a.sensor?.initial_reading ?? a.true,
        truth: a.true,
        reliability: a.sensor ? a.sensor.reliability : undefined,  // 'nominal' or a number
      });
    }
  }
  for (const s of d.sensors || []) {
    const id = s.id || s.name;
    if (!sensors.has(id)) sensors.set(id, { id, text: s.text || id, values: s.values || [], sensed: true, initial: s.initial });
  }
  return { doc: d, name: d.name, title: d.title || d.name, steps, methods, goals, sensors };
}

export function stepText(index, name) {
  return index?.steps.get(name)?.text || name;
}

const MARKS = {
  confirmed: { symbol: '✔', word: 'done (confirmed)' },
  likely: { symbol: '✓', word: 'done (likely)' },
  wrong: { symbol: '⚠', word: 'wrong step suspected' },
  denied: { symbol: '✗', word: 'not done (person said no)' },
  next: { symbol: '➜', word: 'expected next' },
};

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') e.className = v;
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

// Renders into `root`. `model` is a session model (session-model.js);
// `goalProb` maps goal name -> probability.
export function renderTaskTree(root, index, model) {
  // The most likely goal is open; the caregiver's own open/closed choices
  // (a click or Enter on a goal's summary) win and are kept across updates.
  if (!root.d4grChoices) {
    root.d4grChoices = new Map();
    root.addEventListener('click', (e) => {
      const summary = e.target.closest('summary');
      const det = summary?.parentElement;
      if (det?.classList.contains('goal')) root.d4grChoices.set(det.dataset.goal, !det.open);
    });
  }
  const wasOpen = root.d4grChoices;
  root.replaceChildren();
  if (!index || !index.goals.length) {
    root.append(el('p', {}, 'The task tree appears when the domain is loaded.'));
    return;
  }
  const next = new Map();
  for (const s of (model?.belief?.next_steps || []).slice(0, 2)) next.set(s.step, s.probability);
  const goalProb = new Map((model?.belief?.goals || []).map((g) => [g.goal, g.probability]));
  const first = model?.belief?.goals?.[0];
  const topGoal = first && first.probability > 0 ? first.goal : undefined;

  const renderTask = (name, depth, seen) => {
    const step = index.steps.get(name);
    if (step) {
      const st = model?.steps.get(name);
      const marks = [];
      if (st) marks.push(st.state);
      if (next.has(name) && (!st || st.state === 'denied')) marks.push('next');
      const li = el('li', { class: ['step', ...marks.map((m) => 'is-' + m)].join(' '), 'data-step': name });
      for (const mk of marks) {
        li.append(el('span', { class: 'mark mark-' + mk }, el('span', { 'aria-hidden': 'true' }, MARKS[mk].symbol + ' '), MARKS[mk].word + ':'), ' ');
      }
      li.append(el('span', { class: 'step-text' }, step.text || name));
      return li;
    }
    const m = index.methods.get(name);
    if (!m || depth > 8 || seen.has(name)) return el('li', { class: 'step' }, name);
    const sub = new Set(seen).add(name);
    return el('li', { class: 'method' }, el('span', { class: 'method-text' }, m.text || name), renderBranches(m, depth + 1, sub));
  };

  const renderBranches = (m, depth, seen) => {
    const branches = m.branches || [];
    if (branches.length === 1) return renderSubtasks(branches[0], depth, seen);
    const ul = el('ul', { class: 'branches' });
    branches.forEach((b, i) => {
      ul.append(el('li', { class: 'branch' }, el('span', { class: 'branch-label' }, `Way ${i + 1} of ${branches.length}`), renderSubtasks(b, depth, seen)));
    });
    return ul;
  };

  const renderSubtasks = (b, depth, seen) => {
    const ol = el('ol', { class: 'subtasks' });
    for (const t of b.subtasks || []) ol.append(renderTask(t.task, depth, seen));
    return ol;
  };

  for (const g of index.goals) {
    const p = goalProb.get(g.name);
    const det = el('details', { class: 'goal', open: wasOpen.get(g.name) ?? (!topGoal || g.name === topGoal), 'data-goal': g.name });
    det.append(
      el('summary', {},
        el('span', { class: 'goal-text' }, g.text || g.name),
        ' ',
        el('span', { class: 'goal-prob' }, p === undefined ? '' : `(${Math.round(p * 100)}% likely${g.name === topGoal ? ', most likely' : ''})`)),
      renderBranches(g, 1, new Set([g.name])),
    );
    root.append(det);
  }
}
