// caregiver.js — the caregiver's dashboard.
//
// Lists the sessions the caregiver token may see (polled, so new and ended
// sessions appear by themselves); for the selected session it loads the
// domain (for the task tree) and the whole history, then follows the live
// stream read-only from the last seq it has. Everything shown is folded from
// that one ordered log by session-model.js, so history and live updates can
// never disagree.

import { Api, ApiError, sessionList, sessionId, isOpen, takeTokenFromLink, loadToken, saveToken } from './api.js';
import { SessionStream, isEvent } from './stream.js';
import { newSessionModel, applyItem, applyAll, describe, pct, expectedNext, goalsOf, finishedOf, goalSummary } from './session-model.js';
import { indexDomain, renderTaskTree, stepText } from './tasktree.js';
import { goalChart, entropyChart } from './charts.js';
import { loadScenarioIndex, loadScenario, play } from './simulator.js';

const TOKEN_KEY = 'd4gr.caregiver_token';
const LIST_EVERY_MS = 4000;
const $ = (id) => document.getElementById(id);

const ui = {
  conn: $('conn'), signout: $('signout'),
  signin: $('signin'), form: $('signin-form'), token: $('token'), signinError: $('signin-error'),
  board: $('board'), list: $('session-list'), listEmpty: $('sessions-empty'), listError: $('sessions-error'), showEnded: $('show-ended'),
  detail: $('detail'), title: $('detail-title'), meta: $('detail-meta'), warning: $('warning'), body: $('detail-body'),
  sumGoal: $('sum-goal'), sumConf: $('sum-conf'), sumNext: $('sum-next'), sumQuestion: $('sum-question'), sumInstruction: $('sum-instruction'),
  goalCanvas: $('goal-chart'), goalTable: $('goal-table').querySelector('tbody'), entropyCanvas: $('entropy-chart'),
  tree: $('tree'), timeline: $('timeline'),
  sim: {
    form: $('sim-form'), domain: $('sim-domain'), scenario: $('sim-scenario'), reliability: $('sim-reliability'),
    seed: $('sim-seed'), policy: $('sim-policy'), delay: $('sim-delay'), user: $('sim-user'), target: $('sim-target'), token: $('sim-token'),
    answer: $('sim-answer'), play: $('sim-play'), stop: $('sim-stop'), log: $('sim-log'),
  },
};

const state = {
  api: null,
  sessions: [],
  selected: null,       // session id
  watchApi: null,       // the Api the selected session is read with
  model: null,
  stream: null,
  domains: new Map(),   // name -> indexDomain()
  listTimer: 0,
  charts: null,
  renderQueued: false,
  timelineSeq: 0,
  scenarios: [],
  simAbort: null,
  selectToken: 0,
};

// ---- sign in ----

function showSignin(message = '') {
  stopWatching();
  clearTimeout(state.listTimer);
  ui.board.hidden = true;
  ui.signout.hidden = true;
  ui.signin.hidden = false;
  ui.signinError.textContent = message;
  ui.token.focus();
}

ui.form.addEventListener('submit', (e) => {
  e.preventDefault();
  const t = ui.token.value.trim();
  if (t) signIn(t);
});

ui.signout.addEventListener('click', () => {
  saveToken(TOKEN_KEY, null);
  state.api = null;
  state.selected = null;
  showSignin();
});

async function signIn(token) {
  state.api = new Api(token);
  try {
    await refreshList();
  } catch (e) {
    if (e instanceof ApiError && (e.status === 401 || e.status === 403)) {
      saveToken(TOKEN_KEY, null);
      showSignin(e.status === 401 ? 'That token was not accepted.' : 'That token may not list sessions.');
      return;
    }
  }
  saveToken(TOKEN_KEY, token);
  ui.token.value = '';
  ui.signin.hidden = true;
  ui.board.hidden = false;
  ui.signout.hidden = false;
  if (!state.charts) state.charts = { goals: goalChart(ui.goalCanvas), entropy: entropyChart(ui.entropyCanvas) };
  setupSimulator();
  scheduleList();
  const wanted = new URLSearchParams(location.hash.replace(/^#/, '')).get('session');
  if (wanted) select(wanted);
  else {
    const first = state.sessions.find(isOpen) || state.sessions[0];
    if (first) select(sessionId(first));
  }
}

// ---- the session list ----

function scheduleList() {
  clearTimeout(state.listTimer);
  state.listTimer = setTimeout(async () => {
    try {
      await refreshList();
    } catch (e) {
      if (e instanceof ApiError && e.status === 401) {
        saveToken(TOKEN_KEY, null);
        showSignin('Please sign in again.');
        return;
      }
    }
    scheduleList();
  }, LIST_EVERY_MS);
}

async function refreshList() {
  try {
    const reply = await state.api.sessions();
    state.sessions = sessionList(reply);
    ui.listError.textContent = '';
    setConn(state.stream ? state.stream.status : 'online');
  } catch (e) {
    if (e instanceof ApiError && e.status === 0) {
      ui.listError.textContent = 'The server cannot be reached; retrying.';
      setConn('offline');
    } else if (e instanceof ApiError) {
      ui.listError.textContent = e.message;
    }
    throw e;
  }
  renderList();
}

function renderList() {
  const showEnded = ui.showEnded.checked;
  const list = state.sessions
    .filter((s) => showEnded || isOpen(s) || sessionId(s) === state.selected)
    .sort((a, b) => (b.created_at ?? b.created_at_ms ?? 0) - (a.created_at ?? a.created_at_ms ?? 0));
  ui.listEmpty.hidden = list.length > 0;
  const items = list.map((s) => {
    const id = sessionId(s);
    const li = document.createElement('li');
    const b = document.createElement('button');
    b.type = 'button';
    b.dataset.session = id;
    b.setAttribute('aria-current', id === state.selected ? 'true' : 'false');
    const who = document.createElement('span');
    who.className = 'who';
    who.textContent = s.user_id ?? 'unknown user';
    const what = document.createElement('span');
    what.className = 'what';
    what.textContent = `${s.domain ?? ''} · ${s.policy ?? 'd4gr'} · ${isOpen(s) ? 'open' : 'ended'}`;
    b.append(who, what);
    if (id === state.selected && state.model?.warning) {
      const f = document.createElement('span');
      f.className = 'flag';
      f.textContent = '⚠ wrong step suspected';
      b.append(f);
    }
    b.addEventListener('click', () => select(id));
    li.append(b);
    return li;
  });
  const focusedId = document.activeElement?.dataset?.session;
  ui.list.replaceChildren(...items);
  if (focusedId) ui.list.querySelector(`[data-session="${CSS.escape(focusedId)}"]`)?.focus();
}

ui.showEnded.addEventListener('change', renderList);

// ---- one session ----

function stopWatching() {
  if (state.stream) state.stream.stop();
  state.stream = null;
}

async function domainIndex(api, name) {
  if (!name) return null;
  if (state.domains.has(name)) return state.domains.get(name);
  const doc = await api.domain(name);
  const idx = indexDomain(doc);
  state.domains.set(name, idx);
  return idx;
}

async function select(id, { api = state.api } = {}) {
  const token = ++state.selectToken;
  stopWatching();
  state.selected = id;
  state.watchApi = api;
  state.model = newSessionModel();
  state.timelineSeq = 0;
  ui.timeline.replaceChildren();
  history.replaceState(null, '', '#session=' + encodeURIComponent(id));
  renderList();
  ui.title.textContent = 'Loading…';
  ui.body.hidden = true;
  ui.warning.hidden = true;
  let s;
  try {
    s = await api.session(id);
    const idx = await domainIndex(api, s.domain).catch(() => null);
    const items = await api.allHistory(id, 0);
    if (token !== state.selectToken) return;
    state.session = s;
    state.index = idx;
    applyAll(state.model, items);
  } catch (e) {
    if (token !== state.selectToken) return;
    ui.title.textContent = 'This session cannot be shown';
    ui.meta.textContent = e.message;
    return;
  }
  ui.body.hidden = false;
  render();
  if (isOpen(s) && !state.model.ended) watch(id, api);
}

function watch(id, api) {
  const stream = new SessionStream({
    sessionId: id,
    token: api.token,
    after: state.model.lastSeq,
    check: () => api.session(id),
  });
  state.stream = stream;
  stream.addEventListener('status', (e) => { setConn(e.detail); });
  stream.addEventListener('frame', (e) => {
    const f = e.detail;
    if (!isEvent(f)) return;  // pong, error
    if (applyItem(state.model, f)) queueRender();
    if (state.model.ended) {
      stopWatching();
      refreshList().catch(() => {});
    }
  });
  stream.addEventListener('fatal', () => { setConn('closed'); });
  stream.addEventListener('ended', () => {
    state.model.ended = true;
    setConn('closed');
    queueRender();
    refreshList().catch(() => {});
  });
  stream.start();
}

// ---- rendering ----

function setConn(status) {
  const words = {
    online: 'Live',
    connecting: 'Connecting…',
    offline: 'Connection lost — reconnecting…',
    closed: state.model?.ended ? 'Session ended' : '',
  };
  ui.conn.textContent = words[status] ?? '';
  ui.conn.className = 'conn is-' + status;
}

function queueRender() {
  if (state.renderQueued) return;
  state.renderQueued = true;
  requestAnimationFrame(() => { state.renderQueued = false; render(); });
}

function sensorText(id) {
  return state.index?.sensors.get(id)?.text || id;
}

function render() {
  const m = state.model;
  const s = state.session;
  if (!m || !s) return;
  ui.title.textContent = `${s.user_id ?? 'Session'} — ${state.index?.title || s.domain}`;
  ui.meta.textContent = `Session ${sessionId(s)} · policy ${s.policy ?? 'd4gr'} · ${m.ended || !isOpen(s) ? 'ended' : 'open'} · ${m.lastSeq} events`;

  // Warning.
  if (m.warning) {
    const what = m.warning.text || (m.warning.step ? stepText(state.index, m.warning.step) : null);
    ui.warning.hidden = false;
    ui.warning.textContent = what
      ? `⚠ Wrong step suspected: “${what}” does not fit the task. The person may need help.`
      : '⚠ Wrong step suspected: the last action does not fit any expected step. The person may need help.';
  } else {
    ui.warning.hidden = true;
    ui.warning.textContent = '';
  }

  // Summary.
  const goals = goalsOf(m.belief);
  const done = finishedOf(m.belief);
  // The top goal in progress; when none is, the finished ones ("…: done").
  const { top, text: goalText } = goalSummary(m.belief);
  ui.sumGoal.textContent = goalText;
  ui.sumConf.textContent = top ? `${pct(top.probability)} (entropy ${Number(m.belief.entropy ?? 0).toFixed(2)} bits)` : '–';
  const nx = expectedNext(m, 2);
  ui.sumNext.textContent = nx.length ? nx.map((n) => `${n.text || n.step} (${pct(n.probability)})`).join('; ') : '–';
  ui.sumQuestion.textContent = m.question ? m.question.text : 'none';
  ui.sumInstruction.textContent = m.instruction ? m.instruction.text : 'none';

  // Charts and the goal table.
  state.charts.goals.update(goals);
  state.charts.entropy.update(m.series);
  ui.goalTable.replaceChildren(...goals.map((g) => {
    const tr = document.createElement('tr');
    const a = document.createElement('td');
    a.textContent = g.text || g.goal;
    const b = document.createElement('td');
    const finished = done.some((f) => f.goal === g.goal);
    b.textContent = finished ? 'done' : pct(g.probability);
    if (finished) tr.classList.add('done');
    tr.append(a, b);
    return tr;
  }));

  renderTaskTree(ui.tree, state.index, m);
  renderTimeline();
  renderList();
}

function renderTimeline() {
  const m = state.model;
  const atBottom = ui.timeline.scrollTop + ui.timeline.clientHeight >= ui.timeline.scrollHeight - 8;
  for (const item of m.items) {
    if (item.seq <= state.timelineSeq) continue;
    state.timelineSeq = item.seq;
    const wrong = item.kind === 'belief' && item.wrongStep;
    if (item.kind === 'belief' && !wrong) continue;  // beliefs are charted, not listed
    const d = describe(item, sensorText);
    const li = document.createElement('li');
    li.className = 'k-' + item.kind + (wrong ? ' is-wrong' : '');
    li.dataset.seq = String(item.seq);
    const seq = document.createElement('span');
    seq.className = 'seq';
    seq.textContent = '#' + item.seq;
    const who = document.createElement('span');
    who.className = 'who';
    who.textContent = wrong ? '⚠ Warning' : d.who;
    const text = document.createElement('span');
    text.className = 'text';
    const when = item.time ? new Date(item.time).toLocaleTimeString() + ' · ' : '';
    text.textContent = when + (wrong ? 'wrong step suspected' : d.text);
    li.append(seq, who, text);
    ui.timeline.append(li);
  }
  if (atBottom) ui.timeline.scrollTop = ui.timeline.scrollHeight;
}

// ---- simulator ----

let simReady = false;

async function setupSimulator() {
  if (simReady) return;
  simReady = true;
  const sim = ui.sim;
  state.scenarios = await loadScenarioIndex();
  let domains = [];
  try {
    const reply = await state.api.domains();
    domains = (Array.isArray(reply) ? reply : reply?.domains || []).map((d) => (typeof d === 'string' ? { name: d } : d));
  } catch {
    domains = [...new Set(state.scenarios.map((s) => s.domain))].map((name) => ({ name }));
  }
  sim.domain.replaceChildren(...domains.map((d) => new Option(d.title ? `${d.title}` : d.name, d.name)));
  const fillScenarios = () => {
    const list = state.scenarios.filter((s) => s.domain === sim.domain.value);
    sim.scenario.replaceChildren(...list.map((s) => new Option(`case ${s.case}: ${s.title}`, s.file)));
    if (!list.length) sim.scenario.append(new Option('no scenarios for this domain', ''));
  };
  sim.domain.addEventListener('change', fillScenarios);
  fillScenarios();

  sim.form.addEventListener('submit', async (e) => {
    e.preventDefault();
    const entry = state.scenarios.find((s) => s.file === sim.scenario.value);
    if (!entry) { simLog('Pick a scenario first.'); return; }
    const writer = sim.token.value.trim() ? new Api(sim.token.value.trim()) : state.api;
    const reliability = Number(sim.reliability.value);
    const seed = Math.max(0, Math.floor(Number(sim.seed.value) || 0));
    sim.log.replaceChildren();
    sim.play.disabled = true;
    sim.stop.disabled = false;
    state.simAbort = new AbortController();
    try {
      const scenario = await loadScenario(entry);
      const domain = await domainIndex(writer, scenario.domain);
      let id;
      if (sim.target.value === 'selected') {
        if (!state.selected || state.session?.domain !== scenario.domain) throw new Error('The selected session is not of this scenario’s domain.');
        id = state.selected;
      } else {
        const created = await writer.createSession({ user_id: sim.user.value.trim() || 'demo', domain: scenario.domain, policy: sim.policy.value, sensor_reliability: reliability, seed });
        id = sessionId(created);
        simLog(`Created session ${id} for ${created.user_id ?? sim.user.value}.`);
        await refreshList().catch(() => {});
        const visible = state.sessions.some((s) => sessionId(s) === id);
        await select(id, { api: visible ? state.api : writer });
      }
      await play({
        api: writer, sessionId: id, domain, scenario, reliability, seed,
        delayMs: Math.max(0, Number(sim.delay.value) || 0), answer: sim.answer.checked,
        log: simLog, signal: state.simAbort.signal,
      });
    } catch (err) {
      if (err.name === 'AbortError') simLog('Stopped.');
      else simLog('Could not play: ' + err.message);
    } finally {
      sim.play.disabled = false;
      sim.stop.disabled = true;
      state.simAbort = null;
    }
  });
  sim.stop.addEventListener('click', () => state.simAbort?.abort());
}

function simLog(text) {
  const li = document.createElement('li');
  li.textContent = text;
  ui.sim.log.append(li);
  ui.sim.log.scrollTop = ui.sim.log.scrollHeight;
}

// ---- start ----

function start() {
  const linked = takeTokenFromLink();
  const token = linked || loadToken(TOKEN_KEY);
  if (token) signIn(token);
  else showSignin();
}

start();
