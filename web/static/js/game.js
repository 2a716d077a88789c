// A match as seen (and played) in the browser: connection, input, field view, HUD.
//
// The page is a thin client. The server owns the game; this module draws the
// server's state frames and answers each one with one input, so inputs go out at
// the server's control rate (50 Hz) and never between trials; in a realtime match an
// action unchanged since the last input is sent again only every few ticks, within
// the server's hold (`unchanged`). It joins with
// `observations: false`: the state frame is all it reads, so the server sends it
// no observation frames (half the frames a tick).
// Each server message is read as the Python clients' core reads it
// (agents/client_core.py): the same event names, from client_events.js, generated from
// that module, so a page and an agent call the same message the same thing.

import { MatchConnection } from "./connection.js";
import { FieldView, FrameBuffer } from "./field.js";
import { InputController, KEY_HELP } from "./input.js";
import { CLIENT_EVENT, clientEventOf } from "./client_events.js";
import { CLIENT_MSG, EVENT } from "./protocol.js";
import { opponentHint, outcomeText, scoreText, trialNumber, verdict } from "./words.js";

// The key that gives the trial in play up (the "concede" message; before the kick only).
export const CONCEDE_KEY = "KeyG";
const CONCEDE_HELP = ["G", "give this trial up (before the kick): it is stored as given up, not as time up"];
const VERDICT_KIND = { good: "ok", bad: "bad", neutral: "neutral" };

export function el(tag, attrs = {}, text = "") {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text) e.textContent = text;
  return e;
}

/** An action's identity, to tell an unchanged one (the five protocol fields). */
export function actionKey(a) {
  return `${a.dx}|${a.dy}|${a.dtheta}|${a.kick ? 1 : 0}|${a.dive || 0}`;
}

export function keyHelpTable(role) {
  const rows = [...(KEY_HELP[role] || []), CONCEDE_HELP, ...KEY_HELP.gamepad];
  const table = el("table", { class: "keys" });
  for (const [key, what] of rows) {
    const tr = el("tr");
    tr.append(el("td", {}, key), el("td", {}, what));
    table.append(tr);
  }
  return table;
}

export class Game extends EventTarget {
  /**
   * @param {HTMLElement} root  an element holding the play page's markup (see play.html)
   * @param {{matchId: string, role: string, token?: string, deadZone?: number}} opts
   *
   * Emits "end" ({reason, results, reasons, nextMatch, match}) once, when the match is over.
   */
  constructor(root, { matchId, role, token = null, deadZone }) {
    super();
    this.root = root;
    this.matchId = matchId;
    this.role = role;
    this.player = role === "striker" || role === "keeper";
    this.q = (sel) => root.querySelector(sel);
    this.buffer = new FrameBuffer();
    this.view = null;
    this.geometry = null;
    this.match = null;
    this.results = [];
    this.reasons = {}; // trial index -> the referee's reason, from the outcome events
    this.trial = 0;
    this.inTrial = false;
    this.timeLeft = null;
    this.lastOutcome = null;
    this.countdownUntil = null; // performance.now() ms when the next trial should start
    this.lastAction = null;
    this.inputsSent = 0;
    this.ended = false;
    this.endReason = null;
    this.nextMatch = null;
    this.input = this.player ? new InputController(role, { deadZonePsi: deadZone }) : null;
    this.conn = new MatchConnection({ matchId, role, token, observations: false });
    this.conn.addEventListener("status", (e) => this.onStatus(e.detail));
    this.conn.addEventListener("message", (e) => this.onMessage(e.detail));
    this.hudTimer = null;
    this.onResize = () => this.view && this.view.resize();
    this.kicked = false; // the kick of the trial in play was commanded: no concede any more
    this.paused = false;
    this.conceded = null; // the trial this page gave up
    this.concedeButton = this.player ? this.makeConcedeButton() : null;
    this.onConcedeKey = (e) => {
      if (e.code !== CONCEDE_KEY || e.repeat || e.ctrlKey || e.metaKey || e.altKey) return;
      if (e.target && ["INPUT", "SELECT", "TEXTAREA"].includes(e.target.tagName)) return;
      e.preventDefault();
      this.concede();
    };
  }

  /** The page's "Give up this trial" button (play.html has one; made here on pages without). */
  makeConcedeButton() {
    let b = this.q("[data-hud=concede]");
    if (!b) {
      b = el("button", { type: "button", "data-hud": "concede", class: "secondary concede" }, "Give up this trial (G)");
      const hud = this.q("aside.hud") || this.root;
      hud.insertBefore(b, hud.querySelector(".keys-box"));
    }
    b.disabled = true;
    b.addEventListener("click", () => this.concede());
    return b;
  }

  canConcede() {
    return this.player && this.inTrial && !this.ended && !this.kicked && !this.paused && this.conceded !== this.trial;
  }

  /** Give the trial in play up (the server refuses it after the kick; its error is shown). */
  concede() {
    if (!this.canConcede()) return false;
    if (!this.conn.send({ type: CLIENT_MSG.CONCEDE })) return false;
    this.conceded = this.trial;
    this.banner("You gave this trial up", "info", 1500);
    this.drawHud();
    return true;
  }

  start() {
    this.conn.connect();
    const frame = () => {
      if (this.view) this.view.draw(this.buffer.sample(), this.labels());
      this.raf = requestAnimationFrame(frame);
    };
    this.raf = requestAnimationFrame(frame);
    this.hudTimer = setInterval(() => this.drawHud(), 100);
    window.addEventListener("resize", this.onResize);
    if (this.player) window.addEventListener("keydown", this.onConcedeKey);
    return this;
  }

  stop() {
    cancelAnimationFrame(this.raf);
    clearInterval(this.hudTimer);
    window.removeEventListener("resize", this.onResize);
    window.removeEventListener("keydown", this.onConcedeKey);
    this.conn.close();
    if (this.input) this.input.destroy();
  }

  labels() {
    const you = (r) => (this.role === r ? `${r} (you)` : r);
    return { striker: you("striker"), keeper: you("keeper") };
  }

  onStatus(s) {
    const box = this.q("[data-hud=conn]");
    if (box) {
      box.textContent = s.detail ? `${s.state}: ${s.detail}` : s.state;
      box.dataset.state = s.state;
    }
    if (s.state === "reconnecting") this.banner("Connection lost, reconnecting…", "warn", 0);
    if (s.state === "connected" && s.detail) this.banner(s.detail === "seat resumed" ? "Reconnected: seat resumed" : "Connected", "ok", 1500);
    if (s.state === "connected" && !s.detail) this.banner("", "info", 1);
    if (s.state === "failed") this.banner(s.detail, "error", 0);
    // The match is gone (ended while this page was away, or never was): nothing to wait for.
    if (s.state === "failed" && s.code === 4004 && !this.ended) this.finish(s.detail);
    if (s.state === "ended" && !this.ended) this.finish(s.detail);
  }

  onMessage(m) {
    switch (clientEventOf(m)) {
      case CLIENT_EVENT.JOINED:
        return this.onWelcome(m);
      case CLIENT_EVENT.ACT:
        return this.onObservation(m);
      case CLIENT_EVENT.STATE:
        this.inTrial = true;
        this.timeLeft = m.time_left_s;
        this.buffer.push(m.trial, m.t, m.state);
        this.answer(m.trial, m.tick);
        return;
      case CLIENT_EVENT.ERROR:
        if (m.ref === CLIENT_MSG.CONCEDE) this.banner(`Cannot give up: ${m.message}`, "warn", 2500);
        return;
      case CLIENT_EVENT.TRIAL_STARTED:
      case CLIENT_EVENT.OUTCOME:
      case CLIENT_EVENT.RECORDED:
      case CLIENT_EVENT.SET_OVER:
      case CLIENT_EVENT.SEAT_CHANGED:
      case CLIENT_EVENT.MATCH_OVER:
      case CLIENT_EVENT.HAPPENED:
        return this.onEvent(m);
      default: // pong (the connection reads it), annotation, unreadable
    }
  }

  onWelcome(m) {
    this.match = m.match;
    this.geometry = m.geometry;
    const snap = m.snapshot || {};
    this.results = snap.results || [];
    this.trial = snap.trial || 0;
    this.inTrial = Boolean(snap.in_trial);
    this.paused = Boolean(m.match.paused);
    if (this.paused) this.banner("Paused by the operator: wait for them to resume", "warn", 0);
    if (!this.view) {
      const orientation = this.role === "striker" ? "up" : this.role === "keeper" ? "down" : "right";
      this.view = new FieldView(this.q("canvas.field"), this.geometry, orientation);
    }
    if (snap.state) this.buffer.push(snap.trial, snap.t, snap.state);
    // Between trials (or before the first): the server pauses intermission_s, then starts one.
    if (!this.inTrial && this.results.length < m.match.trials) this.startCountdown(m.match.intermission_s);
    const info = this.q("[data-hud=match]");
    if (info) {
      const seat = (r) => {
        const s = m.match.seats[r];
        return s.kind === "agent" ? s.agent : s.kind;
      };
      info.textContent = `${m.match.id}: ${seat("striker")} (striker) v ${seat("keeper")} (keeper), ${m.match.clock}`;
    }
    const hint = this.q("[data-hud=hint]");
    if (hint) {
      hint.textContent = opponentHint(this.role, m.match);
      hint.hidden = !hint.textContent;
    }
    this.drawHud();
  }

  onObservation(m) {
    this.inTrial = true;
    this.timeLeft = m.time_left_s;
    this.answer(m.trial, m.tick);
  }

  /**
   * One input per tick of a trial, in answer to that tick's frame (the state frame; an
   * observation frame too for a connection that asks for them, and frames are
   * latest-wins, so either may be the one that arrives).
   */
  answer(trial, tick) {
    if (!this.input || this.ended) return;
    if (this.answered && this.answered.trial === trial && this.answered.tick >= tick) return;
    this.answered = { trial, tick };
    const action = this.input.read();
    if (this.input.concedePressed()) this.concede(); // the pad's B, read at the input rate
    if (this.unchanged(trial, tick, action)) return;
    if (this.conn.sendInput(tick, action)) {
      this.inputsSent += 1;
      this.lastAction = action;
      this.lastSent = { trial, tick, key: actionKey(action) };
    }
  }

  /**
   * Realtime only: the server holds a seat's newest input for `hold_s` (0.25 s), so an
   * action the same as the one sent within the last third of that is not sent again
   * (a held key or a still stick: one input every few ticks instead of every tick; a
   * change goes out at once, a kick or a dive every time). Lockstep needs one a tick.
   */
  unchanged(trial, tick, action) {
    const m = this.match;
    const last = this.lastSent;
    if (!m || m.clock !== "realtime" || !last || last.trial !== trial) return false;
    if (action.kick || action.dive) return false; // one-shot commands: each read goes out
    const every = Math.max(1, Math.floor(m.hold_s / m.control_dt / 3));
    return tick - last.tick < every && tick >= last.tick && actionKey(action) === last.key;
  }

  startCountdown(seconds) {
    this.countdownUntil = performance.now() + Math.max(0, Number(seconds) || 0) * 1000;
    this.timeLeft = this.match ? this.match.time_limit_s : null;
  }

  /** An event message, by the client core's name for it (and, for the rest, its kind). */
  onEvent(m) {
    const d = m.detail || {};
    const event = clientEventOf(m);
    if (event === CLIENT_EVENT.TRIAL_STARTED) {
      this.trial = d.index ?? m.trial;
      this.inTrial = true;
      this.countdownUntil = null;
      this.lastOutcome = null;
      this.kicked = false;
      this.timeLeft = d.time_limit_s ?? this.timeLeft;
    } else if (event === CLIENT_EVENT.OUTCOME) {
      this.inTrial = false;
      this.lastOutcome = { outcome: d.outcome, reason: d.reason || "", trial: m.trial, at: performance.now() };
      this.reasons[m.trial] = d.reason || "";
      this.timeLeft = null;
      const n = this.match ? this.match.trials : Infinity;
      if (m.trial + 1 < n) this.startCountdown(this.match ? this.match.intermission_s : 0);
    } else if (event === CLIENT_EVENT.RECORDED && d.result) {
      if (!this.results.some((r) => r.index === d.result.index)) this.results.push(d.result);
    } else if (event === CLIENT_EVENT.SET_OVER && Array.isArray(d.results)) {
      this.results = d.results;
    } else if (event === CLIENT_EVENT.SEAT_CHANGED && m.kind === EVENT.SEAT_DROPPED && d.role !== this.role) {
      this.banner(`The ${d.role} disconnected`, "warn", 2000);
    } else if (event === CLIENT_EVENT.MATCH_OVER) {
      this.nextMatch = typeof d.next_match === "string" ? d.next_match : null;
      this.finish(d.reason || "the match is over");
    } else if (m.kind === EVENT.KICK) {
      this.kicked = true;
    } else if (m.kind === EVENT.MATCH_PAUSED) {
      this.paused = true;
      this.banner("Paused by the operator: wait for them to resume", "warn", 0);
    } else if (m.kind === EVENT.MATCH_RESUMED) {
      this.paused = false;
      this.banner("Resumed", "ok", 1500);
    } else if (m.kind === EVENT.KICK_REJECTED && this.role === "striker") {
      this.banner(`Kick refused: ${d.reason || "ball not in reach"}`, "warn", 1200);
    }
    this.drawHud();
  }

  finish(reason) {
    if (this.ended) return;
    this.ended = true;
    this.endReason = reason;
    this.countdownUntil = null;
    this.timeLeft = null;
    this.drawHud();
    this.dispatchEvent(
      new CustomEvent("end", {
        detail: { reason, results: this.results, reasons: this.reasons, nextMatch: this.nextMatch, match: this.match },
      }),
    );
  }

  banner(text, kind = "info", ms = 1500) {
    const b = this.q("[data-hud=banner]");
    if (!b) return;
    b.textContent = text;
    b.dataset.kind = kind;
    b.hidden = !text;
    clearTimeout(this.bannerTimer);
    if (ms > 0) this.bannerTimer = setTimeout(() => (b.hidden = true), ms);
  }

  score() {
    const goals = this.results.filter((r) => r.outcome === "goal").length;
    return { goals, played: this.results.length, others: this.results.length - goals };
  }

  /** The words for an outcome on this page: a keeper reads a goal as "Goal against". */
  outcomeWords(outcome, reason) {
    return this.role === "keeper" && outcome === "goal" ? "Goal against" : outcomeText(outcome, reason);
  }

  /** One line of the results list: "trial 2: Missed: wide, d* 0.41 m". */
  resultText(r) {
    const d = r.final_d_star_m != null ? `, d* ${r.final_d_star_m.toFixed(2)} m` : "";
    return `trial ${trialNumber(r.index)}: ${this.outcomeWords(r.outcome, this.reasons[r.index])}${d}`;
  }

  drawHud() {
    const set = (k, v) => {
      const e = this.q(`[data-hud=${k}]`);
      if (e && e.textContent !== v) e.textContent = v;
    };
    const n = this.match ? this.match.trials : null;
    // Between trials the field names the one that comes next (the countdown's).
    const index = this.inTrial || this.ended ? this.trial : this.results.length;
    const shown = n == null ? trialNumber(index) : Math.min(trialNumber(index), n);
    set("trial", n == null ? "–" : `${shown} of ${n}`);
    set("timer", this.timeLeft == null ? "–" : `${Math.max(0, this.timeLeft).toFixed(1)} s`);
    set("score", this.match ? scoreText(this.results, this.role) : "–");
    const last = this.lastOutcome || (this.results.length ? this.results[this.results.length - 1] : null);
    const lastText = last ? this.outcomeWords(last.outcome, last.reason ?? this.reasons[last.index ?? last.trial]) : "–";
    set("outcome", lastText);
    // The outcome stays on the field until the next trial starts (the last one: until the end screen).
    const big = this.q("[data-hud=outcome-big]");
    if (big) {
      big.hidden = !this.lastOutcome;
      if (this.lastOutcome) {
        set("outcome-big", this.outcomeWords(this.lastOutcome.outcome, this.lastOutcome.reason));
        big.dataset.kind = VERDICT_KIND[verdict(this.role, this.lastOutcome.outcome, this.lastOutcome.reason)];
      }
    }
    const cd = this.q("[data-hud=countdown]");
    if (cd) {
      const waiting = this.countdownUntil != null && !this.inTrial && !this.ended;
      cd.hidden = !waiting;
      if (waiting) {
        const left = Math.ceil((this.countdownUntil - performance.now()) / 1000);
        const next = `Trial ${Math.min(trialNumber(this.results.length), n ?? Infinity)} of ${n ?? "?"}`;
        set("countdown", left > 0 ? `${next} in ${left}` : `${next}: get ready…`);
      }
    }
    set("rtt", this.conn.rttMs == null ? "–" : `${Math.round(this.conn.rttMs)} ms`);
    const latest = this.buffer.latest();
    const d = latest && latest.state.d_star;
    set("dstar", d == null ? "–" : `${d.toFixed(2)} m`);
    if (this.input) {
      set("source", this.input.source);
      const a = this.lastAction || { dx: 0, dy: 0, dtheta: 0 };
      for (const k of ["dx", "dy", "dtheta"]) {
        const bar = this.q(`[data-bar=${k}]`);
        if (bar) {
          bar.style.width = `${Math.abs(a[k]) * 50}%`;
          bar.style.left = a[k] >= 0 ? "50%" : `${50 - Math.abs(a[k]) * 50}%`;
        }
      }
    }
    if (this.concedeButton) this.concedeButton.disabled = !this.canConcede();
    const list = this.q("[data-hud=results]");
    if (list && list.childElementCount !== this.results.length) {
      list.replaceChildren(...this.results.map((r) => this.resultItem(r)));
    }
  }

  /** A results list item, marked with its outcome and what it means for this page's player. */
  resultItem(r) {
    const v = verdict(this.role === "spectator" ? "striker" : this.role, r.outcome, this.reasons[r.index]);
    return el("li", { "data-outcome": r.outcome, "data-verdict": v }, this.resultText(r));
  }
}
