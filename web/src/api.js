// api.js — the REST side of the d4gr wire contract (docs/openapi.yaml).
//
// Every call carries the bearer token. A refusal arrives as RFC 9457
// application/problem+json ({type, title, status, code, detail, field?}) and is
// thrown as an ApiError, so pages can show the server's own plain sentence.

export class ApiError extends Error {
  constructor(status, problem) {
    super(problem?.detail || problem?.title || `HTTP ${status}`);
    this.status = status;
    this.code = problem?.code || (status === 0 ? 'network' : 'http_' + status);
    this.field = problem?.field;
    this.problem = problem;
  }
}

// Where the API lives. The pages are normally served by the server itself,
// so the API is same-origin; `?api=http://host:port` overrides it (development).
export function apiBase() {
  const q = new URLSearchParams(location.search).get('api');
  return (q || location.origin).replace(/\/+$/, '');
}

export function wsBase() {
  return apiBase().replace(/^http/, 'ws');
}

export class Api {
  constructor(token, base = apiBase()) {
    this.token = token;
    this.base = base;
  }

  async request(method, path, body, { signal } = {}) {
    const headers = { Accept: 'application/json, application/problem+json' };
    if (this.token) headers.Authorization = 'Bearer ' + this.token;
    if (body !== undefined) headers['Content-Type'] = 'application/json';
    let res;
    try {
      res = await fetch(this.base + path, {
        method,
        headers,
        body: body === undefined ? undefined : JSON.stringify(body),
        signal,
        cache: 'no-store',
      });
    } catch (e) {
      if (e.name === 'AbortError') throw e;
      throw new ApiError(0, { title: 'No connection', detail: 'The server cannot be reached.' });
    }
    const text = await res.text();
    let json = null;
    if (text) {
      try {
        json = JSON.parse(text);
      } catch {
        json = null;
      }
    }
    if (!res.ok) throw new ApiError(res.status, json);
    return json;
  }

  get(path, opts) { return this.request('GET', path, undefined, opts); }
  post(path, body, opts) { return this.request('POST', path, body, opts); }
  del(path, opts) { return this.request('DELETE', path, undefined, opts); }

  domains() { return this.get('/v1/domains'); }
  domain(name) { return this.get('/v1/domains/' + encodeURIComponent(name)); }
  sessions(params = {}) {
    const q = new URLSearchParams(Object.entries(params).filter(([, v]) => v !== undefined && v !== ''));
    const s = q.toString();
    return this.get('/v1/sessions' + (s ? '?' + s : ''));
  }
  session(id) { return this.get('/v1/sessions/' + encodeURIComponent(id)); }
  createSession(body) { return this.post('/v1/sessions', body); }
  endSession(id) { return this.del('/v1/sessions/' + encodeURIComponent(id)); }
  event(id, readings, time) {
    const body = { readings };
    if (time !== undefined) body.time = time;
    return this.post('/v1/sessions/' + encodeURIComponent(id) + '/events', body);
  }
  speech(id, text) { return this.post('/v1/sessions/' + encodeURIComponent(id) + '/speech', { text }); }
  belief(id) { return this.get('/v1/sessions/' + encodeURIComponent(id) + '/belief'); }
  history(id, after = 0, limit = 200) {
    return this.get(`/v1/sessions/${encodeURIComponent(id)}/history?after=${after}&limit=${limit}`);
  }

  // Every history item after `after`, following next_after while has_more.
  async allHistory(id, after = 0, { maxPages = 50 } = {}) {
    const out = [];
    for (let page = 0; page < maxPages; page++) {
      const h = await this.history(id, after);
      const events = h?.events || [];
      out.push(...events);
      if (!h?.has_more || events.length === 0) break;
      after = h.next_after ?? events[events.length - 1].seq;
    }
    return out;
  }
}

// The session list answer may be a bare array or {sessions:[...]}.
export function sessionList(reply) {
  if (Array.isArray(reply)) return reply;
  if (reply && Array.isArray(reply.sessions)) return reply.sessions;
  if (reply && Array.isArray(reply.items)) return reply.items;
  return [];
}

export function sessionId(s) {
  return s?.id ?? s?.session_id;
}

export function isOpen(s) {
  return (s?.status ?? 'open') === 'open' && !s?.ended_at;
}

// Token storage: one key per page, in localStorage so a phone stays signed
// in; a `#token=...` link signs in and is removed from the address bar.
export function takeTokenFromLink() {
  const m = /(?:^|[#&])token=([^&]+)/.exec(location.hash);
  if (!m) return null;
  const token = decodeURIComponent(m[1]);
  const rest = location.hash.replace(/(?:^|[#&])token=[^&]+/, '').replace(/^#?&?/, '');
  history.replaceState(null, '', location.pathname + location.search + (rest ? '#' + rest : ''));
  return token;
}

export function loadToken(key) {
  try {
    return localStorage.getItem(key);
  } catch {
    return null;
  }
}

export function saveToken(key, token) {
  try {
    if (token) localStorage.setItem(key, token);
    else localStorage.removeItem(key);
  } catch {
    /* private mode: the token lives for this page only */
  }
}
