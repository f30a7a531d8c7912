// simulator.js — plays a scenario's true steps into a session, for demos and
// tests without hardware. The noise model is the engine's (engine/src/
// simulator.cpp): executing a step sets each effect on the real state, and
// each effect's sensor reports the new value with its reliability r, or
// misses the update and reports nothing. One uniform draw per effect, from a
// seeded generator, so a run is repeatable from its seed.
//
// Scenarios come from the web build (dist/scenarios/index.json, copied from
// domains/scenarios by vite.config.js), so no server route is needed for them.

// mulberry32: small, fast, seedable; good enough for demo noise.
export function rng(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

export class World {
  // `domain` is indexDomain(doc) (tasktree.js).
  constructor(domain, reliability, seed) {
    this.domain = domain;
    this.reliability = reliability;
    this.random = rng(seed);
    this.state = new Map();
    for (const [id, s] of domain.sensors) this.state.set(id, s.truth);
  }

  sensorReliability(id) {
    const s = this.domain.sensors.get(id);
    if (!s || !s.sensed) return 0;
    return typeof s.reliability === 'number' ? s.reliability : this.reliability;
  }

  // Executes the step on the real state; returns the readings the sensors report.
  execute(stepName) {
    const step = this.domain.steps.get(stepName);
    if (!step) throw new Error(`the domain has no step "${stepName}"`);
    const readings = {};
    for (const [id, value] of Object.entries(step.effect || {})) {
      this.state.set(id, value);
      const u = this.random();
      const s = this.domain.sensors.get(id);
      if (!s || !s.sensed) continue;
      if (u < this.sensorReliability(id)) readings[id] = value;
    }
    return readings;
  }
}

export async function loadScenarioIndex(base = './scenarios/') {
  try {
    const res = await fetch(base + 'index.json', { cache: 'no-store' });
    if (!res.ok) return [];
    const list = await res.json();
    return Array.isArray(list) ? list : [];
  } catch {
    return [];
  }
}

export async function loadScenario(entry, base = './scenarios/') {
  const res = await fetch(base + entry.file, { cache: 'no-store' });
  if (!res.ok) throw new Error(`scenario ${entry.file}: HTTP ${res.status}`);
  return res.json();
}

const sleep = (ms, signal) => new Promise((resolve, reject) => {
  const t = setTimeout(resolve, ms);
  signal?.addEventListener('abort', () => { clearTimeout(t); reject(new DOMException('stopped', 'AbortError')); }, { once: true });
});

// Plays `scenario` into session `sessionId` through `api` (api.js). With
// `answer`, a question is answered as the simulated person would: "yes" when
// it names the true step, otherwise "no". Calls log(text) for each action.
export async function play({ api, sessionId, domain, scenario, reliability, seed, delayMs = 800, answer = true, log = () => {}, signal }) {
  const world = new World(domain, reliability, seed);
  const steps = scenario.steps || [];
  for (let i = 0; i < steps.length; i++) {
    if (signal?.aborted) throw new DOMException('stopped', 'AbortError');
    const truth = steps[i].step;
    const readings = world.execute(truth);
    const seen = Object.keys(readings).length;
    log(`Step ${i + 1}/${steps.length}: ${domain.steps.get(truth)?.text || truth}` +
        (steps[i].wrong ? ' (a wrong step)' : '') +
        (seen ? ` — sensors: ${Object.entries(readings).map(([k, v]) => `${k}=${v}`).join(', ')}` : ' — no sensor saw it, nothing is sent'));
    if (!seen) {
      // Every sensor missed the update: to the server, nothing happened.
      if (i + 1 < steps.length) await sleep(delayMs, signal);
      continue;
    }
    let reply;
    try {
      reply = await api.event(sessionId, readings);
    } catch (e) {
      log(`  the server refused the event: ${e.message}`);
      if ([0, 401, 403, 404, 409].includes(e.status)) throw e;  // unreachable, refused for good, or ended
      continue;
    }
    const decision = reply?.decision ?? reply;
    const q = decision?.question;
    if (answer && decision?.kind === 'ask' && q) {
      await sleep(Math.min(delayMs, 600), signal);
      const said = q.step === truth ? 'yes' : 'no';
      log(`  asked “${q.text}” — the person says “${said}”`);
      try {
        await api.speech(sessionId, said);
      } catch (e) {
        log(`  the server refused the answer: ${e.message}`);
      }
    }
    if (i + 1 < steps.length) await sleep(delayMs, signal);
  }
  log('Scenario finished.');
}
