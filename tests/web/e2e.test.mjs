// End-to-end: the built pages (web/dist) served by the real d4gr-server on
// 127.0.0.1, driven in headless Debian Chromium. Screenshots go to
// artifacts/web/. The robot's side is played with REST calls from this
// process, as a smart-home hub would.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { writeFileSync } from 'node:fs';
import { ServerProcess, launchBrowser, ensureArtifacts, until, watchPage, axe } from './harness.mjs';

let srv; let browser; let shots;
let admin; let device; let care; let other;
const errors = [];

const PHONE = { viewport: { width: 390, height: 844 }, deviceScaleFactor: 1, isMobile: true, hasTouch: true };
const DESK = { viewport: { width: 1366, height: 1000 }, deviceScaleFactor: 1 };

before(async () => {
  shots = ensureArtifacts();
  srv = new ServerProcess({ name: 'd4gr-e2e' });
  admin = srv.token('admin');
  device = srv.token('device', ['ann']);
  care = srv.token('caregiver', ['ann', 'bob']);
  other = srv.token('device', ['zoe']);
  await srv.start(0);
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await srv?.stop();
  if (srv) writeFileSync(join(shots, 'server-e2e.log'), srv.log);
  if (process.env.D4GR_KEEP_TMP !== '1') srv?.cleanup();
});

async function newSession(token, body) {
  const r = await srv.api('POST', '/v1/sessions', token, body);
  assert.equal(r.status, 201, r.text);
  return r.json.id;
}

async function event(id, readings, token = device) {
  const r = await srv.api('POST', `/v1/sessions/${id}/events`, token, { readings });
  assert.equal(r.status, 200, r.text);
  return r.json;
}

async function history(id, token = admin) {
  const r = await srv.api('GET', `/v1/sessions/${id}/history?limit=1000`, token);
  assert.equal(r.status, 200, r.text);
  return r.json.events;
}

async function endAll(user) {
  const r = await srv.api('GET', `/v1/sessions?user_id=${user}&status=open`, admin);
  for (const s of r.json.sessions) await srv.api('DELETE', `/v1/sessions/${s.id}`, admin);
}

async function personPage(token, extra = '') {
  const ctx = await browser.newContext(PHONE);
  const page = await ctx.newPage();
  watchPage(page, errors);
  await page.goto(srv.url('/#token=' + encodeURIComponent(token) + extra));
  return { ctx, page };
}

const visibleQuestion = (page) => page.evaluate(() => {
  const box = document.getElementById('question-box');
  return box.hidden ? null : { text: document.getElementById('question-text').textContent, seq: Number(box.dataset.seq) };
});

test('the person answers a question and sees the instruction', async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'always_ask', seed: 7 });
  const { ctx, page } = await personPage(device);
  await page.locator('#idle-box:not([hidden])').waitFor();
  assert.equal(await page.locator('#status').getAttribute('class'), 'status is-online');
  // The token left the address bar.
  assert.ok(!page.url().includes('token='), page.url());

  const reply = await event(id, { 'faucet_1.state': 'on' });
  assert.equal(reply.decision.kind, 'ask', JSON.stringify(reply.decision));
  await page.locator('#question-box:not([hidden])').waitFor();
  assert.equal(await page.locator('#question-text').textContent(), reply.decision.question.text);
  assert.ok(await page.locator('#yes').isVisible());
  assert.ok(await page.locator('#no').isVisible());
  // Huge buttons: at least a quarter of the phone's width and 100 px tall.
  const box = await page.locator('#yes').boundingBox();
  assert.ok(box.width >= 150 && box.height >= 100, JSON.stringify(box));
  await page.screenshot({ path: join(shots, '01-person-question.png'), fullPage: true });

  await page.locator('#no').click();
  await page.locator('#instruction-box:not([hidden])').waitFor();
  const instruction = await page.locator('#instruction-text').textContent();
  assert.match(instruction, /^Please .+\.$/);
  assert.equal(await page.locator('#question-box').isHidden(), true);
  await page.screenshot({ path: join(shots, '02-person-instruction.png'), fullPage: true });

  // The answer went over the WebSocket as speech text "no"; the instruction shown is the logged one.
  const h = await history(id);
  const speech = h.find((e) => e.kind === 'speech');
  assert.equal(speech.data.text, 'no');
  assert.equal(speech.data.source, 'ws');
  assert.equal(speech.data.answer, 'no');
  const logged = h.filter((e) => e.kind === 'instruction').pop();
  assert.equal(logged.data.text, instruction);

  // Keyboard only: the next question, answered with Tab + Enter.
  const r2 = await event(id, { 'hand_1.soapy': 'yes' });
  if (r2.decision.kind === 'ask') {
    await until('the second question', async () => (await visibleQuestion(page))?.text === r2.decision.question.text);
    for (let i = 0; i < 12 && (await page.evaluate(() => document.activeElement?.id)) !== 'yes'; i++) await page.keyboard.press('Tab');
    assert.equal(await page.evaluate(() => document.activeElement?.id), 'yes');
    await page.keyboard.press('Enter');
    await until('the yes answer in the log', async () => (await history(id)).some((e) => e.kind === 'speech' && e.data.text === 'yes'));
    await until('the question to go', async () => (await visibleQuestion(page)) === null);
  }
  await ctx.close();
});

test("the caregiver sees the goal bars change after a sensor event", async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'htn', seed: 3 });
  const ctx = await browser.newContext(DESK);
  const page = await ctx.newPage();
  watchPage(page, errors);
  await page.goto(srv.url('/caregiver.html#token=' + encodeURIComponent(care) + '&session=' + id));
  await page.locator('#detail-body:not([hidden])').waitFor();
  await page.locator(`#session-list button[data-session="${id}"][aria-current="true"]`).waitFor();
  await until('the live stream', async () => (await page.locator('#conn').textContent()) === 'Live');

  const values = () => page.locator('#goal-chart').getAttribute('data-values');
  const before = await values();
  await event(id, { 'faucet_1.state': 'on' });
  await until('bars after the first event', async () => (await values()) !== before);
  const first = await values();
  await page.screenshot({ path: join(shots, '03-caregiver-after-1-event.png'), fullPage: true });
  await event(id, { 'hand_1.soapy': 'yes' });
  await until('the bars to change after the second event', async () => (await values()) !== first);
  const second = await values();
  await event(id, { 'hand_1.soapy': 'no', 'hand_1.dirty': 'no', 'hand_1.dry': 'no' });
  await until('the bars to change after the third event', async () => (await values()) !== second);
  const b = (await history(id)).filter((e) => e.kind === 'belief').pop().data;
  // The bars are the logged belief's goal distribution, in percent, most likely first.
  assert.deepEqual(JSON.parse(await values()), b.goals.map((g) => Math.round(g.probability * 1000) / 10));
  assert.deepEqual(JSON.parse(await page.locator('#goal-chart').getAttribute('data-labels')), b.goals.map((g) => g.text));
  // The table says the same in words.
  const rows = await page.locator('#goal-table tbody tr').allTextContents();
  assert.equal(rows.length, b.goals.length);
  assert.ok(rows[0].startsWith(b.goals[0].text), rows[0]);
  // One line per belief in the certainty chart; the timeline lists the three sensor events.
  assert.equal(await page.locator('#entropy-chart').getAttribute('data-points'), '3');
  assert.equal(await page.locator('#timeline li.k-sensor').count(), 3);
  // The task tree marks steps in words.
  const marks = await page.locator('#tree .mark').allTextContents();
  assert.ok(marks.some((m) => /done/.test(m)), marks.join('|'));
  await page.screenshot({ path: join(shots, '04-caregiver-after-3-events.png'), fullPage: true });

  // Another user's session is invisible to this caregiver.
  const zoe = await newSession(other, { domain: 'kitchen' });
  await page.waitForTimeout(0);
  const r = await srv.api('GET', `/v1/sessions/${zoe}`, care);
  assert.equal(r.status, 404);
  await until('the list to refresh', async () => (await page.locator('#session-list button').count()) >= 1);
  assert.equal(await page.locator(`#session-list button[data-session="${zoe}"]`).count(), 0);
  await ctx.close();
});

test('the simulator plays a scenario with a wrong step into a new session', async () => {
  await endAll('ann');
  const ctx = await browser.newContext(DESK);
  const page = await ctx.newPage();
  watchPage(page, errors);
  await page.goto(srv.url('/caregiver.html#token=' + encodeURIComponent(care)));
  await page.locator('#board:not([hidden])').waitFor();
  await page.locator('#sim summary').click();
  await until('scenarios', async () => (await page.locator('#sim-scenario option').count()) > 1);
  await page.selectOption('#sim-domain', 'kitchen');
  await page.selectOption('#sim-scenario', 'kitchen/case07.json');
  await page.selectOption('#sim-reliability', '1');
  // always_ask: every step is asked about, so the simulated person's answers
  // are exercised. The default d4gr policy is played in the last test.
  await page.selectOption('#sim-policy', 'always_ask');
  await page.fill('#sim-delay', '150');
  await page.fill('#sim-user', 'ann');
  await page.fill('#sim-token', admin);
  await page.click('#sim-play');
  await until('the scenario to finish', async () => {
    const log = await page.locator('#sim-log').textContent();
    if (/Could not play/.test(log)) throw new Error(log);
    return log.includes('Scenario finished.');
  }, { timeout: 60000 }).catch(async (e) => {
    await page.screenshot({ path: join(shots, '05-caregiver-simulator-FAILED.png'), fullPage: true });
    throw new Error(e.message + '\nsimulator log: ' + (await page.locator('#sim-log').textContent()));
  });
  const id = await page.evaluate(() => new URLSearchParams(location.hash.slice(1)).get('session'));
  assert.ok(id, 'a session is selected');
  const h = await history(id);
  const beliefs = h.filter((e) => e.kind === 'belief');
  // One point per time step (a belief after an answer updates its step's point).
  const steps = new Set(beliefs.map((e) => e.data.step)).size;
  await until('every step charted', async () => Number(await page.locator('#entropy-chart').getAttribute('data-points')) === steps);
  assert.equal(h.filter((e) => e.kind === 'sensor').length, 8, 'case 7 has 8 steps, all seen at reliability 1');
  const suspected = beliefs.some((e) => e.data.current_step?.wrong_step_suspected);
  if (suspected) assert.ok(await page.locator('#timeline li.is-wrong').count() >= 1);
  await page.screenshot({ path: join(shots, '05-caregiver-simulator.png'), fullPage: true });
  await ctx.close();
});

test('the wrong-step warning is clear', async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'htn', seed: 11 });
  // Case 7's start: the faucet turned on, soap, then the faucet off too early.
  await event(id, { 'faucet_1.state': 'on' });
  await event(id, { 'hand_1.soapy': 'yes' });
  const r = await event(id, { 'faucet_1.state': 'off' });
  const ctx = await browser.newContext(DESK);
  const page = await ctx.newPage();
  watchPage(page, errors);
  await page.goto(srv.url('/caregiver.html#token=' + encodeURIComponent(care) + '&session=' + id));
  await page.locator('#detail-body:not([hidden])').waitFor();
  const suspected = r.belief?.current_step?.wrong_step_suspected ??
    (await history(id)).filter((e) => e.kind === 'belief').pop().data.current_step.wrong_step_suspected;
  if (suspected) {
    await page.locator('#warning:not([hidden])').waitFor();
    assert.match(await page.locator('#warning').textContent(), /Wrong step suspected/);
    assert.equal(await page.locator('#warning').getAttribute('role'), 'alert');
    assert.ok(await page.locator('#tree .mark-wrong').count() >= 1);
  } else {
    assert.equal(await page.locator('#warning').isHidden(), true);
  }
  await page.screenshot({ path: join(shots, '06-caregiver-warning.png'), fullPage: true });
  await ctx.close();
  console.log(`# wrong step suspected after turning the faucet off early: ${suspected}`);
});

test('the person page resumes after a dropped connection without showing a stale question', async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'always_ask', seed: 5 });
  const { ctx, page } = await personPage(device);
  await page.locator('#idle-box:not([hidden])').waitFor();
  const q1 = await event(id, { 'faucet_1.state': 'on' });
  await until('question 1', async () => (await visibleQuestion(page))?.text === q1.decision.question.text);

  // The phone loses its network; meanwhile the hub reports the next step,
  // which closes question 1 unanswered and asks question 2.
  await ctx.setOffline(true);
  await page.locator('#status.is-offline').waitFor();
  assert.equal(await visibleQuestion(page), null, 'no question while offline: it may be stale');
  assert.match(await page.locator('#status').textContent(), /connection is resting/i);
  await page.screenshot({ path: join(shots, '07-person-offline.png'), fullPage: true });
  const q2 = await event(id, { 'hand_1.soapy': 'yes' });
  assert.equal(q2.decision.kind, 'ask');
  const q2seq = (await history(id)).filter((e) => e.kind === 'question').pop().seq;

  const seen = [];
  await page.exposeFunction('__d4grSeen', (q) => seen.push(q));
  await page.evaluate(() => {
    new MutationObserver(() => {
      const box = document.getElementById('question-box');
      if (!box.hidden) window.__d4grSeen(Number(box.dataset.seq));
    }).observe(document.getElementById('question-box'), { attributes: true, childList: true, subtree: true, characterData: true });
  });
  await ctx.setOffline(false);
  await page.locator('#status.is-online').waitFor({ timeout: 20000 });
  await until('question 2 after the resume', async () => (await visibleQuestion(page))?.seq === q2seq);
  assert.ok(seen.every((s) => s === q2seq), `only question 2 is ever shown after the resume (saw ${seen})`);
  await ctx.close();
});

test('the person page reconnects after the server restarts', async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'always_ask', seed: 9 });
  const { ctx, page } = await personPage(device);
  await page.locator('#idle-box:not([hidden])').waitFor();
  const q1 = await event(id, { 'faucet_1.state': 'on' });
  await until('question 1', async () => (await visibleQuestion(page))?.text === q1.decision.question.text);

  const port = srv.port;
  await srv.stop('SIGTERM');
  await page.locator('#status.is-offline').waitFor();
  assert.equal(await visibleQuestion(page), null);
  await page.screenshot({ path: join(shots, '08-person-server-down.png'), fullPage: true });

  await srv.start(port);  // same port, same database: the session is restored
  await page.locator('#status.is-online').waitFor({ timeout: 30000 });
  // The open question survived the restart and is current again.
  await until('question 1 again', async () => (await visibleQuestion(page))?.text === q1.decision.question.text);
  // Answer it from the page: the restarted server takes it.
  await page.locator('#yes').click();
  await until('the yes in the log', async () => (await history(id)).some((e) => e.kind === 'speech' && e.data.text === 'yes'));
  const q2 = await event(id, { 'hand_1.soapy': 'yes' });
  if (q2.decision.kind === 'ask') {
    const q2seq = (await history(id)).filter((e) => e.kind === 'question').pop().seq;
    await until('question 2 from the restarted server', async () => (await visibleQuestion(page))?.seq === q2seq);
  }
  await page.screenshot({ path: join(shots, '09-person-after-restart.png'), fullPage: true });
  await ctx.close();
});

test('the pages pass axe (no serious or critical violations) and scale with the text size', async () => {
  await endAll('ann');
  const id = await newSession(device, { domain: 'kitchen', policy: 'always_ask', seed: 2 });
  const { ctx, page } = await personPage(device);
  await page.locator('#idle-box:not([hidden])').waitFor();
  await event(id, { 'faucet_1.state': 'on' });
  await page.locator('#question-box:not([hidden])').waitFor();
  const v1 = await axe(page);
  assert.deepEqual(v1, [], JSON.stringify(v1, null, 1));
  // 200% text: still no sideways scrolling on a small phone.
  await page.setViewportSize({ width: 360, height: 740 });
  await page.addStyleTag({ content: 'html { font-size: 200% !important; }' });
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
  assert.ok(overflow <= 1, `horizontal overflow ${overflow}px at 200% text`);
  await page.screenshot({ path: join(shots, '10-person-200pct-text.png'), fullPage: true });
  await ctx.close();

  const c = await browser.newContext(DESK);
  const cp = await c.newPage();
  watchPage(cp, errors);
  await cp.goto(srv.url('/caregiver.html#token=' + encodeURIComponent(care) + '&session=' + id));
  await cp.locator('#detail-body:not([hidden])').waitFor();
  await cp.locator('#sim summary').click();
  const v2 = await axe(cp);
  assert.deepEqual(v2, [], JSON.stringify(v2, null, 1));
  // The sign-in form too.
  const s = await browser.newContext(PHONE);
  const sp = await s.newPage();
  await sp.goto(srv.url('/'));
  await sp.locator('#signin:not([hidden])').waitFor();
  const v3 = await axe(sp);
  assert.deepEqual(v3, [], JSON.stringify(v3, null, 1));
  await sp.fill('#token', 'd4gr_wrong');
  await sp.click('#signin button[type=submit]');
  await until('the refusal', async () => (await sp.locator('#signin-error').textContent()).includes('did not work'));
  await sp.screenshot({ path: join(shots, '11-person-signin-refused.png'), fullPage: true });
  await c.close();
  await s.close();
});

test('no page errors', () => {
  // The refused sign-in's 401 is expected in the console; nothing else.
  const real = errors.filter((e) => !/401|Unauthorized|Failed to load resource|WebSocket connection/.test(e));
  assert.deepEqual(real, []);
});

// Known engine bug when this was written (kept last: it takes the server down):
// kitchen case 7 under the d4gr policy at reliability 1, seed 1, answered
// truthfully, crashes d4gr-server with SIGSEGV in d4gr::complete_step called
// from the POUCT planner (D4grModel::step) on the 7th sensor event.
test('the simulator plays case 7 under the default d4gr policy', async () => {
  await endAll('ann');
  const ctx = await browser.newContext(DESK);
  const page = await ctx.newPage();
  await page.goto(srv.url('/caregiver.html#token=' + encodeURIComponent(care)));
  await page.locator('#board:not([hidden])').waitFor();
  await page.locator('#sim summary').click();
  await until('scenarios', async () => (await page.locator('#sim-scenario option').count()) > 1);
  await page.selectOption('#sim-domain', 'kitchen');
  await page.selectOption('#sim-scenario', 'kitchen/case07.json');
  await page.selectOption('#sim-reliability', '1');
  await page.selectOption('#sim-policy', 'd4gr');
  await page.fill('#sim-delay', '100');
  await page.fill('#sim-user', 'ann');
  await page.fill('#sim-token', admin);
  await page.click('#sim-play');
  await until('the scenario to finish', async () => {
    const log = await page.locator('#sim-log').textContent();
    return log.includes('Scenario finished.') || /Could not play/.test(log);
  }, { timeout: 60000 });
  assert.doesNotMatch(await page.locator('#sim-log').textContent(), /Could not play|refused/);
  assert.equal((await fetch(srv.url('/healthz'))).status, 200, 'the server is still up');
  await page.screenshot({ path: join(shots, '12-caregiver-simulator-d4gr.png'), fullPage: true });
  await ctx.close();
});
