// docs/openapi.yaml against the real server: every documented operation is
// called and its reply checked against the documented schema (strictly: an
// undocumented member is a failure); every route the server has is
// documented; methods a path does not document are refused with 405; the
// documented errors are provoked and their problem+json bodies checked
// (type, title, status, code, detail; the code is one the response names);
// the WebSocket's handshake and messages match x-websocket and the Ws* schemas.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, cpSync, mkdirSync, readdirSync } from 'node:fs';
import { join } from 'node:path';
import { ServerProcess, requireWeb, repo, tempDir, until } from './harness.mjs';
import { makeValidator } from './schema.mjs';
import { connectWs } from './ws-client.mjs';

const YAML = requireWeb('yaml');
const spec = YAML.parse(readFileSync(join(repo, 'docs/openapi.yaml'), 'utf8'));
const { validate, resolve } = makeValidator(spec);
const METHODS = ['get', 'put', 'post', 'delete', 'patch'];

let srv; let admin; let device; let care; let bob;
let open; let ended;  // session ids
const observed = new Map();  // "METHOD /path" -> Set(status)

function note(op, status) {
  if (!observed.has(op)) observed.set(op, new Set());
  observed.get(op).add(status);
}

before(async () => {
  const dir = tempDir('d4gr-openapi-');
  const domains = join(dir, 'domains');
  mkdirSync(domains);
  for (const f of readdirSync(join(repo, 'domains'))) if (f.endsWith('.json')) cpSync(join(repo, 'domains', f), join(domains, f));
  srv = new ServerProcess({ dir, domains, name: 'd4gr-openapi' });
  admin = srv.token('admin');
  device = srv.token('device', ['ann']);
  care = srv.token('caregiver', ['ann']);
  bob = srv.token('device', ['bob']);
  await srv.start(0);
  open = (await srv.api('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'always_ask', seed: 1 })).json.id;
  await srv.api('POST', `/v1/sessions/${open}/events`, device, { readings: { 'faucet_1.state': 'on' } });
  ended = (await srv.api('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'htn' })).json.id;
  await srv.api('DELETE', `/v1/sessions/${ended}`, device);
});

after(async () => {
  await srv?.stop();
  if (process.env.D4GR_KEEP_TMP !== '1') srv?.cleanup();
});

function operation(path, method) {
  const op = spec.paths[path]?.[method.toLowerCase()];
  assert.ok(op, `${method} ${path} is documented`);
  return op;
}

function responseOf(path, method, status) {
  const op = operation(path, method);
  const r = op.responses[String(status)];
  assert.ok(r, `${method} ${path} documents status ${status} (has ${Object.keys(op.responses)})`);
  return resolve(r);
}

// Checks a reply against the documentation of `path`/`method`.
function check(path, method, res) {
  note(`${method} ${path}`, res.status);
  const r = responseOf(path, method, res.status);
  const ctype = (res.headers.get?.('content-type') ?? res.headers['content-type'] ?? '').split(';')[0].trim();
  if (!r.content) return;
  const media = r.content[ctype];
  assert.ok(media, `${method} ${path} ${res.status}: content type ${ctype} is documented (${Object.keys(r.content)})`);
  if (ctype.includes('json')) {
    const errs = validate(media.schema, res.json, '', { strict: true });
    assert.deepEqual(errs, [], `${method} ${path} ${res.status} body: ${JSON.stringify(res.json).slice(0, 400)}`);
  }
  if (ctype === 'application/problem+json') checkProblem(path, method, res, r);
  for (const h of Object.keys(r.headers || {})) {
    if (['Location', 'Allow', 'WWW-Authenticate', 'Retry-After', 'Upgrade'].includes(h)) {
      assert.ok(res.headers.get(h), `${method} ${path} ${res.status}: header ${h}`);
    }
  }
}

function checkProblem(path, method, res, documented) {
  const p = res.json;
  for (const k of ['type', 'title', 'status', 'code', 'detail']) assert.ok(p && k in p, `problem has ${k}: ${res.text}`);
  assert.equal(p.status, res.status, 'problem status = HTTP status');
  assert.equal(p.type, 'urn:d4gr:problem:' + p.code);
  assert.ok(p.detail.length > 0 && p.title.length > 0);
  const codes = [...(documented.description || '').matchAll(/`([a-z_]+)`/g)].map((m) => m[1]).filter((c) => resolve({ $ref: '#/components/schemas/ProblemCode' }).enum.includes(c));
  assert.ok(codes.includes(p.code), `${method} ${path} ${res.status}: code ${p.code} is one the response documents (${codes})`);
}

const S = (id) => (p) => p.replace('{id}', id);

// ---- every documented operation, called the way it is meant to be ----

const happy = {
  'GET /healthz': () => srv.api('GET', '/healthz'),
  'GET /readyz': () => srv.api('GET', '/readyz'),
  'GET /metrics': () => srv.api('GET', '/metrics'),
  'GET /v1/domains': () => srv.api('GET', '/v1/domains', device),
  'GET /v1/domains/{name}': () => srv.api('GET', '/v1/domains/kitchen', care),
  'PUT /v1/domains/{name}': async () => {
    const doc = JSON.parse(readFileSync(join(repo, 'domains/kitchen.json'), 'utf8'));
    doc.name = 'kitchen_copy';
    const first = await srv.api('PUT', '/v1/domains/kitchen_copy', admin, doc);
    check('/v1/domains/{name}', 'PUT', first);
    assert.equal(first.status, 201);
    const again = await srv.api('PUT', '/v1/domains/kitchen_copy', admin, doc);
    assert.equal(again.status, 200);
    return again;
  },
  'GET /v1/sessions': () => srv.api('GET', '/v1/sessions?status=open&limit=10', care),
  'POST /v1/sessions': () => srv.api('POST', '/v1/sessions', admin, { user_id: 'ann', domain: 'blocks', policy: 'htn', seed: 3, sensor_reliability: 0.9 }),
  'GET /v1/sessions/{id}': () => srv.api('GET', `/v1/sessions/${open}`, care),
  'DELETE /v1/sessions/{id}': async () => {
    const id = (await srv.api('POST', '/v1/sessions', device, { domain: 'kitchen' })).json.id;
    return srv.api('DELETE', `/v1/sessions/${id}`, device);
  },
  'POST /v1/sessions/{id}/events': () => srv.api('POST', `/v1/sessions/${open}/events`, device, { readings: { 'hand_1.soapy': 'yes' }, time: Date.now() }),
  'POST /v1/sessions/{id}/speech': () => srv.api('POST', `/v1/sessions/${open}/speech`, device, { text: 'yes I did' }),
  'GET /v1/sessions/{id}/belief': () => srv.api('GET', `/v1/sessions/${open}/belief`, care),
  'GET /v1/sessions/{id}/next-instruction': () => srv.api('GET', `/v1/sessions/${open}/next-instruction`, care),
  'GET /v1/sessions/{id}/history': async () => {
    const page1 = await srv.api('GET', `/v1/sessions/${open}/history?after=0&limit=2`, care);
    check('/v1/sessions/{id}/history', 'GET', page1);
    assert.equal(page1.json.has_more, true);
    assert.equal(page1.json.events.length, 2);
    const page2 = await srv.api('GET', `/v1/sessions/${open}/history?after=${page1.json.next_after}&limit=1000`, care);
    assert.equal(page2.json.events[0].seq, page1.json.next_after + 1);
    // Every history item is the documented event object of its kind, its data included.
    const byKind = { sensor: 'SensorEventLogged', speech: 'SpeechEventLogged', question: 'QuestionEventLogged', instruction: 'InstructionEventLogged', belief: 'BeliefEventLogged', end: 'EndEventLogged' };
    for (const e of [...page1.json.events, ...page2.json.events]) {
      const errs = validate({ $ref: '#/components/schemas/' + byKind[e.kind] }, e, `/${e.kind}`, { strict: true });
      assert.deepEqual(errs, [], JSON.stringify(e).slice(0, 300));
    }
    return page2;
  },
  'GET /v1/sessions/{id}/ws': async () => {
    const r = await connectWs({ port: srv.port, path: `/v1/sessions/${open}/ws?after=0`, protocols: ['d4gr.v1', 'bearer.' + device] });
    assert.equal(r.headers['sec-websocket-protocol'], 'd4gr.v1');
    r.ws.close();
    return { status: r.status, headers: new Headers(), json: null };
  },
  'GET /v1/tokens': () => srv.api('GET', '/v1/tokens', admin),
  'POST /v1/tokens': () => srv.api('POST', '/v1/tokens', admin, { scope: 'caregiver', user_ids: ['ann', 'bob'], label: 'night shift' }),
  'DELETE /v1/tokens/{id}': async () => {
    const t = (await srv.api('POST', '/v1/tokens', admin, { scope: 'device', user_ids: ['carl'] })).json;
    const r = await srv.api('DELETE', `/v1/tokens/${t.id}`, admin);
    // Revoked: it stops working (within the token cache time).
    await until('the revoked token to be refused', async () => (await srv.api('GET', '/v1/sessions', t.token)).status === 401, { timeout: 15000, every: 250 });
    return r;
  },
  'GET /': async () => {
    const r = await srv.api('GET', '/');
    assert.match(r.text, /<html/);
    const c = await srv.api('GET', '/caregiver.html');
    assert.equal(c.status, 200);
    return r;
  },
};

test('every documented operation has a call here, and every call is documented', () => {
  const documented = Object.entries(spec.paths).flatMap(([p, item]) => METHODS.filter((m) => item[m]).map((m) => `${m.toUpperCase()} ${p}`));
  assert.deepEqual(documented.sort(), Object.keys(happy).sort());
});

test('docs/openapi.yaml passes a standard OpenAPI 3.1 validator', async () => {
  // @seriousme/openapi-schema-validator checks the document against the official
  // OpenAPI 3.1 JSON Schema: what other tools (generators, gateways) will read.
  const { pathToFileURL } = await import('node:url');
  const mod = await import(pathToFileURL(requireWeb.resolve('@seriousme/openapi-schema-validator')).href);
  const validator = new mod.Validator();
  const result = await validator.validate(spec);
  assert.equal(validator.version, '3.1');
  assert.ok(result.valid, JSON.stringify(result.errors, null, 1));
});

test("every route the server has is documented", () => {
  // The server's own route table (rest_api.cpp: rest_api::routes(), one label per resource).
  const src = readFileSync(join(repo, 'server/src/rest_api.cpp'), 'utf8');
  const table = src.slice(src.indexOf('rest_api::routes() {'), src.indexOf('rest_api::match('));
  // A label follows its pattern ("}, ") or stands on its own line.
  const templates = new Set([...table.matchAll(/(?:\},\s*|^\s*)"(\/[a-z0-9/{}_-]*)",/gm)].map((m) => m[1]));
  assert.ok([...templates].some((t) => t.startsWith('/v1/sessions/{id}/')), 'found the session sub-resources in rest_api.cpp');
  const docPaths = Object.keys(spec.paths).map((p) => p.replace(/\{[a-z]+\}/g, '{x}'));
  for (const t of templates) {
    if (t === '/v1') continue;
    assert.ok(docPaths.includes(t.replace(/\{[a-z]+\}/g, '{x}')), `server route ${t} is in docs/openapi.yaml`);
  }
  assert.ok(templates.size >= 12, [...templates].join(' '));
});

test('each operation answers as documented', async () => {
  for (const [key, run] of Object.entries(happy)) {
    const [method, path] = key.split(' ');
    const res = await run();
    assert.ok(res.status < 300 || res.status === 101, `${key}: ${res.status} ${res.text ?? ''}`);
    if (res.status !== 101) check(path, method, res);
    else note(key, 101);
  }
});

test('no token: 401 problem on every authenticated operation', async () => {
  for (const [path, item] of Object.entries(spec.paths)) {
    for (const m of METHODS.filter((x) => item[x])) {
      const op = item[m];
      if (!op.responses['401']) continue;
      const concrete = path.replace('{id}', open).replace('{name}', 'kitchen');
      if (path.endsWith('/ws')) {
        const r = await connectWs({ port: srv.port, path: concrete });
        assert.equal(r.status, 401);
        check(path, 'GET', { status: r.status, headers: new Headers(r.headers), json: JSON.parse(r.body), text: r.body });
        continue;
      }
      const r = await srv.api(m.toUpperCase(), concrete, null, ['post', 'put'].includes(m) ? {} : undefined);
      assert.equal(r.status, 401, `${m} ${path}`);
      assert.match(r.headers.get('www-authenticate') || '', /^Bearer/);
      check(path, m.toUpperCase(), r);
      const bad = await srv.api(m.toUpperCase(), concrete, 'd4gr_' + 'x'.repeat(43), ['post', 'put'].includes(m) ? {} : undefined);
      assert.equal(bad.status, 401, `${m} ${path} with an unknown token`);
    }
  }
});

test('undocumented methods: 405 with Allow naming exactly the documented ones', async () => {
  for (const [path, item] of Object.entries(spec.paths)) {
    if (path === '/') continue;  // static files: any other method is 404 not_found
    if (path.endsWith('/ws')) continue;  // its own tests below
    const allowed = METHODS.filter((m) => item[m]).map((m) => m.toUpperCase());
    const concrete = path.replace('{id}', open).replace('{name}', 'kitchen');
    for (const m of METHODS.map((x) => x.toUpperCase()).filter((x) => !allowed.includes(x))) {
      const r = await srv.api(m, concrete, admin, ['POST', 'PUT', 'PATCH'].includes(m) ? {} : undefined);
      assert.equal(r.status, 405, `${m} ${path}: ${r.text}`);
      const allow = (r.headers.get('allow') || '').split(',').map((s) => s.trim()).filter((s) => s !== 'HEAD' && s !== 'OPTIONS');
      assert.deepEqual(allow.sort(), allowed.sort(), `${m} ${path}: Allow`);
      const documented = resolve(spec.components.responses.MethodNotAllowed);
      assert.deepEqual(validate(documented.content['application/problem+json'].schema, r.json, '', { strict: true }), []);
      checkProblem(path, m, r, documented);
    }
  }
  const r = await srv.api('POST', '/', null, {});
  assert.equal(r.status, 404);
  check('/', 'GET', r);
});

test('documented errors: 400, 403, 404, 409, 413, 422, 426 with the documented codes', async () => {
  const cases = [
    // [path template, method, token, url, body, status, code, field?]
    ['/v1/sessions', 'POST', device, '/v1/sessions', '{"domain": ', 400, 'malformed_json'],
    ['/v1/sessions', 'POST', device, '/v1/sessions', '{"a":' + '['.repeat(40) + ']'.repeat(40) + '}', 400, 'json_too_deep'],
    ['/v1/sessions', 'GET', device, '/v1/sessions?limit=0', undefined, 400, 'invalid_parameter', '?limit'],
    ['/v1/sessions', 'GET', device, '/v1/sessions?status=maybe', undefined, 400, 'invalid_parameter', '?status'],
    ['/v1/sessions/{id}/history', 'GET', device, `/v1/sessions/${open}/history?after=-1`, undefined, 400, 'invalid_parameter', '?after'],
    ['/v1/sessions', 'POST', care, '/v1/sessions', { domain: 'kitchen', user_id: 'ann' }, 403, 'forbidden'],
    ['/v1/sessions', 'POST', device, '/v1/sessions', { domain: 'kitchen', user_id: 'bob' }, 403, 'forbidden', '/user_id'],
    ['/v1/sessions/{id}/events', 'POST', care, `/v1/sessions/${open}/events`, { readings: { 'faucet_1.state': 'off' } }, 403, 'forbidden'],
    ['/v1/sessions/{id}/speech', 'POST', care, `/v1/sessions/${open}/speech`, { text: 'yes' }, 403, 'forbidden'],
    ['/v1/sessions/{id}', 'DELETE', care, `/v1/sessions/${open}`, undefined, 403, 'forbidden'],
    ['/v1/domains/{name}', 'PUT', device, '/v1/domains/kitchen', {}, 403, 'forbidden'],
    ['/v1/tokens', 'GET', care, '/v1/tokens', undefined, 403, 'forbidden'],
    ['/v1/tokens', 'POST', device, '/v1/tokens', { scope: 'admin' }, 403, 'forbidden'],
    ['/v1/tokens/{id}', 'DELETE', device, '/v1/tokens/tok_x', undefined, 403, 'forbidden'],
    ['/v1/sessions/{id}', 'GET', bob, `/v1/sessions/${open}`, undefined, 404, 'session_not_found'],
    ['/v1/sessions/{id}', 'GET', admin, '/v1/sessions/ses_nope', undefined, 404, 'session_not_found'],
    ['/v1/sessions/{id}/events', 'POST', bob, `/v1/sessions/${open}/events`, { readings: { 'faucet_1.state': 'off' } }, 404, 'session_not_found'],
    ['/v1/sessions/{id}/speech', 'POST', admin, '/v1/sessions/ses_nope/speech', { text: 'no' }, 404, 'session_not_found'],
    ['/v1/sessions/{id}/belief', 'GET', admin, '/v1/sessions/ses_nope/belief', undefined, 404, 'session_not_found'],
    ['/v1/sessions/{id}/next-instruction', 'GET', admin, '/v1/sessions/ses_nope/next-instruction', undefined, 404, 'session_not_found'],
    ['/v1/sessions/{id}/history', 'GET', bob, `/v1/sessions/${open}/history`, undefined, 404, 'session_not_found'],
    ['/v1/domains/{name}', 'GET', device, '/v1/domains/nope', undefined, 404, 'domain_not_found'],
    ['/v1/tokens/{id}', 'DELETE', admin, '/v1/tokens/tok_nope', undefined, 404, 'not_found'],
    ['/', 'GET', null, '/no-such-file.js', undefined, 404, 'not_found'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${ended}/events`, { readings: { 'faucet_1.state': 'on' } }, 409, 'session_ended'],
    ['/v1/sessions/{id}/speech', 'POST', device, `/v1/sessions/${ended}/speech`, { text: 'yes' }, 409, 'session_ended'],
    ['/v1/sessions/{id}', 'DELETE', device, `/v1/sessions/${ended}`, undefined, 409, 'session_ended'],
    ['/v1/sessions/{id}/belief', 'GET', device, `/v1/sessions/${ended}/belief`, undefined, 409, 'session_ended'],
    ['/v1/sessions/{id}/next-instruction', 'GET', device, `/v1/sessions/${ended}/next-instruction`, undefined, 409, 'session_ended'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, { readings: { 'faucet_1.state': 'on' }, pad: 'x'.repeat(70 * 1024) }, 413, 'body_too_large'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, { readings: { 'nope.state': 'on' } }, 422, 'unknown_sensor', '/readings/nope.state'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, { readings: { 'faucet_1.state': 'sideways' } }, 422, 'unknown_sensor_value', '/readings/faucet_1.state'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, { readings: {} }, 422, 'invalid_value', '/readings'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, { readings: { 'faucet_1.state': 'on' }, extra: 1 }, 422, 'unknown_field', '/extra'],
    ['/v1/sessions/{id}/events', 'POST', device, `/v1/sessions/${open}/events`, {}, 422, 'missing_field', '/readings'],
    ['/v1/sessions/{id}/speech', 'POST', device, `/v1/sessions/${open}/speech`, { text: 3 }, 422, 'wrong_type', '/text'],
    ['/v1/sessions/{id}/speech', 'POST', device, `/v1/sessions/${open}/speech`, { text: 'y'.repeat(1001) }, 422, 'string_too_long', '/text'],
    ['/v1/sessions', 'POST', device, '/v1/sessions', { domain: 'nowhere' }, 422, 'unknown_domain', '/domain'],
    ['/v1/sessions', 'POST', device, '/v1/sessions', { domain: 'kitchen', sensor_reliability: 0.2 }, 422, 'invalid_value', '/sensor_reliability'],
    ['/v1/sessions', 'POST', device, '/v1/sessions', { domain: 'kitchen', policy: 'guess' }, 422, 'invalid_value', '/policy'],
    ['/v1/tokens', 'POST', admin, '/v1/tokens', { scope: 'device', user_ids: [] }, 422, 'invalid_value', '/user_ids'],
    ['/v1/domains/{name}', 'PUT', admin, '/v1/domains/broken', { format: 'd4gr-domain', version: 1, name: 'broken', objects: [], steps: [], methods: [{ name: 'g', text: 'g', goal: true, start_steps: ['nope'], branches: [{ subtasks: [{ task: 'nope' }] }] }] }, 422, 'invalid_domain'],
  ];
  for (const [path, method, token, url, body, status, code, field] of cases) {
    const r = await srv.api(method, url, token, body);
    assert.equal(r.status, status, `${method} ${url}: ${r.text.slice(0, 300)}`);
    assert.equal(r.json?.code, code, `${method} ${url}`);
    if (field) assert.equal(r.json.field, field, `${method} ${url}: field`);
    check(path, method, r);
  }
  // A refused request changed nothing.
  const h = await srv.api('GET', `/v1/sessions/${open}/history?limit=1000`, admin);
  assert.ok(h.json.events.every((e) => !(e.kind === 'sensor' && e.data.readings['faucet_1.state'] === 'off')));
  // The invalid domain names every problem with its pointer.
  const bad = await srv.api('PUT', '/v1/domains/broken', admin, { format: 'd4gr-domain', version: 1, name: 'broken', objects: [], steps: [], methods: [{ name: 'g', text: 'g', goal: true, start_steps: ['nope'], branches: [{ subtasks: [{ task: 'nope' }] }] }] });
  assert.ok(Array.isArray(bad.json.errors) && bad.json.errors.length >= 1 && bad.json.errors.every((e) => e.field.startsWith('/')), bad.text);
  const ws409 = await connectWs({ port: srv.port, path: `/v1/sessions/${ended}/ws`, protocols: ['bearer.' + device] });
  assert.equal(ws409.status, 409);
  check('/v1/sessions/{id}/ws', 'GET', { status: 409, headers: new Headers(ws409.headers), json: JSON.parse(ws409.body), text: ws409.body });
  const ws404 = await connectWs({ port: srv.port, path: `/v1/sessions/${open}/ws`, protocols: ['bearer.' + bob] });
  assert.equal(ws404.status, 404);
});

// The WebSocket route without an upgrade: 426 whose problem status is the
// HTTP status (RFC 9457), and 405 for any other method.
test('a plain GET of the WebSocket route: 426 with Upgrade and a problem body', async () => {
  const plain = await srv.api('GET', `/v1/sessions/${open}/ws`, device);
  assert.equal(plain.status, 426);
  assert.equal(plain.headers.get('upgrade'), 'websocket');
  check('/v1/sessions/{id}/ws', 'GET', plain);
});

test('other methods on the WebSocket route: 405 with Allow: GET', async () => {
  for (const m of ['POST', 'PUT', 'DELETE', 'PATCH']) {
    const r = await srv.api(m, `/v1/sessions/${open}/ws`, device, m === 'DELETE' ? undefined : {});
    assert.equal(r.status, 405, `${m}: ${r.status}`);
    assert.match(r.headers.get('allow') || '', /GET/);
  }
});

test('429: too many events for one session, with Retry-After', async () => {
  const id = (await srv.api('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'htn' })).json.id;
  const all = await Promise.all(Array.from({ length: 45 }, (_, i) => srv.api('POST', `/v1/sessions/${id}/events`, device, { readings: { 'faucet_1.state': i % 2 ? 'off' : 'on' } })));
  const statuses = new Set(all.map((r) => r.status));
  assert.ok([...statuses].every((s) => s === 200 || s === 429), [...statuses].join(','));
  const limited = all.find((r) => r.status === 429);
  assert.ok(limited, 'at least one of 45 simultaneous events is rate limited');
  assert.ok(Number(limited.headers.get('retry-after')) >= 1);
  check('/v1/sessions/{id}/events', 'POST', limited);
});

test('WebSocket: handshake, resume with after, every message as documented', async () => {
  const ws = spec['x-websocket'];
  // A frame with `kind` is an event (the history item's shape); one with `type` a control message.
  const what = (m) => ('kind' in m ? 'event' : m.type);
  const schemaOf = (m) => ws.server_to_client[what(m)];
  const checkFrame = (m) => {
    assert.ok(!('kind' in m && 'type' in m), `a frame is an event or a control message: ${JSON.stringify(m).slice(0, 120)}`);
    assert.ok(schemaOf(m), `documented message ${what(m)}`);
    const errs = validate(schemaOf(m), m, `/${what(m)}`, { strict: true });
    assert.deepEqual(errs, [], JSON.stringify(m).slice(0, 300));
  };
  const id = (await srv.api('POST', '/v1/sessions', device, { domain: 'kitchen', policy: 'always_ask', seed: 4 })).json.id;
  await srv.api('POST', `/v1/sessions/${id}/events`, device, { readings: { 'faucet_1.state': 'on' } });

  // Only bearer offered: the server selects it (a browser needs one of its offers back).
  const a = await connectWs({ port: srv.port, path: `/v1/sessions/${id}/ws?after=0`, protocols: ['bearer.' + device] });
  assert.equal(a.status, 101);
  assert.equal(a.headers['sec-websocket-protocol'], 'bearer.' + device);
  // Replay: the logged frames after 0, in order.
  const replay = [await a.ws.next(), await a.ws.next(), await a.ws.next()];
  assert.deepEqual(replay.map((f) => f.seq), [1, 2, 3]);
  assert.deepEqual(replay.map((f) => f.kind), ['sensor', 'question', 'belief']);
  replay.forEach(checkFrame);
  // One shape: the replayed frames are the history items.
  const hist = await srv.api('GET', `/v1/sessions/${id}/history?limit=3`, device);
  assert.deepEqual(replay, hist.json.events);

  a.ws.send({ type: 'ping', id: 'p1' });
  const pong = await a.ws.until((m) => m.type === 'pong');
  assert.equal(pong.id, 'p1');
  assert.equal(pong.last_seq, 3);
  checkFrame(pong);

  // A caregiver watches read-only, resuming after seq 2 (access_token in the query).
  const c = await connectWs({ port: srv.port, path: `/v1/sessions/${id}/ws?after=2&access_token=${care}` });
  assert.equal(c.status, 101);
  const first = await c.ws.next();
  assert.equal(first.seq, 3, 'resumes after=2 with seq 3');

  // Input over the socket: its ack carries the client id; every watcher sees the same stream.
  a.ws.send({ type: 'speech', text: 'no', id: 7 });
  const seen = [];
  for (;;) {
    const m = await a.ws.next();
    checkFrame(m);
    seen.push(m);
    if (m.kind === 'belief') break;
  }
  assert.equal(seen[0].kind, 'speech');
  assert.equal(seen[0].id, 7);
  assert.equal(seen[0].data.answer, 'no');
  assert.equal(seen.at(-1).id, 7, 'every event of the input carries its id');
  const cSeen = [];
  while (cSeen.length < seen.length) cSeen.push(await c.ws.next());
  assert.deepEqual(cSeen.map((m) => m.seq), seen.map((m) => m.seq));

  a.ws.send({ type: 'sensor', readings: { 'hand_1.soapy': 'yes' }, id: 's1' });
  const ack = await a.ws.until((m) => m.kind === 'sensor');
  assert.equal(ack.id, 's1');
  checkFrame(ack);

  // Errors come back as frames with the client's id.
  a.ws.send({ type: 'dance', id: 'x' });
  const e1 = await a.ws.until((m) => m.type === 'error');
  assert.equal(e1.code, 'unknown_message_type');
  assert.equal(e1.id, 'x');
  checkFrame(e1);
  a.ws.send({ type: 'sensor', readings: { 'nope.state': 'on' }, id: 'y' });
  const e2 = await a.ws.until((m) => m.type === 'error');
  assert.equal(e2.code, 'unknown_sensor');
  assert.equal(e2.field, '/readings/nope.state');
  c.ws.send({ type: 'speech', text: 'yes', id: 'z' });
  const e3 = await c.ws.until((m) => m.type === 'error');
  assert.equal(e3.code, 'forbidden');
  checkFrame(e3);

  // Ending the session: the end ack, then close 1000 for every watcher.
  await srv.api('DELETE', `/v1/sessions/${id}`, device);
  const end = await a.ws.until((m) => m.kind === 'end');
  checkFrame(end);
  assert.equal((await a.ws.waitClose()).code, 1000);
  assert.equal((await c.ws.waitClose()).code, 1000);
});

test('every documented status of the calls above was seen where it should be', () => {
  // Each operation was answered with a documented success at least once.
  for (const key of Object.keys(happy)) {
    const s = observed.get(key);
    assert.ok(s && [...s].some((x) => x < 300 || x === 101), `${key} answered successfully`);
  }
});

test('/metrics counts only documented routes', async () => {
  const r = await srv.api('GET', '/metrics');
  assert.match(r.headers.get('content-type'), /^text\/plain/);
  const routes = new Set([...r.text.matchAll(/route="([^"]+)"/g)].map((m) => m[1]));
  assert.ok(routes.size >= 10, [...routes].join(' '));
  for (const route of routes) {
    if (route === 'static' || route === 'unmatched' || route === '/') continue;
    assert.ok(spec.paths[route], `metrics route ${route} is documented`);
  }
});
