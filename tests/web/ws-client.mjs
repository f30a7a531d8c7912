// ws-client.mjs — a minimal RFC 6455 client over node:net, for tests on
// Node 20 (which has no WebSocket client): one connection, text frames,
// ping/pong and close. Enough to read a d4gr session's stream and to see the
// handshake's status and headers exactly as the server sent them.
import net from 'node:net';
import { randomBytes, createHash } from 'node:crypto';

const GUID = '258EAFA5-E914-47DA-95CA-C5AB0DC85B11';

export function connectWs({ host = '127.0.0.1', port, path, protocols = [], headers = {}, timeout = 10000 }) {
  return new Promise((resolve, reject) => {
    const key = randomBytes(16).toString('base64');
    const sock = net.connect({ host, port });
    const lines = [
      `GET ${path} HTTP/1.1`, `Host: ${host}:${port}`, 'Upgrade: websocket', 'Connection: Upgrade',
      `Sec-WebSocket-Key: ${key}`, 'Sec-WebSocket-Version: 13',
    ];
    if (protocols.length) lines.push('Sec-WebSocket-Protocol: ' + protocols.join(', '));
    for (const [k, v] of Object.entries(headers)) lines.push(`${k}: ${v}`);
    let buf = Buffer.alloc(0);
    let upgraded = false;
    const timer = setTimeout(() => { sock.destroy(); reject(new Error('WebSocket handshake timed out')); }, timeout);
    const ws = new WsConnection(sock);
    sock.on('error', (e) => { clearTimeout(timer); if (!upgraded) reject(e); else ws.onError(e); });
    sock.on('data', (d) => {
      if (upgraded) return ws.feed(d);
      buf = Buffer.concat([buf, d]);
      const end = buf.indexOf('\r\n\r\n');
      if (end < 0) return;
      clearTimeout(timer);
      const head = buf.subarray(0, end).toString('latin1').split('\r\n');
      const status = Number(head[0].split(' ')[1]);
      const hdrs = {};
      for (const l of head.slice(1)) {
        const i = l.indexOf(':');
        hdrs[l.slice(0, i).trim().toLowerCase()] = l.slice(i + 1).trim();
      }
      const rest = buf.subarray(end + 4);
      if (status !== 101) {
        // Read the refusal's body (Content-Length) and hand it back.
        const len = Number(hdrs['content-length'] || 0);
        const finish = (body) => { sock.destroy(); resolve({ status, headers: hdrs, body: body.toString('utf8'), ws: null }); };
        let body = rest;
        if (body.length >= len) return finish(body.subarray(0, len));
        sock.removeAllListeners('data');
        sock.on('data', (more) => { body = Buffer.concat([body, more]); if (body.length >= len) finish(body.subarray(0, len)); });
        sock.on('end', () => finish(body));
        return;
      }
      const accept = createHash('sha1').update(key + GUID).digest('base64');
      if (hdrs['sec-websocket-accept'] !== accept) { sock.destroy(); return reject(new Error('bad Sec-WebSocket-Accept')); }
      upgraded = true;
      resolve({ status, headers: hdrs, body: '', ws });
      if (rest.length) ws.feed(rest);
    });
    sock.write(lines.join('\r\n') + '\r\n\r\n');
  });
}

class WsConnection {
  constructor(sock) {
    this.sock = sock;
    this.buf = Buffer.alloc(0);
    this.messages = [];
    this.waiters = [];
    this.closed = null;  // {code, reason}
    this.closeWaiters = [];
    sock.on('close', () => this.markClosed(this.closed?.code ?? 1006, this.closed?.reason ?? ''));
  }

  onError() { /* close follows */ }

  markClosed(code, reason) {
    if (!this.closed) this.closed = { code, reason };
    for (const w of this.closeWaiters.splice(0)) w(this.closed);
    for (const w of this.waiters.splice(0)) w.reject(new Error(`closed ${code} ${reason}`));
  }

  feed(d) {
    this.buf = Buffer.concat([this.buf, d]);
    for (;;) {
      if (this.buf.length < 2) return;
      const b0 = this.buf[0];
      const b1 = this.buf[1];
      let len = b1 & 0x7f;
      let off = 2;
      if (len === 126) { if (this.buf.length < 4) return; len = this.buf.readUInt16BE(2); off = 4; }
      else if (len === 127) { if (this.buf.length < 10) return; len = Number(this.buf.readBigUInt64BE(2)); off = 10; }
      if (b1 & 0x80) off += 4;  // servers do not mask, but be lenient
      if (this.buf.length < off + len) return;
      const payload = this.buf.subarray(off, off + len);
      this.buf = this.buf.subarray(off + len);
      const opcode = b0 & 0x0f;
      if (opcode === 1) this.push(payload.toString('utf8'));
      else if (opcode === 8) {
        const code = payload.length >= 2 ? payload.readUInt16BE(0) : 1005;
        const reason = payload.subarray(2).toString('utf8');
        if (!this.closed) this.send(payload, 8);
        this.closed = { code, reason };
        this.sock.end();
        this.markClosed(code, reason);
      } else if (opcode === 9) this.send(payload, 10);
    }
  }

  push(text) {
    let msg;
    try { msg = JSON.parse(text); } catch { msg = { unparsed: text }; }
    this.messages.push(msg);
    const w = this.waiters.shift();
    if (w) w.resolve(msg);
  }

  send(data, opcode = 1) {
    if (this.sock.destroyed) return;
    const payload = Buffer.isBuffer(data) ? data : Buffer.from(typeof data === 'string' ? data : JSON.stringify(data));
    const mask = randomBytes(4);
    let head;
    if (payload.length < 126) head = Buffer.from([0x80 | opcode, 0x80 | payload.length]);
    else if (payload.length < 65536) { head = Buffer.alloc(4); head[0] = 0x80 | opcode; head[1] = 0x80 | 126; head.writeUInt16BE(payload.length, 2); }
    else { head = Buffer.alloc(10); head[0] = 0x80 | opcode; head[1] = 0x80 | 127; head.writeBigUInt64BE(BigInt(payload.length), 2); }
    const masked = Buffer.alloc(payload.length);
    for (let i = 0; i < payload.length; i++) masked[i] = payload[i] ^ mask[i & 3];
    this.sock.write(Buffer.concat([head, mask, masked]));
  }

  // The next message not yet taken (in order), within `timeout` ms.
  next(timeout = 10000) {
    if (this.taken === undefined) this.taken = 0;
    if (this.taken < this.messages.length) return Promise.resolve(this.messages[this.taken++]);
    if (this.closed) return Promise.reject(new Error(`closed ${this.closed.code} ${this.closed.reason}`));
    return new Promise((resolve, reject) => {
      const t = setTimeout(() => reject(new Error('no WebSocket message within ' + timeout + ' ms')), timeout);
      this.waiters.push({
        resolve: (m) => { clearTimeout(t); this.taken++; resolve(m); },
        reject: (e) => { clearTimeout(t); reject(e); },
      });
    });
  }

  // Messages until `pred` matches one (returned), skipping others.
  async until(pred, timeout = 10000) {
    const end = Date.now() + timeout;
    for (;;) {
      const m = await this.next(Math.max(1, end - Date.now()));
      if (pred(m)) return m;
    }
  }

  waitClose(timeout = 10000) {
    if (this.closed && this.sock.destroyed) return Promise.resolve(this.closed);
    return new Promise((resolve, reject) => {
      const t = setTimeout(() => reject(new Error('no close within ' + timeout + ' ms')), timeout);
      this.closeWaiters.push((c) => { clearTimeout(t); resolve(c); });
    });
  }

  close(code = 1000, reason = '') {
    const p = Buffer.alloc(2 + Buffer.byteLength(reason));
    p.writeUInt16BE(code, 0);
    p.write(reason, 2);
    this.send(p, 8);
    this.closed = this.closed || { code, reason };
    setTimeout(() => this.sock.destroy(), 200).unref();
  }
}
