// The operator's login: the admin token once, then a SameSite=Strict cookie (server/access.py);
// then the operator's console (server/operator_api.py): every participant's session and every
// running match, live (polled each second), with pause, resume, skip a block, end a session,
// and a note on a trial.

import { api } from "./api.js";

const state = document.getElementById("operator-state");
const form = document.getElementById("login");
const logout = document.getElementById("logout");
const error = document.getElementById("login-error");

function show(s) {
  if (!s.required) state.textContent = "This server needs no login (no admin token): everyone may run matches.";
  else if (s.operator) state.textContent = "Logged in as the operator.";
  else state.textContent = "Not logged in: matches, seats and study data need the admin token.";
  state.dataset.operator = String(s.operator);
  form.hidden = !s.required || s.operator;
  logout.hidden = !s.required || !s.operator;
  consoleOn(!s.required || s.operator);
}

function fail(e) {
  error.textContent = e.message;
  error.hidden = false;
}

form.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  error.hidden = true;
  try {
    show(await api.login(form.elements.token.value));
    form.reset();
    const back = new URLSearchParams(location.search).get("next");
    if (back && back.startsWith("/") && !back.startsWith("//")) location.href = back;
  } catch (e) {
    fail(e);
  }
});

logout.addEventListener("click", async () => {
  try {
    show(await api.logout());
  } catch (e) {
    fail(e);
  }
});

// --- the console ---------------------------------------------------------------------

const consoleBox = document.getElementById("console");
const consoleState = document.getElementById("console-state");
const noteForm = document.getElementById("note");
const noteResult = document.getElementById("note-result");
const POLL_MS = 1000;
let pollTimer = null;

async function call(method, path, body) {
  const opts = { method, credentials: "same-origin", headers: {} };
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => null);
  if (!r.ok) throw new Error(`${r.status}: ${(data && data.detail) || r.statusText}`);
  return data;
}

function consoleOn(on) {
  consoleBox.hidden = !on;
  clearTimeout(pollTimer);
  if (on) poll();
}

async function poll() {
  try {
    render(await call("GET", "/api/operator/live"));
    consoleState.textContent = `live: updated ${new Date().toLocaleTimeString()}`;
    consoleState.dataset.state = "ok";
  } catch (e) {
    consoleState.textContent = `cannot read the live view: ${e.message}`;
    consoleState.dataset.state = "error";
  }
  pollTimer = setTimeout(poll, POLL_MS);
}

function cell(text, attrs = {}) {
  const td = document.createElement("td");
  td.textContent = text;
  for (const [k, v] of Object.entries(attrs)) td.setAttribute(k, v);
  return td;
}

function button(label, act, run) {
  const b = document.createElement("button");
  b.type = "button";
  b.className = act === "end" || act === "skip" ? "small secondary" : "small";
  b.textContent = label;
  b.dataset.act = act;
  b.addEventListener("click", async () => {
    b.disabled = true;
    try {
      await run();
      consoleState.textContent = `${label}: done`;
    } catch (e) {
      consoleState.textContent = `${label}: ${e.message}`;
      consoleState.dataset.state = "error";
    } finally {
      b.disabled = false;
    }
    clearTimeout(pollTimer);
    poll();
  });
  return b;
}

/** A clickable outcome: fills the note form with its match and trial. */
function chip(text, outcome, matchId, index, held) {
  const s = document.createElement("span");
  s.className = "outcome";
  s.textContent = text;
  s.dataset.outcome = outcome;
  s.dataset.held = String(held !== false);
  s.title = `${matchId} trial ${index + 1}${held === false ? " (seat not held: not data)" : ""}`;
  s.addEventListener("click", () => {
    noteForm.elements.match.value = matchId;
    noteForm.elements.trial.value = String(index + 1);
    noteForm.elements.text.focus();
  });
  return s;
}

const SHORT = { goal: "goal", saved: "save", missed: "miss", timeout: "time", conceded: "gave up" };

function sessionRow(s) {
  const tr = document.createElement("tr");
  tr.dataset.session = s.id;
  tr.dataset.state = s.state;
  const blocks = s.blocks || [];
  const pos = s.position || { block: 0, trial: 0 };
  const b = blocks[pos.block];
  const live = s.live_match;
  const blockText = b ? `${pos.block + 1} of ${blocks.length}: ${b.name}` : `done (${blocks.length} blocks)`;
  const trialText = b ? `${Math.min(pos.trial + 1, b.trials)} of ${b.trials}` : "–";
  const conn = s.match ? (s.match.seat_connected ? "connected" : "not connected") : "no match";
  const state = live && live.paused ? "paused (match)" : s.state;
  const outcomes = cell("");
  for (const blk of blocks) {
    for (const o of blk.outcomes || []) outcomes.append(chip(`${blk.index + 1}.${o.block_trial + 1} ${SHORT[o.outcome] || o.outcome}`, o.outcome, o.match_id, o.index, o.seat_held));
  }
  const acts = cell("");
  const id = encodeURIComponent(s.id);
  if (s.state !== "ended" && s.state !== "done") {
    if ((live && live.paused) || s.state === "paused") acts.append(button("Resume", "resume", () => call("POST", `/api/operator/sessions/${id}/resume`)));
    else acts.append(button("Pause", "pause", () => call("POST", `/api/operator/sessions/${id}/pause`, { note: "" })));
    acts.append(button("Skip block", "skip", () => call("POST", `/api/operator/sessions/${id}/skip-block`)));
    acts.append(button("End session", "end", () => {
      if (!window.confirm(`End the session of ${s.participant}? No further block starts.`)) return Promise.resolve();
      return call("POST", `/api/operator/sessions/${id}/end`);
    }));
  }
  tr.append(
    cell(s.participant, { "data-col": "participant" }),
    cell(state, { "data-col": "state", "data-paused": String(Boolean(live && live.paused) || s.state === "paused") }),
    cell(blockText, { "data-col": "block" }),
    cell(trialText, { "data-col": "trial" }),
    cell(conn, { "data-col": "seat", "data-conn": String(Boolean(s.match && s.match.seat_connected)) }),
    outcomes,
    acts,
  );
  outcomes.dataset.col = "outcomes";
  return tr;
}

function matchRow(m) {
  const tr = document.createElement("tr");
  tr.dataset.match = m.id;
  const seats = ["striker", "keeper"].map((r) => {
    const s = m.seats[r];
    const who = s.kind === "agent" ? s.agent : s.kind;
    return `${r}: ${who}${s.kind === "agent" ? "" : s.connected ? " (connected)" : " (not connected)"}`;
  });
  const trial = m.status === "waiting" ? "waiting for seats" : `${Math.min(m.trial + 1, m.trials)} of ${m.trials}${m.in_trial ? ` at ${m.t.toFixed(1)} s` : ""}`;
  const outcomes = cell("");
  outcomes.dataset.col = "outcomes";
  m.outcomes.forEach((o, i) => outcomes.append(chip(`${i + 1} ${SHORT[o] || o}`, o, m.id, i, true)));
  const acts = cell("");
  const id = encodeURIComponent(m.id);
  if (m.status === "running") {
    if (m.paused) acts.append(button("Resume", "resume", () => call("POST", `/api/operator/matches/${id}/resume`)));
    else acts.append(button("Pause", "pause", () => call("POST", `/api/operator/matches/${id}/pause`, { note: "" })));
  }
  tr.append(
    cell(m.label ? `${m.id} (${m.label})` : m.id, { "data-col": "match" }),
    cell(m.participant || "–", { "data-col": "participant" }),
    cell(m.paused ? `${trial}, paused` : trial, { "data-col": "trial", "data-paused": String(m.paused) }),
    cell(seats.join("; "), { "data-col": "seats" }),
    outcomes,
    acts,
  );
  return tr;
}

/**
 * Put ``rows`` into ``tbody``, keeping each old row that reads the same (its buttons stay
 * the same elements, so a click is never lost to the next poll's redraw).
 */
function patch(tbody, rows) {
  const old = [...tbody.children];
  rows.forEach((row, i) => {
    const was = old[i];
    if (was && was.outerHTML === row.outerHTML) return;
    if (was) was.replaceWith(row);
    else tbody.append(row);
  });
  for (const extra of old.slice(rows.length)) extra.remove();
}

function render(live) {
  const sessions = live.sessions || [];
  patch(document.querySelector("#sessions tbody"), sessions.map(sessionRow));
  document.getElementById("sessions").hidden = !sessions.length;
  const none = document.getElementById("no-sessions");
  none.hidden = sessions.length > 0;
  none.textContent = live.protocol ? "No participant has started a session of the served study." : "This server serves no study protocol (arena serve --study FILE): only its matches are shown.";
  const matches = live.matches || [];
  patch(document.querySelector("#live-matches tbody"), matches.map(matchRow));
  document.getElementById("live-matches").hidden = !matches.length;
  document.getElementById("no-matches").hidden = matches.length > 0;
}

noteForm.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = noteForm.elements;
  const body = { text: f.text.value };
  if (f.successful.value) body.successful = f.successful.value === "true";
  const trial = Number(f.trial.value) - 1;
  noteResult.hidden = false;
  try {
    const got = await call("POST", `/api/operator/matches/${encodeURIComponent(f.match.value.trim())}/trials/${trial}/note`, body);
    noteResult.textContent = `Saved: ${got.notes.length} note(s) on ${got.match_id} trial ${got.trial + 1}.`;
    noteResult.dataset.state = "ok";
    f.text.value = "";
  } catch (e) {
    noteResult.textContent = `Not saved: ${e.message}`;
    noteResult.dataset.state = "error";
  }
});

api.operator().then(show, fail);
