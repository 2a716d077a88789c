// One seat's websocket to a match (docs/protocol.md, section 3), with reconnection.
//
// Emits "status" events ({state, detail, attempt, retryInS}) and "message"
// events (each server message). A dropped connection is retried with
// exponential backoff and the same seat token, which resumes the seat within
// the server's grace period; input seqs continue above `snapshot.last_seq`.
// The Python clients share agents/session_client.py; this is its browser twin. The
// close codes after which retrying cannot help (and what to tell the player) and
// the message names come from protocol.js, generated from arena_core/protocol.py.

import { CLIENT_MSG, CLOSE, FINAL_CLOSES, RECONNECT_BACKOFF, SERVER_MSG } from "./protocol.js";

// The n-th delay (from 0): RECONNECT_BACKOFF's first_s, times factor up to max_s, drawn in
// [(1 - jitter) d, d] so that browsers dropped together (a server restart) spread out.
export function reconnectDelayS(n, random = Math.random) {
  const { first_s: first, factor, max_s: max, jitter } = RECONNECT_BACKOFF;
  const d = Math.min(first * factor ** n, max);
  return d * (1 - jitter * random());
}
const PING_EVERY_MS = 1000;

export function wsUrl(matchId, loc = window.location) {
  const scheme = loc.protocol === "https:" ? "wss" : "ws";
  return `${scheme}://${loc.host}/ws/matches/${encodeURIComponent(matchId)}`;
}

export class MatchConnection extends EventTarget {
  // observations: false (a page that draws and answers from the state frames) asks the
  // server for the state frames only: one frame a tick instead of two (docs/protocol.md).
  constructor({ matchId, role, token = null, client = "arena-web/1", withState = true, observations = true }) {
    super();
    this.matchId = matchId;
    this.role = role;
    this.token = token;
    this.client = client;
    this.withState = withState;
    this.observations = observations;
    this.ws = null;
    this.state = "idle";
    this.attempt = 0;
    this.seq = 0;
    this.rttMs = null;
    this.joinedOnce = false;
    this.closedByUs = false;
    this.pingId = 0;
    this.pingTimer = null;
    this.retryTimer = null;
    this.sent = 0;
    this.errors = [];
  }

  setState(state, detail = "", extra = {}) {
    this.state = state;
    this.dispatchEvent(new CustomEvent("status", { detail: { state, detail, attempt: this.attempt, ...extra } }));
  }

  connect() {
    this.closedByUs = false;
    this.setState(this.joinedOnce ? "reconnecting" : "connecting", this.joinedOnce ? `attempt ${this.attempt}` : "");
    let ws;
    try {
      ws = new WebSocket(wsUrl(this.matchId));
    } catch (e) {
      this.scheduleRetry(String(e));
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      const join = { type: CLIENT_MSG.JOIN, role: this.role, client: this.client };
      if (this.role !== "spectator") {
        join.token = this.token;
        join.with_state = this.withState;
        if (this.withState && !this.observations) join.observations = false;
      }
      ws.send(JSON.stringify(join));
      this.startPings();
    };
    ws.onmessage = (e) => this.onMessage(e.data);
    ws.onclose = (e) => this.onClose(ws, e);
    ws.onerror = () => {}; // onclose follows and says what to do
  }

  onMessage(text) {
    let msg;
    try {
      msg = JSON.parse(text);
    } catch {
      return;
    }
    if (msg.type === SERVER_MSG.WELCOME) {
      this.attempt = 0;
      const last = msg.snapshot ? msg.snapshot.last_seq : null;
      if (typeof last === "number" && last >= this.seq) this.seq = last;
      this.setState("connected", msg.resumed ? "seat resumed" : this.joinedOnce ? "rejoined" : "");
      this.joinedOnce = true;
    } else if (msg.type === SERVER_MSG.PONG && typeof msg.client_time === "number") {
      this.rttMs = performance.now() - msg.client_time;
    } else if (msg.type === SERVER_MSG.ERROR) {
      this.errors.push(msg);
      if (this.errors.length > 20) this.errors.shift();
    }
    this.dispatchEvent(new CustomEvent("message", { detail: msg }));
  }

  onClose(ws, e) {
    if (ws !== this.ws) return;
    this.stopPings();
    this.ws = null;
    if (this.closedByUs) {
      this.setState("closed", "left the match");
      return;
    }
    const final = FINAL_CLOSES[e.code];
    if (final) {
      this.setState(e.code === CLOSE.NORMAL ? "ended" : "failed", final, { code: e.code });
      return;
    }
    this.scheduleRetry(`connection lost (code ${e.code})`);
  }

  scheduleRetry(why) {
    const delay = reconnectDelayS(this.attempt);
    this.attempt += 1;
    this.setState("reconnecting", `${why}; retrying in ${delay.toFixed(1)} s`, { retryInS: delay });
    clearTimeout(this.retryTimer);
    this.retryTimer = setTimeout(() => this.connect(), delay * 1000);
  }

  startPings() {
    this.stopPings();
    const ping = () => {
      this.pingId += 1;
      this.send({ type: CLIENT_MSG.PING, id: this.pingId, client_time: performance.now() });
    };
    ping();
    this.pingTimer = setInterval(ping, PING_EVERY_MS);
  }

  stopPings() {
    clearInterval(this.pingTimer);
    this.pingTimer = null;
  }

  send(obj) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
    this.ws.send(JSON.stringify(obj));
    this.sent += 1;
    return true;
  }

  /** Send one input answering observation `tick`; seqs increase across reconnections. */
  sendInput(tick, action) {
    if (this.state !== "connected") return false;
    this.seq += 1;
    return this.send({ type: CLIENT_MSG.INPUT, seq: this.seq, tick, action });
  }

  close() {
    this.closedByUs = true;
    clearTimeout(this.retryTimer);
    if (this.ws) this.ws.close(CLOSE.NORMAL);
  }
}
