// Two d4gr-server replicas behind nginx on loopback (deploy/nginx.conf.template):
// shows that every request naming a session — REST and WebSocket — reaches the
// replica that owns it, by three independent witnesses: the X-D4GR-Upstream
// header nginx adds, each replica's own store (the other replica has never
// heard of the session) and each replica's /metrics counters; and that the
// routing survives a replica restart.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { readFileSync, writeFileSync, mkdirSync, existsSync } from 'node:fs';
import net from 'node:net';
import { join } from 'node:path';
import { ServerProcess, findServer, tempDir, until, repo } from '../tests/web/harness.mjs';
import { connectWs } from '../tests/web/ws-client.mjs';

const NGINX = process.env.D4GR_NGINX || '/usr/sbin/nginx';
const SESSIONS_PER_REPLICA = 3;
let dir; let replicas; let nginx; let nginxPort; let admin; let device;
const owner = new Map();  // session id -> replica index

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
  const res = await fetch(`http://127.0.0.1:${nginxPort}${path}`, { method, headers: h, body: body === undefined ? undefined : JSON.stringify(body) });
  const text = await res.text();
  let json = null;
  try { json = JSON.parse(text); } catch { /* not JSON */ }
  return { status: res.status, headers: res.headers, json, text, upstream: res.headers.get('x-d4gr-upstream') };
}

const replicaOf = (addr) => replicas.findIndex((r) => addr === `127.0.0.1:${r.port}`);

before(async () => {
  dir = tempDir('d4gr-deploy-');
  const server = findServer();
  // One set of tokens for the fleet: created in replica 0's database, then
  // copied to the others with the online backup before their first start.
  replicas = [0, 1].map((i) => {
    mkdirSync(join(dir, `r${i}`));
    return new ServerProcess({ server, dir: join(dir, `r${i}`), name: `replica-${i}` });
  });
  admin = replicas[0].token('admin');
  device = replicas[0].token('device', ['ann']);
  execFileSync(server, ['backup', replicas[1].db, '--db', replicas[0].db], { stdio: 'ignore' });
  for (const r of replicas) await r.start(0);

  nginxPort = await freePort();
  const conf = readFileSync(join(repo, 'deploy/nginx.conf.template'), 'utf8')
    .replaceAll('@RUNDIR@', dir)
    .replaceAll('@PORT@', String(nginxPort))
    .replace(/^@SERVERS@$/m, replicas.map((r) => `        server 127.0.0.1:${r.port} max_fails=0;`).join('\n'));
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

// Creating a session: POST /v1/sessions goes to whichever replica nginx picks
// (no session id yet), which mints a random id. If that id does not hash to
// the creating replica, the session would be unreachable through nginx, so
// the client ends it on its creator and tries again (README.md: "create and
// probe"; two tries on average with two replicas). A server-side change
// (client-chosen ids, or ids minted to hash home) would make this one call.
async function createOwned(body) {
  for (let attempt = 1; attempt <= 20; attempt++) {
    const r = await lb('POST', '/v1/sessions', device, body);
    assert.equal(r.status, 201, r.text);
    const creator = replicaOf(r.upstream);
    assert.ok(creator >= 0, `the creating replica is named: ${r.upstream}`);
    const probe = await lb('GET', `/v1/sessions/${r.json.id}`, device);
    if (probe.status === 200) {
      assert.equal(replicaOf(probe.upstream), creator);
      return { id: r.json.id, replica: creator, attempts: attempt };
    }
    assert.equal(probe.status, 404, 'the other replica does not know the session');
    assert.notEqual(replicaOf(probe.upstream), creator);
    const end = await replicas[creator].api('DELETE', `/v1/sessions/${r.json.id}`, device);
    assert.equal(end.status, 200);
  }
  throw new Error('could not create an owned session in 20 tries');
}

test('sessions are created on the replica their id hashes to, on both replicas', async () => {
  const count = [0, 0];
  let tries = 0;
  while (Math.min(...count) < SESSIONS_PER_REPLICA && tries < 60) {
    const s = await createOwned({ domain: 'kitchen', policy: 'always_ask' });
    tries += s.attempts;
    if (count[s.replica] >= SESSIONS_PER_REPLICA) {
      await lb('DELETE', `/v1/sessions/${s.id}`, device);
      continue;
    }
    owner.set(s.id, s.replica);
    count[s.replica]++;
  }
  assert.deepEqual(count, [SESSIONS_PER_REPLICA, SESSIONS_PER_REPLICA], `sessions per replica after ${tries} creations`);
  console.log(`# ${owner.size} sessions, ${count.join(' + ')}, in ${tries} creation attempts`);
});

test("every REST request for a session reaches its owner; the other replica never hears of it", async () => {
  for (const [id, r] of owner) {
    const calls = [
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'faucet_1.state': 'on' } }],
      ['POST', `/v1/sessions/${id}/speech`, { text: 'yes' }],
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'hand_1.soapy': 'yes' } }],
      ['POST', `/v1/sessions/${id}/events`, { readings: { 'hand_1.soapy': 'no', 'hand_1.dirty': 'no', 'hand_1.dry': 'no' } }],
      ['GET', `/v1/sessions/${id}/belief`],
      ['GET', `/v1/sessions/${id}/next-instruction`],
      ['GET', `/v1/sessions/${id}/history?limit=1000`],
      ['GET', `/v1/sessions/${id}`],
    ];
    for (const [m, p, b] of calls) {
      const res = await lb(m, p, device, b);
      assert.equal(res.status, 200, `${m} ${p}: ${res.text.slice(0, 200)}`);
      assert.equal(replicaOf(res.upstream), r, `${m} ${p} answered by replica ${r}`);
    }
    // Witness 2: the stores. The owner has the whole history; the other has no such session.
    const mine = await replicas[r].api('GET', `/v1/sessions/${id}/history?limit=1000`, admin);
    assert.equal(mine.json.events.filter((e) => e.kind === 'sensor').length, 3);
    const other = await replicas[1 - r].api('GET', `/v1/sessions/${id}`, admin);
    assert.equal(other.status, 404, 'the other replica has never seen the session');
  }
});

test('the WebSocket through nginx reaches the owner too', async () => {
  for (const [id, r] of owner) {
    const c = await connectWs({ port: nginxPort, path: `/v1/sessions/${id}/ws?after=0`, protocols: ['d4gr.v1', 'bearer.' + device] });
    assert.equal(c.status, 101, c.body);
    assert.equal(replicaOf(c.headers['x-d4gr-upstream']), r, 'the upgrade went to the owner');
    const first = await c.ws.next();
    assert.equal(first.seq, 1, 'the replay starts at seq 1: the owner has the history');
    c.ws.send({ type: 'sensor', readings: { 'hand_1.dry': 'yes' }, id: 'lb' });
    const ack = await c.ws.until((m) => m.kind === 'sensor' && m.id === 'lb');
    assert.equal(ack.data.source, 'ws');
    c.ws.close();
    const mine = await replicas[r].api('GET', `/v1/sessions/${id}/history?limit=1000`, admin);
    assert.ok(mine.json.events.some((e) => e.kind === 'sensor' && e.id === 'lb'), 'the owner logged the WebSocket input');
  }
});

function counter(metrics, route, method, status) {
  let n = 0;
  for (const line of metrics.split('\n')) {
    if (!line.startsWith('d4gr_http_requests_total{')) continue;
    if (line.includes(`route="${route}"`) && line.includes(`method="${method}"`) && line.includes(`status="${status}"`)) n += Number(line.split(' ').pop());
  }
  return n;
}

test("each replica's /metrics counts exactly its own sessions' events", async () => {
  for (const [i, rep] of replicas.entries()) {
    const m = (await rep.api('GET', '/metrics')).text;
    const owned = [...owner.values()].filter((r) => r === i).length;
    assert.equal(counter(m, '/v1/sessions/{id}/events', 'POST', '200'), 3 * owned, `replica ${i}: 3 events for each of its ${owned} sessions`);
    assert.equal(counter(m, '/v1/sessions/{id}/speech', 'POST', '200'), owned, `replica ${i}: one answer per session`);
  }
  // Witness 3: nginx's own log names the same owner for every session line.
  const log = readFileSync(join(dir, 'access.log'), 'utf8').trim().split('\n');
  for (const line of log) {
    const sid = /session=(\S+)/.exec(line)?.[1];
    if (!sid || !owner.has(sid)) continue;
    const up = /upstream=(\S+)/.exec(line)[1];
    assert.equal(replicaOf(up), owner.get(sid), line);
  }
  assert.ok(!log.some((l) => /access_token|d4gr_[A-Za-z0-9_-]{43}/.test(l)), 'no token in the access log');
});

test('after a replica restarts, its sessions still route to it and are restored', async () => {
  const r = 1;
  const port = replicas[r].port;
  await replicas[r].stop('SIGTERM');
  const theirs = [...owner].filter(([, x]) => x === r).map(([id]) => id);
  // While it is down its sessions fail (502) instead of going to the wrong replica.
  const down = await lb('GET', `/v1/sessions/${theirs[0]}`, device);
  assert.equal(down.status, 502);
  await replicas[r].start(port);
  for (const id of theirs) {
    const res = await lb('POST', `/v1/sessions/${id}/events`, device, { readings: { 'faucet_1.state': 'off' } });
    assert.equal(res.status, 200, res.text);
    assert.equal(replicaOf(res.upstream), r);
    const seq = res.json.events[0].seq;
    assert.ok(seq > 10, `the restored session continues its log (seq ${seq})`);
  }
  // Routes without a session still work through nginx.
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
