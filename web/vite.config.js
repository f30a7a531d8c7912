// vite.config.js — builds the two pages into web/dist, the directory the
// server serves at `/`. The scenario files of domains/scenarios are copied
// into dist/scenarios (with an index.json) so the caregiver's simulator
// panel can offer them without a server route.
import { defineConfig } from 'vite';
import { readdirSync, readFileSync, statSync } from 'node:fs';
import { join, resolve } from 'node:path';

const root = import.meta.dirname;
const scenarioDir = resolve(root, '../domains/scenarios');

function scenarioFiles() {
  const out = [];
  let domains = [];
  try {
    domains = readdirSync(scenarioDir).filter((d) => statSync(join(scenarioDir, d)).isDirectory()).sort();
  } catch {
    return out;
  }
  for (const d of domains) {
    for (const f of readdirSync(join(scenarioDir, d)).filter((f) => f.endsWith('.json')).sort()) {
      out.push({ domain: d, file: `${d}/${f}`, path: join(scenarioDir, d, f) });
    }
  }
  return out;
}

function scenarios() {
  return {
    name: 'd4gr-scenarios',
    generateBundle() {
      const index = [];
      for (const s of scenarioFiles()) {
        const text = readFileSync(s.path, 'utf8');
        let doc;
        try {
          doc = JSON.parse(text);
        } catch (e) {
          this.error(`${s.path}: not JSON: ${e.message}`);
        }
        if (doc.format !== 'd4gr-scenario') continue;
        index.push({ domain: doc.domain ?? s.domain, case: doc.case, title: doc.title ?? s.file, category: doc.category, steps: (doc.steps || []).length, file: s.file });
        this.emitFile({ type: 'asset', fileName: `scenarios/${s.file}`, source: text });
      }
      index.sort((a, b) => (a.domain < b.domain ? -1 : a.domain > b.domain ? 1 : (a.case ?? 0) - (b.case ?? 0)));
      this.emitFile({ type: 'asset', fileName: 'scenarios/index.json', source: JSON.stringify(index, null, 1) + '\n' });
    },
  };
}

export default defineConfig({
  root,
  base: './',
  publicDir: false,
  plugins: [scenarios()],
  // `npx vite` for development: the API (and its WebSocket) is proxied to a
  // running server, so the pages stay same-origin as in production.
  server: {
    proxy: {
      '/v1': { target: process.env.D4GR_API || 'http://127.0.0.1:8080', ws: true },
      '/readyz': { target: process.env.D4GR_API || 'http://127.0.0.1:8080' },
    },
  },
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    target: 'es2020',
    sourcemap: false,
    chunkSizeWarningLimit: 300,
    rollupOptions: {
      input: {
        index: resolve(root, 'index.html'),
        caregiver: resolve(root, 'caregiver.html'),
      },
    },
  },
});
