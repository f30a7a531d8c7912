// harness.mjs — the real d4gr-server on 127.0.0.1 (ephemeral port, temp
// database) and Debian's Chromium through playwright-core, for the web,
// OpenAPI and deploy tests. No sleeps as synchronisation: everything waits for
// a condition (a port file, /readyz, an element, a history item).
import { spawn, execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import { existsSync, mkdtempSync, readFileSync, rmSync, mkdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

export const repo = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
// The tools live in web/node_modules (one lockfile: web/package-lock.json).
export const requireWeb = createRequire(join(repo, 'web/package.json'));

export const CHROMIUM = process.env.D4GR_CHROMIUM || '/usr/bin/chromium';
export const CHROMIUM_FLAGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-quic',
  '--no-first-run', '--disable-component-update', '--disable-sync',
];

export const artifacts = join(repo, 'artifacts/web');

export function findServer() {
  const candidates = [
    process.env.D4GR_SERVER,
    join(repo, 'build/release/server/d4gr-server'),
    join(repo, 'build/h4/server/d4gr-server'),
    join(repo, 'build/debug/server/d4gr-server'),
  ].filter(Boolean);
  for (const c of candidates) if (existsSync(c)) return c;
  throw new Error('d4gr-server not found (set D4GR_SERVER or build the release preset): tried ' + candidates.join(', '));
}

export function tempDir(prefix = 'd4gr-web-') {
  return mkdtempSync(join(tmpdir(), prefix));
}

export async function until(what, fn, { timeout = 15000, every = 50 } = {}) {
  const end = Date.now() + timeout;
  let last;
  for (;;) {
    try {
      const v = await fn();
      if (v) return v;
    } catch (e) {
      last = e;
    }
    if (Date.now() > end) throw new Error(`timed out waiting for ${what}` + (last ? `: ${last.message}` : ''));
    await new Promise((r) => setTimeout(r, every));
  }
}

// Creates a token with the operator command (prints only the secret on stdout).
export function makeToken(server, db, scope, users = [], label = 'test') {
  const args = ['token', 'create', '--db', db, '--scope', scope, '--label', label];
  for (const u of users) args.push('--user', u);
  return execFileSync(server, args, { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] }).trim();
}

export class ServerProcess {
  constructor({ server = findServer(), dir = tempDir(), db, web = join(repo, 'web/dist'), domains = join(repo, 'domains'), extra = [], name = 'd4gr' } = {}) {
    this.server = server;
    this.dir = dir;
    this.db = db || join(dir, 'd4gr.db');
    this.web = web;
    this.domains = domains;
    this.extra = extra;
    this.name = name;
    this.port = 0;
    this.proc = null;
    this.log = '';
    this.starts = 0;
  }

  token(scope, users = [], label) { return makeToken(this.server, this.db, scope, users, label); }

  // Starts on `port` (0: ephemeral; the first port is kept for restarts).
  async start(port = this.port) {
    const portFile = join(this.dir, `port.${++this.starts}`);
    const args = ['serve', '--bind', '127.0.0.1', '--port', String(port), '--port-file', portFile,
      '--db', this.db, '--domains', this.domains, '--web', this.web, '--threads', '1', '--workers', '2',
      '--shutdown-timeout', '5', ...this.extra];
    const env = { ...process.env };
    for (const k of Object.keys(env)) if (k.startsWith('D4GR_') && k !== 'D4GR_SERVER') delete env[k];
    this.proc = spawn(this.server, args, { env, stdio: ['ignore', 'pipe', 'pipe'] });
    const proc = this.proc;
    proc.stdout.on('data', (d) => { this.log += d; });
    proc.stderr.on('data', (d) => { this.log += d; });
    this.exited = new Promise((r) => proc.on('exit', (code, signal) => r({ code, signal })));
    await until(`${this.name} port file`, () => {
      if (proc.exitCode !== null) throw new Error(`${this.name} exited ${proc.exitCode}:\n${this.log.slice(-2000)}`);
      return existsSync(portFile) && readFileSync(portFile, 'utf8').trim();
    }, { timeout: 20000 });
    this.port = Number(readFileSync(portFile, 'utf8').trim());
    await until(`${this.name} /readyz`, async () => (await fetch(this.url('/readyz'))).status === 200, { timeout: 20000 });
    return this;
  }

  url(path = '/') { return `http://127.0.0.1:${this.port}${path}`; }

  async stop(signal = 'SIGTERM') {
    if (!this.proc || this.proc.exitCode !== null) return;
    this.proc.kill(signal);
    const r = await Promise.race([this.exited, new Promise((res) => setTimeout(() => res(null), 15000))]);
    if (!r) {
      this.proc.kill('SIGKILL');
      await this.exited;
    }
  }

  async api(method, path, token, body, headers = {}) {
    const h = { ...headers };
    if (token) h.Authorization = 'Bearer ' + token;
    if (body !== undefined && typeof body !== 'string') h['Content-Type'] = 'application/json';
    const res = await fetch(this.url(path), { method, headers: h, body: body === undefined ? undefined : (typeof body === 'string' ? body : JSON.stringify(body)) });
    const text = await res.text();
    let json = null;
    try { json = text ? JSON.parse(text) : null; } catch { json = null; }
    return { status: res.status, headers: res.headers, json, text };
  }

  cleanup() {
    try { rmSync(this.dir, { recursive: true, force: true }); } catch { /* best effort */ }
  }
}

export function haveChromium() {
  return existsSync(CHROMIUM);
}

export async function launchBrowser() {
  const { chromium } = requireWeb('playwright-core');
  return chromium.launch({ executablePath: CHROMIUM, headless: true, args: CHROMIUM_FLAGS });
}

export function ensureArtifacts() {
  mkdirSync(artifacts, { recursive: true });
  return artifacts;
}

// Collects page errors and console errors, so a test can assert there were none.
export function watchPage(page, sink) {
  page.on('pageerror', (e) => sink.push('pageerror: ' + e.message));
  page.on('console', (m) => { if (m.type() === 'error') sink.push('console: ' + m.text()); });
}

// Runs axe-core in the page; returns the serious and critical violations.
export async function axe(page) {
  const source = readFileSync(requireWeb.resolve('axe-core/axe.min.js'), 'utf8');
  await page.addScriptTag({ content: source });
  const result = await page.evaluate(async () => {
    // eslint-disable-next-line no-undef
    const r = await axe.run(document, { resultTypes: ['violations'] });
    return r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.map((n) => n.target.join(' ')).slice(0, 5) }));
  });
  return result.filter((v) => v.impact === 'serious' || v.impact === 'critical');
}
