// person.js — the person's page: the current question with two huge Yes / No
// buttons, the current instruction, and nothing else.
//
// Sign-in is a device token, typed or carried by a link (`/#token=...`,
// optionally `&session=ID`). The page finds the user's open session, follows
// it over the WebSocket (resuming with ?after=SEQ after any drop) and answers
// over the same socket as `speech` text. While offline it says so calmly and
// shows no question: what was asked may have been closed meanwhile.

import { Api, ApiError, sessionList, sessionId, isOpen, takeTokenFromLink, loadToken, saveToken } from './api.js';
import { SessionStream, isEvent } from './stream.js';
import { newSessionModel, applyItem } from './session-model.js';

const TOKEN_KEY = 'd4gr.device_token';
const $ = (id) => document.getElementById(id);

const ui = {
  signin: $('signin'), form: $('signin-form'), token: $('token'), signinError: $('signin-error'),
  task: $('task'), status: $('status'),
  questionBox: $('question-box'), questionText: $('question-text'), yes: $('yes'), no: $('no'),
  speak: $('speak'), heard: $('heard'),
  thanks: $('thanks'), thanksText: $('thanks-text'),
  instructionBox: $('instruction-box'), instructionText: $('instruction-text'),
  idleBox: $('idle-box'), idleText: $('idle-text'),
  signout: $('signout'),
};

const state = {
  api: null,
  session: null,
  stream: null,
  model: null,
  pending: null,      // {questionSeq, text} after a tap, until the server's ack
  connection: 'connecting',
  pollTimer: 0,
  wantedSession: null,
  renderQueued: false,
  lastQuestionSeq: 0,
};

// ---- sign in ----

function showSignin(message = '') {
  stopSession();
  clearTimeout(state.pollTimer);
  ui.task.hidden = true;
  ui.signout.hidden = true;
  ui.signin.hidden = false;
  ui.signinError.textContent = message;
  ui.token.value = '';
  ui.token.focus();
}

ui.form.addEventListener('submit', (e) => {
  e.preventDefault();
  const t = ui.token.value.trim();
  if (t) signIn(t);
});

ui.signout.addEventListener('click', () => {
  // The person may tap it by mistake; signing in again needs the code card.
  if (!window.confirm('Sign out of this phone? You will need your code to come back.')) return;
  saveToken(TOKEN_KEY, null);
  state.api = null;
  showSignin();
});

async function signIn(token) {
  state.api = new Api(token);
  ui.signin.hidden = true;
  ui.task.hidden = false;
  ui.signout.hidden = false;
  setStatus('connecting', 'Getting ready…');
  try {
    await findSession();
    saveToken(TOKEN_KEY, token);
  } catch (e) {
    if (e instanceof ApiError && (e.status === 401 || e.status === 403)) {
      saveToken(TOKEN_KEY, null);
      showSignin('That code did not work. Please try again, or ask your helper.');
      return;
    }
    saveToken(TOKEN_KEY, token);
    schedulePoll(3000);
    setStatus('offline', 'The connection is resting. It will come back by itself. You do not need to do anything.');
  }
}

// ---- finding the session ----

function schedulePoll(ms) {
  clearTimeout(state.pollTimer);
  state.pollTimer = setTimeout(() => findSession().catch((e) => {
    if (e instanceof ApiError && (e.status === 401 || e.status === 403)) {
      saveToken(TOKEN_KEY, null);
      showSignin('Please sign in again.');
      return;
    }
    setStatus('offline', 'The connection is resting. It will come back by itself. You do not need to do anything.');
    schedulePoll(Math.min(ms * 2, 15000));
  }), ms);
}

async function findSession() {
  let chosen = null;
  if (state.wantedSession) {
    const s = await state.api.session(state.wantedSession).catch((e) => {
      if (e.status === 404) return null;
      throw e;
    });
    if (s && isOpen(s)) chosen = s;
  }
  if (!chosen) {
    const list = sessionList(await state.api.sessions()).filter(isOpen);
    list.sort((a, b) => (b.created_at ?? b.created_at_ms ?? 0) - (a.created_at ?? a.created_at_ms ?? 0));
    chosen = list[0] || null;
  }
  if (!chosen) {
    state.session = null;
    setStatus('online', '');
    render();
    schedulePoll(4000);
    return;
  }
  if (state.session && sessionId(state.session) === sessionId(chosen) && state.stream) return;
  startSession(chosen);
}

function startSession(s) {
  stopSession();
  state.session = s;
  state.model = newSessionModel();
  state.pending = null;
  const id = sessionId(s);
  const stream = new SessionStream({
    sessionId: id,
    token: state.api.token,
    after: 0,
    check: () => state.api.session(id),
  });
  state.stream = stream;
  stream.addEventListener('status', (e) => {
    state.connection = e.detail;
    if (e.detail === 'online') setStatus('online', '');
    else if (e.detail === 'offline') setStatus('offline', 'The connection is resting. It will come back by itself. You do not need to do anything.');
    else if (e.detail === 'connecting') setStatus('connecting', 'Getting ready…');
    queueRender();
  });
  stream.addEventListener('frame', (e) => onFrame(e.detail));
  stream.addEventListener('ended', () => {
    ui.idleText.textContent = 'All done. Well done!';
    sessionOver();
  });
  stream.addEventListener('fatal', (e) => {
    if (e.detail.status === 401 || e.detail.status === 403) {
      saveToken(TOKEN_KEY, null);
      showSignin('Please sign in again.');
    } else {
      sessionOver();
    }
  });
  stream.start();
}

function stopSession() {
  if (state.stream) state.stream.stop();
  state.stream = null;
}

function sessionOver() {
  stopSession();
  state.session = null;
  state.model = null;
  state.pending = null;
  render();
  schedulePoll(4000);
}

// ---- the stream ----

function onFrame(frame) {
  if (frame.type === 'pong') return;
  if (frame.type === 'error') {
    if (frame.code === 'session_ended' || frame.code === 'session_not_found') sessionOver();
    else if (state.pending) {
      // The answer was refused: show the question again.
      state.pending = null;
      ui.heard.textContent = 'Please try again.';
      queueRender();
    }
    return;
  }
  if (!isEvent(frame)) return;
  const item = frame;  // an event object, the same shape as a history item
  if (!applyItem(state.model, item)) return;
  // Any later input (a sensor event or an answer, ours or another device's)
  // settles a pending tap.
  if (state.pending && (item.kind === 'speech' || item.kind === 'sensor')) state.pending = null;
  if (state.model.ended) {
    ui.idleText.textContent = 'All done. Well done!';
    sessionOver();
    return;
  }
  queueRender();
}

// ---- answering ----

function answer(text) {
  const m = state.model;
  if (!m?.question || !state.stream) return;
  const id = state.stream.send({ type: 'speech', text });
  if (!id) {
    ui.heard.textContent = 'Please wait a moment, then try again.';
    return;
  }
  state.pending = { questionSeq: m.question.seq, text, id };
  ui.heard.textContent = '';
  render();
}

ui.yes.addEventListener('click', () => answer('yes'));
ui.no.addEventListener('click', () => answer('no'));

// Speech recognition where the browser has it; the buttons stay.
const Recognition = window.SpeechRecognition || window.webkitSpeechRecognition;
if (Recognition) {
  ui.speak.hidden = false;
  let rec = null;
  ui.speak.addEventListener('click', () => {
    if (rec) { rec.abort(); rec = null; ui.speak.textContent = 'Say your answer'; return; }
    rec = new Recognition();
    rec.lang = document.documentElement.lang || 'en';
    rec.interimResults = false;
    rec.maxAlternatives = 1;
    ui.speak.textContent = 'Listening… (tap to stop)';
    rec.onresult = (ev) => {
      const said = ev.results[0][0].transcript.trim();
      ui.heard.textContent = `I heard: “${said}”`;
      if (said) answer(said);
    };
    rec.onerror = () => { ui.heard.textContent = 'I did not catch that. You can tap Yes or No.'; };
    rec.onend = () => { rec = null; ui.speak.textContent = 'Say your answer'; };
    rec.start();
  });
}

// ---- rendering ----

function setStatus(kind, text) {
  ui.status.className = 'status is-' + kind;
  ui.status.textContent = text;
}

function queueRender() {
  if (state.renderQueued) return;
  state.renderQueued = true;
  requestAnimationFrame(() => { state.renderQueued = false; render(); });
}

function render() {
  const m = state.model;
  const online = state.connection === 'online';
  const q = m?.question;
  const showQuestion = !!(q && online && !state.pending);
  ui.questionBox.hidden = !showQuestion;
  if (showQuestion) {
    if (ui.questionText.textContent !== q.text) ui.heard.textContent = '';
    ui.questionText.textContent = q.text;
    ui.questionBox.dataset.seq = String(q.seq);
    if (q.seq !== state.lastQuestionSeq) {
      state.lastQuestionSeq = q.seq;
      // A new question: move focus there, so a screen reader reads it.
      ui.questionText.focus({ preventScroll: false });
    }
  }
  ui.thanks.hidden = !state.pending;
  ui.thanksText.textContent = 'Thank you.';

  const ins = m?.instruction;
  ui.instructionBox.hidden = !ins || !online;
  if (ins) {
    ui.instructionText.textContent = ins.text;
    ui.instructionBox.dataset.seq = String(ins.seq);
  }

  const nothing = ui.questionBox.hidden && ui.instructionBox.hidden && ui.thanks.hidden;
  ui.idleBox.hidden = !nothing || (!online && !!state.session);
  if (!state.session) {
    if (!ui.idleText.textContent.startsWith('All done')) ui.idleText.textContent = 'Nothing to do right now.';
  } else if (nothing) {
    ui.idleText.textContent = m?.items.length ? 'You are doing well.' : 'Ready when you are.';
  }
  document.title = showQuestion ? 'Question — d4gr' : 'd4gr — your task';
}

// ---- start ----

function start() {
  const params = new URLSearchParams(location.hash.replace(/^#/, ''));
  state.wantedSession = params.get('session');
  const linked = takeTokenFromLink();
  const token = linked || loadToken(TOKEN_KEY);
  if (token) signIn(token);
  else showSignin();
}

start();
