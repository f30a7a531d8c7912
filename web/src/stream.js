// stream.js — one session's WebSocket, kept alive.
//
// The server numbers every logged input and output of a session (`seq`). A
// client that reconnects passes `?after=SEQ` and first receives what it
// missed, so this class only has to remember the last seq it applied, drop
// duplicates, and reconnect with a capped, jittered exponential backoff.
// Browsers cannot set an Authorization header on a WebSocket: the token goes
// in the Sec-WebSocket-Protocol header as `bearer.<token>` (or, if the server
// does not select that protocol, as the access_token query parameter).
//
// Events: 'frame' (detail: the parsed message: an event object, see isEvent,
// or a control frame {type: 'pong' | 'error'}), 'status' (detail: 'connecting'
// | 'online' | 'offline' | 'closed'; 'online' means connected AND caught up:
// every frame logged before the connection opened has been delivered), 'ended' (the session has ended), 'fatal'
// (detail: the ApiError that makes retrying pointless: the token or the
// session is gone).

import { wsBase } from './api.js';

export class SessionStream extends EventTarget {
  constructor({ sessionId, token, after = 0, base = wsBase(), check = null, auth = 'protocol',
                minDelay = 500, maxDelay = 15000, pingEvery = 25000, pongWithin = 10000 }) {
    super();
    this.sessionId = sessionId;
    this.token = token;
    this.lastSeq = after;
    this.base = base;
    this.check = check;          // async () => void; throws ApiError when retrying is pointless
    this.auth = auth;            // 'protocol' | 'query'
    this.minDelay = minDelay;
    this.maxDelay = maxDelay;
    this.pingEvery = pingEvery;
    this.pongWithin = pongWithin;
    this.status = 'closed';
    this.attempt = 0;
    this.ws = null;
    this.stopped = true;
    this.timers = { retry: 0, ping: 0, pong: 0 };
    this.nextId = 1;
    this.onOnline = () => { if (this.status === 'offline') this.reconnectNow(); };
    this.onOffline = () => { if (this.ws) this.ws.close(4000, 'browser offline'); };
  }

  start() {
    if (!this.stopped) return;
    this.stopped = false;
    window.addEventListener('online', this.onOnline);
    window.addEventListener('offline', this.onOffline);
    this.connect();
  }

  stop() {
    this.stopped = true;
    window.removeEventListener('online', this.onOnline);
    window.removeEventListener('offline', this.onOffline);
    this.clearTimers();
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = ws.onmessage = ws.onerror = ws.onopen = null;
      try { ws.close(1000, 'client done'); } catch { /* already closed */ }
    }
    this.setStatus('closed');
  }

  // Sends one client frame; returns its id, or null when not connected.
  send(frame) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return null;
    const id = frame.id ?? 'c' + this.nextId++;
    this.ws.send(JSON.stringify({ ...frame, id }));
    return id;
  }

  reconnectNow() {
    if (this.stopped) return;
    clearTimeout(this.timers.retry);
    this.attempt = 0;
    if (!this.ws) this.connect();
  }

  // ---- internals ----

  setStatus(s) {
    if (s === this.status) return;
    this.status = s;
    this.dispatchEvent(new CustomEvent('status', { detail: s }));
  }

  clearTimers() {
    clearTimeout(this.timers.retry);
    clearInterval(this.timers.ping);
    clearTimeout(this.timers.pong);
  }

  url() {
    const u = new URL(this.base + '/v1/sessions/' + encodeURIComponent(this.sessionId) + '/ws');
    u.searchParams.set('after', String(this.lastSeq));
    if (this.auth === 'query' && this.token) u.searchParams.set('access_token', this.token);
    return u.toString();
  }

  connect() {
    if (this.stopped) return;
    this.setStatus(this.attempt === 0 && this.status !== 'offline' ? 'connecting' : 'offline');
    // Offering d4gr.v1 as well lets the server select it instead of echoing
    // the token back in the handshake response.
    const protocols = this.auth === 'protocol' && this.token ? ['d4gr.v1', 'bearer.' + this.token] : ['d4gr.v1'];
    let ws;
    try {
      ws = new WebSocket(this.url(), protocols);
    } catch {
      this.scheduleRetry(false);
      return;
    }
    this.ws = ws;
    let opened = false;
    ws.onopen = () => {
      opened = true;
      this.attempt = 0;
      // Not 'online' yet: the frames missed since `after` are still coming.
      // The server answers a ping after everything it has queued for this
      // connection, so its pong means "caught up".
      this.syncId = 'sync' + this.nextId++;
      ws.send(JSON.stringify({ type: 'ping', id: this.syncId }));
      clearTimeout(this.timers.pong);
      this.timers.pong = setTimeout(() => { if (this.ws === ws) ws.close(4002, 'no sync pong'); }, this.pongWithin);
      this.startKeepalive();
    };
    ws.onmessage = (e) => {
      clearTimeout(this.timers.pong);
      let frame;
      try {
        frame = JSON.parse(e.data);
      } catch {
        return;
      }
      if (frame.type === 'pong' && frame.id === this.syncId) {
        this.syncId = null;
        this.setStatus('online');
        return;
      }
      if (isEvent(frame)) {
        if (frame.seq <= this.lastSeq) return;  // already applied (a resume overlaps)
        this.lastSeq = frame.seq;
      }
      this.dispatchEvent(new CustomEvent('frame', { detail: frame }));
    };
    ws.onerror = () => { /* onclose follows */ };
    ws.onclose = (e) => {
      if (this.ws !== ws) return;
      this.ws = null;
      clearInterval(this.timers.ping);
      clearTimeout(this.timers.pong);
      if (this.stopped) return;
      if (e.code === 1000 && opened) {
        // The server closes with 1000 only when the session has ended.
        this.stop();
        this.dispatchEvent(new CustomEvent('ended', { detail: { reason: e.reason } }));
        return;
      }
      this.setStatus('offline');
      this.dispatchEvent(new CustomEvent('closed', { detail: { code: e.code, reason: e.reason, opened } }));
      this.scheduleRetry(opened);
    };
  }

  startKeepalive() {
    clearInterval(this.timers.ping);
    this.timers.ping = setInterval(() => {
      if (!this.send({ type: 'ping' })) return;
      clearTimeout(this.timers.pong);
      // No frame at all within pongWithin: the connection is half-open (a phone
      // that changed network); close it and resume.
      this.timers.pong = setTimeout(() => { if (this.ws) this.ws.close(4001, 'no pong'); }, this.pongWithin);
    }, this.pingEvery);
  }

  async scheduleRetry(wasOpen) {
    this.attempt += 1;
    // Every few failed attempts, ask the REST side why: a revoked token or a
    // deleted session will never come back, and a server that does not select
    // the bearer subprotocol is retried with the query parameter.
    if (!wasOpen && this.check && (this.attempt === 2 || this.attempt % 5 === 0)) {
      try {
        const s = await this.check();
        if (s && s.status === 'ended') {
          this.stop();
          this.dispatchEvent(new CustomEvent('ended', { detail: { reason: 'session ended' } }));
          return;
        }
        if (this.auth === 'protocol') this.auth = 'query';
      } catch (err) {
        if (err && [401, 403, 404].includes(err.status)) {
          this.stop();
          this.dispatchEvent(new CustomEvent('fatal', { detail: err }));
          return;
        }
      }
    }
    if (this.stopped) return;
    const exp = Math.min(this.maxDelay, this.minDelay * 2 ** Math.min(this.attempt - 1, 10));
    const delay = exp * (0.5 + Math.random() * 0.5);
    clearTimeout(this.timers.retry);
    this.timers.retry = setTimeout(() => this.connect(), delay);
  }
}

// True for a logged event ({seq, time, kind, id?, data}: the same object as a
// history item); false for a control frame ({type: 'pong' | 'error', ...}).
export function isEvent(frame) {
  return frame !== null && typeof frame === 'object' && typeof frame.kind === 'string' && typeof frame.seq === 'number';
}
