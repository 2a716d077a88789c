// Study mode: the protocol the server serves (arena serve --study FILE, docs/study.md).
//
// The page follows the participant's session on the server (/api/study/sessions): consent,
// instructions, each block of their plan as one match (practice blocks too, never counted),
// breaks, then the results. The server keeps the position (block, trial) and moves it as
// each trial is stored, so the page holds nothing it could lose: after a reload, a dropped
// connection or a restart of the server it asks the session where it is and goes on from
// there, at the next trial, in a new match if the old one is gone.

import { Unreachable, call, loadToken, saveToken } from "./api.js";
import { Game, keyHelpTable } from "./game.js";
import { count, endReasonText, failed, outcomeText, scoreText, trialNumber } from "./words.js";

const CARDS = ["setup", "consent", "instructions", "break", "paused", "waiting", "failed", "results"];
const HOLD_MS = 1500; // the last outcome stays on the field this long before the next card
const RETRY_MS = 1000; // the server cannot be reached: ask again this often
const SESSION_KEY = "arena:study:session";
// Ends after which the page goes on by itself (the session says where to): the set was
// played, the server stopped or came back without the match, or the operator acted.
const ROUTINE_ENDS = [
  "set complete",
  "server stopped",
  "paused by the operator",
  "block skipped by the operator",
  "session ended by the operator",
];

const state = { protocol: null, session: null, game: null, live: null, breakTimer: null, poll: null };

const $ = (id) => document.getElementById(id);

/** Only the card of the current step is shown (or the game, during a block). */
function show(id) {
  for (const s of CARDS) $(s).hidden = s !== id;
  $("setup-main").hidden = id === "game";
  $("game").hidden = id !== "game";
  document.body.classList.toggle("in-game", id === "game");
  document.body.dataset.step = id;
}

const sessionPath = (id, what = "") => `/api/study/sessions/${encodeURIComponent(id)}${what}`;

/** ``fn`` until the server answers (a restart takes a few seconds), with the waiting card. */
async function untilReachable(fn) {
  for (;;) {
    try {
      return await fn();
    } catch (e) {
      if (!(e instanceof Unreachable)) throw e;
      show("waiting");
      await new Promise((ok) => setTimeout(ok, RETRY_MS));
    }
  }
}

function paragraphs(text) {
  return String(text || "")
    .split(/\n\s*\n|\n/)
    .map((t) => t.trim())
    .filter(Boolean)
    .map((t) => {
      const p = document.createElement("p");
      p.textContent = t;
      return p;
    });
}

function plan() {
  return state.session ? state.session.blocks : [];
}

function progress(extra = "") {
  const s = state.session;
  if (!s) return;
  const n = plan().length;
  const pos = Math.min(s.position.block, n - 1);
  const b = plan()[pos];
  const where = s.state === "done" ? "done" : `block ${pos + 1} of ${n}${b && b.practice ? " (practice)" : ""}`;
  $("progress").textContent = `participant ${s.participant} · ${where}${extra ? ` · ${extra}` : ""}`;
}

// --- following the session ---------------------------------------------------------------

async function refresh() {
  state.session = await untilReachable(() => call("GET", sessionPath(state.session.id)));
  return state.session;
}

/** Show what the session's state and position call for. */
async function route() {
  clearInterval(state.poll);
  clearInterval(state.breakTimer);
  const s = await refresh();
  progress();
  if (s.state === "done" || s.state === "ended") return results();
  if (s.state === "paused") {
    show("paused");
    state.poll = setInterval(async () => {
      const again = await refresh();
      if (again.state !== "paused") route();
    }, RETRY_MS);
    return;
  }
  if (!s.consented_at) return consent();
  // A block begun already (a reload, the server back after a restart): straight back in.
  if ((s.match && s.match.running) || s.position.trial > 0 || s.block_started) return play();
  const left = s.break_until ? s.break_until - s.now : 0;
  if (left > 0) return pause(left);
  return instructions();
}

function consent() {
  $("consent-text").replaceChildren(...paragraphs(state.protocol.consent || "There is nothing to agree to."));
  show("consent");
}

function pause(seconds) {
  const until = performance.now() + seconds * 1000;
  const tick = () => {
    const left = Math.ceil((until - performance.now()) / 1000);
    $("break-left").textContent = `${Math.max(0, left)} s`;
    if (left <= 0) {
      clearInterval(state.breakTimer);
      instructions();
    }
  };
  show("break");
  tick();
  state.breakTimer = setInterval(tick, 250);
}

function instructions() {
  clearInterval(state.breakTimer);
  const s = state.session;
  const b = plan()[s.position.block];
  const who = b.role === "keeper" ? "goalkeeper" : "striker";
  const what = b.practice ? "practice" : `block ${s.position.block + 1} of ${plan().length}`;
  $("instr-title").textContent = `${what[0].toUpperCase()}${what.slice(1)}: you play the ${who} (${count(b.trials, "trial")})`;
  $("instr-study").replaceChildren(...(s.position.block === 0 ? paragraphs(state.protocol.instructions) : []));
  $("instr-text").replaceChildren(...paragraphs(b.instructions));
  $("instr-practice").hidden = !b.practice;
  $("instr-keys").replaceChildren(keyHelpTable(b.role));
  $("begin-error").hidden = true;
  $("begin").disabled = false;
  progress();
  show("instructions");
  $("begin").focus();
}

/** Take the seat of the current block (the live match's, or a new match's) and play. */
async function play() {
  let seat;
  try {
    seat = await untilReachable(() => call("POST", sessionPath(state.session.id, "/next")));
  } catch (e) {
    if (e.status === 409) return route(); // paused, ended or done meanwhile
    show("instructions");
    $("begin-error").textContent = `Cannot start the block: ${e.message}`;
    $("begin-error").hidden = false;
    return undefined;
  }
  saveToken(seat.match_id, seat.role, seat.token);
  state.live = seat;
  const root = $("game");
  root.querySelector("[data-hud=role]").textContent = seat.role;
  root.querySelector("[data-hud=keys]").replaceChildren(keyHelpTable(seat.role));
  root.querySelector("[data-hud=results]").replaceChildren();
  show("game");
  const game = new Game(root, { matchId: seat.match_id, role: seat.role, token: loadToken(seat.match_id, seat.role) });
  state.game = game;
  window.arena = { game, study: state }; // for the browser tests and for curious people
  // The block's own trial numbers (a resumed block's match starts past its first trial).
  game.conn.addEventListener("message", (e) => {
    const m = e.detail;
    if (m.type === "event" && m.kind === "trial_start") progress(`trial ${seat.first_trial + m.trial + 1} of ${seat.trials}`);
  });
  // A seat token refused (the seat was freed after a long drop) or taken by another tab.
  game.conn.addEventListener("status", (e) => {
    const st = e.detail;
    if (st.state !== "failed" || game.ended) return;
    if (st.code === 4001) leave(game, () => route()); // the session hands out a new seat
    if (st.code === 4010) leave(game, () => blockFailed("this session was opened in another tab or window"));
  });
  game.addEventListener("end", (e) => {
    const { reason } = e.detail;
    // The last outcome stays on the field a moment (none to show after a lost connection).
    const since = game.lastOutcome ? performance.now() - game.lastOutcome.at : Infinity;
    leave(game, () => blockEnded(reason), Math.max(0, HOLD_MS - since));
  });
  game.start();
  progress(`trial ${seat.first_trial + 1} of ${seat.trials}`);
  return undefined;
}

function leave(game, then, ms = 0) {
  if (game.left) return;
  game.left = true;
  setTimeout(() => {
    game.stop();
    if (state.game === game) state.game = null;
    then();
  }, ms);
}

function blockEnded(reason) {
  const r = String(reason || "");
  // A connection that found no match (the server restarted, or ended it while away) or a
  // routine end: the session says what comes next. Anything else is said first.
  const routine = ROUTINE_ENDS.includes(r) || ["interrupted", "replaced", "no such match"].some((w) => r.startsWith(w));
  if (routine || r.startsWith("abandoned")) return route();
  return blockFailed(r);
}

/** A block that ended early (a crash, an operator ended its match): say why. */
function blockFailed(reason) {
  const s = state.session;
  $("failed-title").textContent = `Block ${s.position.block + 1} did not finish`;
  $("failed-reason").textContent = endReasonText(reason);
  $("failed-reason").className = failed(reason) ? "error" : "muted";
  show("failed");
}

async function results() {
  clearInterval(state.poll);
  show("results");
  const s = state.session;
  progress();
  $("results-title").textContent = s.state === "ended" ? "Session over" : s.state === "done" ? "Thank you!" : "Results so far";
  const rows = [];
  const parts = [];
  for (const b of s.blocks) {
    const counted = b.outcomes.filter((o) => o.seat_held !== false);
    if (!b.practice && counted.length) parts.push(`${b.name}: ${scoreText(counted, b.role)}`);
    for (const o of b.outcomes) {
      const tr = document.createElement("tr");
      tr.dataset.outcome = o.outcome;
      tr.dataset.block = b.name;
      const count = b.practice ? "practice" : o.seat_held === false ? "no (seat left)" : "yes";
      for (const v of [b.name, trialNumber(o.block_trial), b.role, outcomeText(o.outcome), count]) {
        const c = document.createElement("td");
        c.textContent = String(v);
        tr.append(c);
      }
      rows.push(tr);
    }
  }
  $("results-summary").textContent = `Participant ${s.participant}: ${parts.join("; ") || "no counted trials"}.`;
  $("results-table").querySelector("tbody").replaceChildren(...rows);
}

// --- start --------------------------------------------------------------------------------

async function openSession(participant) {
  const s = await untilReachable(() => call("POST", "/api/study/sessions", { participant }));
  sessionStorage.setItem(SESSION_KEY, s.id);
  state.session = s;
  return route();
}

async function start() {
  try {
    state.protocol = await untilReachable(() => call("GET", "/api/study/protocol"));
  } catch (e) {
    show("setup");
    $("setup-error").textContent = `No study is served: ${e.message}`;
    $("setup-error").hidden = false;
    return;
  }
  $("study-title").textContent = state.protocol.title || "User study";
  $("study-protocol").textContent = `protocol ${state.protocol.name} (${state.protocol.digest.slice(0, 19)}…)`;
  const id = sessionStorage.getItem(SESSION_KEY);
  if (id) {
    try {
      state.session = await untilReachable(() => call("GET", sessionPath(id)));
      if (state.session.protocol_digest === state.protocol.digest) return void (await route());
    } catch {
      // gone (another database) or not ours: start from the form
    }
    sessionStorage.removeItem(SESSION_KEY);
    state.session = null;
  }
  show("setup");
}

$("setup-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const participant = String(new FormData(e.target).get("participant")).trim();
  $("setup-error").hidden = true;
  try {
    await openSession(participant);
  } catch (err) {
    show("setup");
    $("setup-error").textContent = err.message;
    $("setup-error").hidden = false;
  }
});
$("consent-agree").addEventListener("click", async () => {
  state.session = await untilReachable(() => call("POST", sessionPath(state.session.id, "/consent")));
  route();
});
$("begin").addEventListener("click", () => {
  $("begin").disabled = true;
  play();
});
$("break-skip").addEventListener("click", () => instructions());
$("failed-next").addEventListener("click", () => route());
$("failed-end").addEventListener("click", async () => {
  await refresh();
  results();
});
$("next-participant").addEventListener("click", () => sessionStorage.removeItem(SESSION_KEY));

start();
