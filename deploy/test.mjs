// Two d4gr-server replicas on one PostgreSQL database behind nginx, on loopback
// (deploy/test.sh starts the PostgreSQL; deploy/nginx.conf.template):
//  - any replica creates a session (one request through nginx, no retry) and
//    lists every session; tokens are shared;
//  - every request that names a session, REST and WebSocket, is served by its
//    owner: the hash sends it there, or the replica it reaches answers 307 and
//    nginx follows it internally — a client through nginx never sees a 307;
//  - a replica killed with SIGKILL: a WebSocket client reconnecting through
//    nginx with after=SEQ is served by the other replica within 10 s and loses
//    nothing.
// The ownership tests need a server with --replica-id/--advertise-url (the
// ownership protocol, docs/deploy.md); with an older server they are skipped,
// saying so.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, spawnSync, execFileSync } from 'node:child_process';
import { readFileSync, writeFileSync, mkdirSync, existsSync } from 'node:fs';
import net from 'node:net';
import { join } from 'node:path';
import { ServerProcess, findServer, makeToken, tempDir, until, repo } from '../tests/web/harness.mjs';
import { connectWs } from '../tests/web/ws-client.mjs';

const NGINX = process.env.D4GR_NGINX || '/usr/sbin/nginx';
const DB = process.env.D4GR_DEPLOY_DB;
const SESSIONS = 6;
let dir; let server; let ownership; let replicas; let nginx; let nginxPort; let admin; let device;
const creator = new Map();  // session id -> index of the replica that created it (its first owner)

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.on('error', reject);
    s.listen(0, '127.0.0.1', () => { const p = s.address().port; s.close(() => resolve(p)); });
  });
}

async function lb(method, path, token, body) {
  const h = {};
  if (token) h.Authorization = 'Bearer ' + token;
  if (body !== undefined) h['Content-Type'] = 'application/json';
  const res = await fetch(`http://127.0.0.1:${nginxPort}${path}`, { method, headers: h, body: body === undefined ? undefined : JSON.stringify(body), redirect: 'manual' });
  const text = await res.text();
  let json = null;
  try { json = JSON.parse(text); } catch { /* not JSON */ }
  return { status: res.status, headers: res.headers, json, text, upstream: res.headers.get('x-d4gr-upstream') };
}

// A replica directly, not following redirects.
async function direct(i, method, path, token) {
  const h = token ? { Authorization: 'Bearer ' + token } : {};
  const res = await fetch(replicas[i].url(path), { method, headers: h, redirect: 'manual' });
  return { status: res.status, headers: res.headers, text: await res.text() };
}

// nginx's $upstream_addr: "A" (one replica), "A : B" (the 307 from A to B followed),
// "A, B" (A down, the next replica tried). The replica that answered is the last.
const replicaOf = (addr) => replicas.findIndex((r) => addr === `127.0.0.1:${r.port}`);
const answeredBy = (upstream) => replicaOf(String(upstream).split(/ : |, /).pop().trim());
const followed = (upstream) => String(upstream).includes(' : ');

function skipUnlessOwnership(t) {
  if (!ownership) t.skip('this d4gr-server has no --advertise-url (no session ownership yet)');
  return !ownership;
}

before(async () => {
  assert.ok(DB, 'D4GR_DEPLOY_DB (a postgresql:// URL) is set: run deploy/test.sh');
  dir = tempDir('d4gr-deploy-');
  server = findServer();
  const help = spawnSync(server, ['--help'], { encoding: 'utf8' });  // the usage goes to stderr
  ownership = `${help.stdout}${help.stderr}`.includes('--advertise-url');
  // One database, one set of tokens for the whole fleet.
  admin = makeToken(server, DB, 'admin');
  device = makeToken(server, DB, 'device', ['ann']);
  replicas = [];
  for (const i of [0, 1]) {
    mkdirSync(join(dir, `r${i}`));
    const port = await freePort();
    const extra = ownership ? ['--replica-id', `r${i}`, '--advertise-url', `http://127.0.0.1:${port}`] : [];
    const r = new ServerProcess({ server, dir: join(dir, `r${i}`), db: DB, name: `replica-${i}`, extra });
    r.port = port;
    replicas.push(r);
  }
  for (const r of replicas) await r.start();

  nginxPort = await freePort();
  const conf = readFileSync(join(repo, 'deploy/nginx.conf.template'), 'utf8')
    .replaceAll('@RUNDIR@', dir)
    .replaceAll('@PORT@', String(nginxPort))
    .replace(/^@SERVERS@$/m, replicas.map((r) => `        server 127.0.0.1:${r.port} max_fails=1 fail_timeout=5s;`).join('\n'));
  writeFileSync(join(dir, 'nginx.conf'), conf);
  execFileSync(NGINX, ['-t', '-q', '-p', dir, '-c', join(dir, 'nginx.conf'), '-g', 'daemon off; user root;'], { stdio: 'pipe' });
  nginx = spawn(NGINX, ['-p', dir, '-c', join(dir, 'nginx.conf'), '-g', 'daemon off; user root;'], { stdio: ['ignore', 'pipe', 'pipe'] });
  nginx.exited = new Promise((r) => nginx.on('exit', r));
  await until('nginx', async () => (await fetch(`http://127.0.0.1:${nginxPort}/healthz`)).status === 200);
});

after(async () => {
  if (nginx && nginx.exitCode === null) {
    nginx.kill('SIGQUIT');
    await Promise.race([nginx.exited, new Promise((r) => setTimeout(r, 5000))]);
    if (nginx.exitCode === null) nginx.kill('SIGKILL');
  }
  for (const r of replicas || []) await r.stop();
  if (process.env.D4GR_KEEP_TMP !== '1' && dir) execFileSync('rm', ['-rf', dir]);
});

test('any replica creates a session in one request through nginx, and both replicas list them all', async () => {
  // No retry loop: whichever replica nginx picks creates (and owns) the session.
  for (let i = 0; i < SESSIONS; i++) {
    const r = await lb('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'always_ask' });
    assert.equal(r.status, 201, r.text);
    const by = answeredBy(r.upstream);
    assert.ok(by >= 0, `the creating replica is named: ${r.upstream}`);
    creator.set(r.json.id, by);
  }
  // Coverage, not a client's need: the 307 path needs a session whose id hashes to the
  // replica that did not create it (each does with probability 1/2); make more if none.
  if (ownership) {
    const hashesAway = async (id) => followed((await lb('GET', `/v1/sessions/${id}/belief`, device)).upstream);
    let away = false;
    for (const id of creator.keys()) if (await hashesAway(id)) { away = true; break; }
    for (let extra = 0; !away && extra < 20; extra++) {
      const r = await lb('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'always_ask' });
      assert.equal(r.status, 201, r.text);
      creator.set(r.json.id, answeredBy(r.upstream));
      away = await hashesAway(r.json.id);
    }
    assert.ok(away, 'a session whose id hashes to the other replica');
  }
  const counts = [0, 1].map((i) => [...creator.values()].filter((x) => x === i).length);
  console.log(`# ${creator.size} sessions created through nginx: ${counts.join(' + ')} by replica 0 + 1`);
  // The shared database: every replica lists every session, whoever created it.
  for (const i of [0, 1]) {
    const list = await replicas[i].api('GET', '/v1/sessions?limit=100', admin);
    assert.equal(list.status, 200, list.text);
    const ids = new Set(list.json.sessions.map((s) => s.id));
    for (const id of creator.keys()) assert.ok(ids.has(id), `replica ${i} lists ${id}`);
  }
  // Tokens are in the shared database too: both replicas accept both tokens.
  for (const i of [0, 1]) assert.equal((await replicas[i].api('GET', '/v1/domains', device)).status, 200);
});

// The routes that need the session's live state (events, speech, belief,
// next-instruction, end, the WebSocket) are the owner's; history and the session
// record are read from the shared database by any replica.
test("a replica that does not own a session answers 307 to the owner's advertise-url, with X-D4GR-Owner", async (t) => {
  if (skipUnlessOwnership(t)) return;
  for (const [id, owner] of creator) {
    const other = 1 - owner;
    const path = `/v1/sessions/${id}/belief`;
    const res = await direct(other, 'GET', path, device);
    assert.equal(res.status, 307, res.text);
    assert.equal(res.headers.get('location'), replicas[owner].url(path));
    assert.equal(res.headers.get('x-d4gr-owner'), `r${owner}`);
    assert.equal((await direct(owner, 'GET', path, device)).status, 200);
    // The log and the record: any replica, from the database.
    assert.equal((await direct(other, 'GET', `/v1/sessions/${id}/history?limit=5`, device)).status, 200);
    assert.equal((await direct(other, 'GET', `/v1/sessions/${id}`, device)).status, 200);
  }
});

test('every REST request for a session is served through nginx, by its owner when it needs the live session; no client sees a 307', async (t) => {
  if (skipUnlessOwnership(t)) return;
  let redirected = 0; let total = 0;
  for (const [id, owner] of creator) {
    const calls = [
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'faucet_1.state': 'on' } }, true],
      ['POST', `/v1/sessions/${id}/speech`, { text: 'yes' }, true],
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'hand_1.soapy': 'yes' } }, true],
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'hand_1.soapy': 'no', 'hand_1.dirty': 'no', 'hand_1.dry': 'no' } }, true],
      ['GET', `/v1/sessions/${id}/belief`, undefined, true],
      ['GET', `/v1/sessions/${id}/next-instruction`, undefined, true],
      ['GET', `/v1/sessions/${id}/history?limit=1000`, undefined, false],
      ['GET', `/v1/sessions/${id}`, undefined, false],
    ];
    for (const [m, p, b, ownersOnly] of calls) {
      const res = await lb(m, p, device, b);
      assert.equal(res.status, 200, `${m} ${p}: ${res.text.slice(0, 200)}`);
      if (ownersOnly) assert.equal(answeredBy(res.upstream), owner, `${m} ${p} answered by the owner (upstream ${res.upstream})`);
      else assert.ok(!followed(res.upstream), `${m} ${p} answered where the hash sent it (upstream ${res.upstream})`);
      total++;
      if (followed(res.upstream)) redirected++;
    }
    // The POST bodies reached the owner whole, also through a followed 307.
    const h = await replicas[owner].api('GET', `/v1/sessions/${id}/history?limit=1000`, admin);
    assert.equal(h.json.events.filter((e) => e.kind === 'sensor').length, 3);
  }
  console.log(`# ${total} requests, ${redirected} of them through a followed 307`);
  assert.ok(redirected > 0, 'some requests hashed to the non-owner (the 307 path was exercised)');
});

test('the WebSocket through nginx reaches the owner, through a followed 307 when the hash picks the other', async (t) => {
  if (skipUnlessOwnership(t)) return;
  let redirected = 0;
  for (const [id, owner] of creator) {
    const c = await connectWs({ port: nginxPort, path: `/v1/sessions/${id}/ws?after=0`, protocols: ['d4gr.v1', 'bearer.' + device] });
    assert.equal(c.status, 101, c.body);
    assert.equal(answeredBy(c.headers['x-d4gr-upstream']), owner, `the upgrade went to the owner (${c.headers['x-d4gr-upstream']})`);
    if (followed(c.headers['x-d4gr-upstream'])) redirected++;
    const first = await c.ws.next();
    assert.equal(first.seq, 1, 'the replay starts at seq 1');
    c.ws.send({ type: 'sensor', readings: { 'hand_1.dry': 'yes' }, id: 'lb' });
    const ack = await c.ws.until((m) => m.kind === 'sensor' && m.id === 'lb');
    assert.equal(ack.data.source, 'ws');
    c.ws.close();
  }
  console.log(`# ${creator.size} WebSocket upgrades, ${redirected} of them through a followed 307`);
  assert.ok(redirected > 0, 'an upgrade followed the 307 to the owner');
});

function counter(metrics, route, method, status) {
  let n = 0;
  for (const line of metrics.split('\n')) {
    if (!line.startsWith('d4gr_http_requests_total{')) continue;
    if (line.includes(`route="${route}"`) && line.includes(`method="${method}"`) && line.includes(`status="${status}"`)) n += Number(line.split(' ').pop());
  }
  return n;
}

test("each replica's /metrics counts exactly its own sessions' events; nginx's log names the owner last", async (t) => {
  if (skipUnlessOwnership(t)) return;
  for (const [i, rep] of replicas.entries()) {
    const m = (await rep.api('GET', '/metrics')).text;
    const owned = [...creator.values()].filter((r) => r === i).length;
    assert.equal(counter(m, '/v1/sessions/{id}/events', 'POST', '200'), 3 * owned, `replica ${i}: 3 events for each of its ${owned} sessions`);
    assert.equal(counter(m, '/v1/sessions/{id}/speech', 'POST', '200'), owned, `replica ${i}: one answer per session`);
  }
  const log = readFileSync(join(dir, 'access.log'), 'utf8').trim().split('\n');
  for (const line of log) {
    const sid = /session=(\S+)/.exec(line)?.[1];
    if (!sid || !creator.has(sid)) continue;
    assert.ok(!/" 307 /.test(line), `no 307 reached a client: ${line}`);
    if (!/\/(events|speech|belief|next-instruction|ws)" /.test(line)) continue;  // the owner's routes
    const up = /upstream=(.*) rt=/.exec(line)[1];
    assert.equal(answeredBy(up), creator.get(sid), line);
  }
  assert.ok(!log.some((l) => /access_token|d4gr_[A-Za-z0-9_-]{43}/.test(l)), 'no token in the access log');
});

test('a replica killed with SIGKILL: its WebSocket clients reconnect through nginx with after=SEQ, lose nothing, and are served by the other within 10 s', async (t) => {
  if (skipUnlessOwnership(t)) return;
  const dead = 1; const alive = 0;
  let theirs = [...creator].filter(([, x]) => x === dead).map(([id]) => id);
  if (theirs.length === 0) {
    // All sessions happened to land on replica 0: make one on replica 1 directly.
    const r = await replicas[dead].api('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'always_ask' });
    assert.equal(r.status, 201, r.text);
    creator.set(r.json.id, dead);
    theirs = [r.json.id];
  }
  const id = theirs[0];
  // A live client on the doomed owner, through nginx, with every event acknowledged.
  const c = await connectWs({ port: nginxPort, path: `/v1/sessions/${id}/ws?after=0`, protocols: ['d4gr.v1', 'bearer.' + device] });
  assert.equal(c.status, 101, c.body);
  assert.equal(answeredBy(c.headers['x-d4gr-upstream']), dead);
  let seen = 0;
  const seqs = [];
  // One frame per logged event (it has a `kind`); control frames (pong, error) have a `type`.
  const take = (m) => { if (m.kind !== undefined) { seqs.push(m.seq); seen = Math.max(seen, m.seq); } };
  c.ws.send({ type: 'sensor', readings: { 'faucet_1.state': 'off' }, id: 'before-kill' });
  await c.ws.until((m) => { take(m); return m.kind === 'sensor' && m.id === 'before-kill'; });
  const acked = (await replicas[dead].api('GET', `/v1/sessions/${id}`, admin)).json.last_seq;
  // Drain what is already sent (the replay), then kill.
  while (seen < acked) take(await c.ws.next());
  await replicas[dead].stop('SIGKILL');
  await c.ws.waitClose(5000);

  const killedAt = Date.now();
  let again = null; let attempts = 0;
  while (Date.now() - killedAt < 10000) {
    attempts++;
    try {
      const r = await connectWs({ port: nginxPort, path: `/v1/sessions/${id}/ws?after=${seen}`, protocols: ['d4gr.v1', 'bearer.' + device], timeout: 3000 });
      if (r.status === 101) { again = r; break; }
    } catch { /* refused or cut: try again */ }
    await new Promise((res) => setTimeout(res, 250));
  }
  const took = Date.now() - killedAt;
  assert.ok(again, `reconnected through nginx within 10 s (${attempts} attempts)`);
  assert.equal(answeredBy(again.headers['x-d4gr-upstream']), alive, `served by the other replica (${again.headers['x-d4gr-upstream']})`);
  console.log(`# WebSocket reconnected through nginx ${took} ms after the SIGKILL, ${attempts} attempt(s)`);
  // Nothing lost: the new owner continues the same log after SEQ.
  again.ws.send({ type: 'sensor', readings: { 'faucet_1.state': 'on' }, id: 'after-kill' });
  const ack = await again.ws.until((m) => { take(m); return m.kind === 'sensor' && m.id === 'after-kill'; });
  assert.equal(ack.data.source, 'ws');
  again.ws.close();
  const h = await replicas[alive].api('GET', `/v1/sessions/${id}/history?limit=1000`, admin);
  assert.equal(h.status, 200, h.text);
  const logSeqs = h.json.events.map((e) => e.seq);
  assert.deepEqual(logSeqs, logSeqs.map((_, k) => k + 1), 'the log is gapless 1..N');
  assert.ok(logSeqs.length > acked, `the log went on past the ${acked} events acknowledged before the kill`);
  assert.ok(h.json.events.some((e) => e.kind === 'sensor' && e.id === 'before-kill'), 'the acknowledged event is there');
  assert.ok(h.json.events.some((e) => e.kind === 'sensor' && e.id === 'after-kill'), "the new owner's event is there");
  assert.ok(new Set(seqs).size === seqs.length, 'no frame was delivered twice across the reconnect');

  // The dead replica's other sessions answer through nginx too (taken over on demand).
  for (const other of theirs.slice(1)) {
    const res = await lb('POST', `/v1/sessions/${other}/events`, device, { readings: { 'faucet_1.state': 'off' } });
    assert.equal(res.status, 200, res.text);
    assert.equal(answeredBy(res.upstream), alive);
  }
  // Back on the same port with the same id: it owns nothing of what was taken over,
  // and nginx still serves those sessions (hash to it, then a followed 307).
  await replicas[dead].start();
  for (const sid of theirs) {
    const res = await lb('GET', `/v1/sessions/${sid}/belief`, device);
    assert.equal(res.status, 200, res.text);
    assert.equal(answeredBy(res.upstream), alive, `still served by the replica that took it over (${res.upstream})`);
  }
  assert.equal((await lb('GET', '/v1/domains', device)).status, 200);
  const page = await lb('GET', '/');
  assert.equal(page.status, existsSync(join(repo, 'web/dist/index.html')) ? 200 : 404);
});

// Paths a browser would never send, written raw (fetch normalises them):
// nginx refuses the traversal shapes itself, and nothing outside the web
// root comes back whichever layer answers.
test('traversal paths are refused at nginx and never return a file', async () => {
  const raw = (target) => new Promise((resolve, reject) => {
    // write, not end: a half-closed client makes nginx abandon a proxied request.
    const sock = net.connect(nginxPort, '127.0.0.1', () => sock.write(`GET ${target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n`));
    let out = '';
    sock.on('data', (d) => { out += d; });
    sock.on('end', () => resolve(out));
    sock.on('error', reject);
  });
  for (const target of ['//etc/passwd', '/%2Fetc%2Fpasswd', '/../etc/passwd', '/%2e%2e/etc/passwd', '/.%2e/x', '/a%00b', '/%5c..%5cx', '//proc/self/cwd/d4gr.db']) {
    const res = await raw(target);
    const status = Number(res.slice(9, 12));
    assert.ok(status === 400 || status === 404, `${target} -> ${res.slice(0, 80)}`);
    assert.ok(!res.includes('root:x:0:0'), target);
    assert.ok(!res.includes('SQLite format 3'), target);
  }
});
