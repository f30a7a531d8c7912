// The Dockerfile, checked without a Docker engine:
//  1. statically, parsed by dockerfile-ast (the parser of the VS Code Docker
//     language server): the requirements (multi-stage, Debian, non-root,
//     database on a volume, HEALTHCHECK on /readyz, STOPSIGNAL SIGTERM, serves
//     the web assets) and the usual lint rules (hadolint's DL3006/3007 pinned
//     tags, DL3008-like --no-install-recommends, DL3009 apt lists removed,
//     DL3025 exec-form ENTRYPOINT/CMD, DL4006 pipefail, DL3002 last USER not
//     root, DL3020 COPY not ADD, COPY --from names an earlier stage, every
//     COPY source exists and is not .dockerignored);
//  2. against the project: every D4GR_* variable is a real server flag; the
//     runtime stage installs the Debian package of every shared library the
//     built d4gr-server links (ldd + dpkg -S) that the base image lacks;
//  3. by running the runtime stage's command on this machine the way the
//     container would (the entrypoint script, the image's ENV, an
//     unprivileged uid, an empty "volume"): /readyz and the HEALTHCHECK command
//     pass, the pages are served, and SIGTERM stops it cleanly.
// If hadolint is on PATH it is run as well.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, existsSync, statSync, mkdtempSync, mkdirSync, cpSync, readdirSync, chownSync, chmodSync, rmSync } from 'node:fs';
import { execFileSync, spawn, spawnSync } from 'node:child_process';
import { join } from 'node:path';
import { tmpdir } from 'node:os';
import { requireWeb, repo, findServer, until } from '../web/harness.mjs';

const { DockerfileParser } = requireWeb('dockerfile-ast');
const text = readFileSync(join(repo, 'Dockerfile'), 'utf8');
const df = DockerfileParser.parse(text);
const ins = df.getInstructions();
const froms = df.getFROMs();

// Instructions grouped by stage.
const stages = [];
for (const i of ins) {
  if (i.getKeyword() === 'FROM') stages.push({ from: i, name: i.getBuildStage(), ins: [] });
  else if (stages.length) stages[stages.length - 1].ins.push(i);
}
const final = stages[stages.length - 1];
const of = (stage, kw) => stage.ins.filter((i) => i.getKeyword() === kw);
const args = (i) => i.getArguments().map((a) => a.getValue());
const envOf = (stage) => {
  const env = {};
  for (const e of of(stage, 'ENV')) for (const p of e.getProperties()) env[p.getName()] = p.getValue();
  return env;
};
const env = envOf(final);

test('multi-stage, every stage on Debian bookworm with a pinned tag', () => {
  assert.ok(stages.length >= 2, 'at least two stages');
  for (const f of froms) {
    const tag = f.getImageTag();
    assert.ok(tag && tag !== 'latest', `${f.getImageName()} has a pinned tag`);
    assert.match(tag, /bookworm/, `${f.getImageName()}:${tag} is Debian bookworm based`);
    assert.ok(f.getBuildStage(), `stage ${f.getImageName()} is named (AS ...)`);
  }
  assert.equal(new Set(stages.map((s) => s.name)).size, stages.length, 'stage names are distinct');
  assert.equal(final.from.getImageName(), 'debian');
  assert.match(final.from.getImageTag(), /slim/, 'the runtime is slim');
});

test('the build stage uses the project\'s tools/install-deps.sh and builds d4gr-server', () => {
  const build = stages.find((s) => of(s, 'RUN').some((r) => /install-deps\.sh/.test(r.getArgumentsContent())));
  assert.ok(build, 'a stage runs tools/install-deps.sh');
  assert.ok(of(build, 'COPY').some((c) => args(c)[0] === 'tools/install-deps.sh'));
  const runs = of(build, 'RUN').map((r) => r.getArgumentsContent()).join('\n');
  assert.match(runs, /cmake --preset release/);
  assert.match(runs, /--target d4gr-server/);
  const cm = readFileSync(join(repo, 'server/CMakeLists.txt'), 'utf8');
  assert.match(cm, /add_executable\(d4gr-server /, 'the target exists');
  // Every directory the top-level CMakeLists adds is in the build context of that stage.
  const top = readFileSync(join(repo, 'CMakeLists.txt'), 'utf8');
  const copied = of(build, 'COPY').flatMap((c) => args(c).slice(0, -1)).map((s) => s.replace(/\/$/, ''));
  for (const m of top.matchAll(/add_subdirectory\((\w+)\)/g)) assert.ok(copied.includes(m[1]), `COPY ${m[1]}/ for add_subdirectory(${m[1]})`);
});

test('runtime: non-root user, database on a volume, health check on /readyz, SIGTERM', () => {
  const users = of(final, 'USER');
  assert.ok(users.length >= 1, 'USER is set in the runtime stage');
  const user = args(users[users.length - 1])[0];
  assert.ok(!/^(root|0)(:|$)/.test(user), `the last USER (${user}) is not root`);
  // After USER nothing runs as root again.
  const lastUser = final.ins.lastIndexOf(users[users.length - 1]);
  assert.ok(!final.ins.slice(lastUser).some((i) => i.getKeyword() === 'RUN'), 'no RUN after USER');

  const volumes = of(final, 'VOLUME').flatMap((v) => {
    const c = v.getArgumentsContent().trim();
    return c.startsWith('[') ? JSON.parse(c) : c.split(/\s+/);
  });
  assert.ok(env.D4GR_DB, 'D4GR_DB is set');
  assert.ok(volumes.some((v) => env.D4GR_DB.startsWith(v.replace(/\/$/, '') + '/')), `the database ${env.D4GR_DB} is on a VOLUME (${volumes})`);

  const hc = of(final, 'HEALTHCHECK');
  assert.equal(hc.length, 1, 'one HEALTHCHECK');
  assert.match(hc[0].getArgumentsContent(), /^CMD .*\/readyz/);
  const flags = Object.fromEntries(hc[0].getFlags().map((f) => [f.getName(), f.getValue()]));
  for (const f of ['interval', 'timeout', 'start-period', 'retries']) assert.ok(flags[f], `HEALTHCHECK --${f}`);

  const stop = of(final, 'STOPSIGNAL');
  assert.equal(stop.length, 1);
  assert.equal(args(stop[0])[0], 'SIGTERM');

  assert.equal(env.D4GR_BIND, '0.0.0.0', 'listens beyond the container\'s loopback');
  const expose = of(final, 'EXPOSE').flatMap(args);
  assert.ok(expose.includes(env.D4GR_PORT), `EXPOSE ${env.D4GR_PORT}`);
});

test('runtime serves the built web assets', () => {
  const web = stages.find((s) => of(s, 'RUN').some((r) => /vite/.test(r.getArgumentsContent())));
  assert.ok(web, 'a stage builds the web client');
  const copy = of(final, 'COPY').find((c) => c.getFromFlag()?.getValue() === web.name);
  assert.ok(copy, `the runtime copies from ${web.name}`);
  const a = args(copy);
  assert.match(a[0], /web\/dist\/?$/);
  assert.equal(a[a.length - 1].replace(/\/$/, ''), env.D4GR_WEB.replace(/\/$/, ''), 'D4GR_WEB is where web/dist went');
});

test('lint: exec form, pinned, apt hygiene, pipefail, COPY --from and sources', () => {
  for (const kw of ['ENTRYPOINT', 'CMD']) {
    const i = of(final, kw);
    assert.equal(i.length, 1, `one ${kw}`);
    assert.ok(i[0].getArgumentsContent().trim().startsWith('['), `${kw} in exec form`);
  }
  assert.ok(!ins.some((i) => i.getKeyword() === 'ADD'), 'COPY, not ADD');
  assert.ok(!ins.some((i) => i.getKeyword() === 'MAINTAINER'));
  const names = [];
  stages.forEach((s) => {
    for (const c of of(s, 'COPY')) {
      const from = c.getFromFlag()?.getValue();
      if (from) assert.ok(names.includes(from), `COPY --from=${from} names an earlier stage`);
    }
    names.push(s.name);
    const hasPipefail = of(s, 'SHELL').some((sh) => /pipefail/.test(sh.getArgumentsContent()));
    for (const r of of(s, 'RUN')) {
      const c = r.getArgumentsContent();
      assert.ok(!/\bsudo\b/.test(c), 'no sudo');
      assert.ok(!/apt-get (dist-)?upgrade/.test(c), 'no apt-get upgrade');
      assert.ok(!/\bcd /.test(c), 'WORKDIR, not cd');
      if (/apt-get install/.test(c)) {
        assert.match(c, /--no-install-recommends/);
        assert.match(c, /-y\b/);
        assert.match(c, /rm -rf \/var\/lib\/apt\/lists/);
      }
      if (/install-deps\.sh/.test(c)) assert.match(c, /rm -rf \/var\/lib\/apt\/lists/);
      if (/\|/.test(c.replace(/\|\|/g, ''))) assert.ok(hasPipefail, `a RUN with a pipe has SHELL pipefail: ${c.slice(0, 60)}`);
    }
    for (const w of of(s, 'WORKDIR')) assert.ok(args(w)[0].startsWith('/'), 'WORKDIR is absolute');
  });
  // Every COPY source from the build context exists and is not excluded.
  const ignore = readFileSync(join(repo, '.dockerignore'), 'utf8').split('\n').map((l) => l.trim()).filter((l) => l && !l.startsWith('#'));
  for (const must of ['.git', 'build/', '**/node_modules/', 'web/dist/', 'data/']) assert.ok(ignore.includes(must), `.dockerignore has ${must}`);
  for (const c of ins.filter((i) => i.getKeyword() === 'COPY' && !i.getFromFlag())) {
    for (const src of args(c).slice(0, -1)) {
      if (src.startsWith('--')) continue;
      const p = join(repo, src);
      assert.ok(existsSync(p), `COPY source ${src} exists`);
      const rel = src.replace(/\/$/, '');
      assert.ok(!ignore.some((g) => g.replace(/\/$/, '') === rel || rel.startsWith(g.replace(/\/$/, '') + '/')), `${src} is not .dockerignored`);
    }
  }
  const ep = join(repo, 'deploy/docker-entrypoint.sh');
  assert.ok(statSync(ep).mode & 0o111, 'the entrypoint is executable');
  assert.match(readFileSync(ep, 'utf8'), /^exec "\$server" "\$@"$/m, 'the entrypoint execs the server (signals reach it)');
});

test('every D4GR_* variable in the image is a server flag', () => {
  const src = readFileSync(join(repo, 'server/src/config.cpp'), 'utf8');
  const flags = [...src.matchAll(/(?:str|num|dbl|boo)\("([a-z-]+)"/g)].map((m) => 'D4GR_' + m[1].toUpperCase().replace(/-/g, '_'));
  assert.ok(flags.includes('D4GR_DB') && flags.includes('D4GR_WEB'), 'read the flag table');
  const extra = ['D4GR_SERVER_BIN', 'D4GR_BUILTIN_DOMAINS'];  // the entrypoint's own
  for (const k of Object.keys(env).filter((k) => k.startsWith('D4GR_'))) assert.ok(flags.includes(k) || extra.includes(k), `${k} is a flag of d4gr-server`);
});

const serverBin = (() => { try { return findServer(); } catch { return null; } })();

test('the runtime stage installs every shared library d4gr-server needs', { skip: serverBin ? false : 'no built d4gr-server' }, () => {
  const base = new Set(['libc6', 'libgcc-s1', 'libstdc++6', 'zlib1g', 'libzstd1', 'liblzma5', 'libbz2-1.0', 'libcrypt1', 'libselinux1', 'libpcre2-8-0']);
  const ldd = execFileSync('ldd', [serverBin], { encoding: 'utf8' });
  const libs = [...ldd.matchAll(/=>\s+(\/\S+)/g)].map((m) => m[1]);
  assert.ok(libs.length >= 3, ldd);
  const installed = of(final, 'RUN').map((r) => r.getArgumentsContent()).join(' ');
  // What apt installs for the listed packages: their Depends, transitively (libpq5 brings libssl3 ...).
  const closure = new Set();
  const stack = installed.split(/\s+/).filter((w) => /^[a-z0-9][a-z0-9.+-]+$/.test(w));
  while (stack.length) {
    const p = stack.pop();
    if (closure.has(p)) continue;
    const r = spawnSync('dpkg-query', ['-W', '-f=${Depends}', p], { encoding: 'utf8' });
    if (r.status !== 0) continue;  // not a package ("apt-get", "update", ...)
    closure.add(p);
    for (const alt of r.stdout.split(',')) {
      const name = alt.split('|')[0].trim().split(/[\s(:]/)[0];
      if (name) stack.push(name);
    }
  }
  for (const lib of libs) {
    // Debian 12 merges /lib into /usr/lib; dpkg knows a file under one of the two names.
    const names = [lib, lib.startsWith('/usr/') ? lib.slice(4) : '/usr' + lib];
    const r = names.map((n) => spawnSync('dpkg', ['-S', n], { encoding: 'utf8' })).find((x) => x.status === 0);
    assert.ok(r, `dpkg knows ${lib}`);
    const pkg = r.stdout.split(':')[0].trim();
    if (base.has(pkg)) continue;
    assert.ok(closure.has(pkg), `the runtime installs ${pkg} (for ${lib}), directly or as a dependency of a listed package`);
  }
});

test('the runtime command works as the image would run it', { skip: serverBin ? false : 'no built d4gr-server' }, async () => {
  assert.ok(existsSync(join(repo, 'web/dist/index.html')), 'web/dist is built (web/build.sh)');
  // The image's file layout, under a temp root.
  const root = mkdtempSync(join(tmpdir(), 'd4gr-image-'));
  chmodSync(root, 0o755);
  const map = (p) => join(root, p);
  mkdirSync(map('usr/share/d4gr/domains'), { recursive: true });
  for (const f of readdirSync(join(repo, 'domains')).filter((f) => f.endsWith('.json'))) cpSync(join(repo, 'domains', f), map('usr/share/d4gr/domains/' + f));
  cpSync(join(repo, 'web/dist'), map('usr/share/d4gr/web'), { recursive: true });
  mkdirSync(map('var/lib/d4gr'), { recursive: true });  // the empty volume
  const uid = 10001;
  const asRoot = process.getuid?.() === 0;
  if (asRoot) {
    chownSync(map('var/lib/d4gr'), uid, uid);
    // The binary must be readable by the unprivileged user.
    cpSync(serverBin, map('usr/local/bin/d4gr-server'));
  }
  const port = 20000 + Math.floor(Math.random() * 20000);
  const childEnv = {
    PATH: process.env.PATH,
    ...Object.fromEntries(Object.entries(env).map(([k, v]) => [k, v.startsWith('/') ? map(v.slice(1)) : v])),
    D4GR_BIND: '127.0.0.1',  // 0.0.0.0 inside a container; loopback here
    D4GR_PORT: String(port),
    D4GR_SERVER_BIN: asRoot ? map('usr/local/bin/d4gr-server') : serverBin,
    D4GR_BUILTIN_DOMAINS: map('usr/share/d4gr/domains'),
    D4GR_THREADS: '1', D4GR_WORKERS: '1',
  };
  const cmd = of(final, 'CMD').map((c) => JSON.parse(c.getArgumentsContent()))[0];
  const entry = join(repo, 'deploy/docker-entrypoint.sh');
  const argv = asRoot ? ['setpriv', `--reuid=${uid}`, `--regid=${uid}`, '--clear-groups', entry, ...cmd] : [entry, ...cmd];
  const proc = spawn(argv[0], argv.slice(1), { env: childEnv, cwd: map('var/lib/d4gr'), stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  proc.stdout.on('data', (d) => { out += d; });
  proc.stderr.on('data', (d) => { out += d; });
  const exited = new Promise((r) => proc.on('exit', (code, signal) => r({ code, signal })));
  try {
    await until('/readyz', async () => {
      if (proc.exitCode !== null) throw new Error('exited: ' + out.slice(-1500));
      return (await fetch(`http://127.0.0.1:${port}/readyz`)).status === 200;
    }, { timeout: 20000 });
    // The HEALTHCHECK command itself, with the image's environment.
    const hc = of(final, 'HEALTHCHECK')[0].getArgumentsContent().replace(/^CMD\s+/, '');
    const h = spawnSync('/bin/sh', ['-c', hc], { env: childEnv, encoding: 'utf8' });
    assert.equal(h.status, 0, 'HEALTHCHECK passes: ' + h.stderr);
    assert.match(await (await fetch(`http://127.0.0.1:${port}/`)).text(), /<html/);
    assert.equal((await fetch(`http://127.0.0.1:${port}/caregiver.html`)).status, 200);
    assert.match(out, /admin token \(shown once\): d4gr_/, 'the first start prints an admin token');
    assert.ok(existsSync(map('var/lib/d4gr/domains/kitchen.json')), 'the entrypoint seeded the domains on the volume');
    assert.ok(existsSync(map(env.D4GR_DB.slice(1))), 'the database is on the volume');
    if (asRoot) assert.equal(statSync(map(env.D4GR_DB.slice(1))).uid, uid, 'written by the unprivileged user');
    proc.kill('SIGTERM');
    const r = await Promise.race([exited, new Promise((res) => setTimeout(() => res(null), 15000))]);
    assert.ok(r, 'SIGTERM stops the server within its shutdown timeout');
    assert.equal(r.code, 0, 'a clean exit on SIGTERM: ' + out.slice(-800));
  } finally {
    if (proc.exitCode === null) proc.kill('SIGKILL');
    rmSync(root, { recursive: true, force: true });
  }
});

test('hadolint, when installed', { skip: spawnSync('sh', ['-c', 'command -v hadolint']).status === 0 ? false : 'hadolint is not installed' }, () => {
  const r = spawnSync('hadolint', [join(repo, 'Dockerfile')], { encoding: 'utf8' });
  assert.equal(r.status, 0, r.stdout + r.stderr);
});

