// The lobby: running matches with seats and score, quick matches, a custom match form.

import { api, playUrl, saveToken, startMatch } from "./api.js";
import { count, endReasonText, failed } from "./words.js";

const QUICK = {
  "striker-hag": [{ striker: { kind: "human" }, keeper: { kind: "agent", agent: "hag" }, label: "striker v HAG" }, "striker"],
  "keeper-bis": [{ striker: { kind: "agent", agent: "bis" }, keeper: { kind: "human" }, label: "keeper v BIS" }, "keeper"],
  "watch-bis-hag": [{ striker: { kind: "agent", agent: "bis" }, keeper: { kind: "agent", agent: "hag" }, label: "BIS v HAG" }, "spectator"],
};

let agents = [];

function showError(id, text) {
  const p = document.getElementById(id);
  p.textContent = text;
  p.hidden = !text;
}

function td(text, cls) {
  const e = document.createElement("td");
  e.textContent = text;
  if (cls) e.className = cls;
  return e;
}

function seatText(s) {
  if (!s) return "?";
  if (s.kind === "agent") return `${s.agent} (agent)`;
  const who = s.kind === "human" ? "human" : `${s.agent || "remote"} (remote)`;
  return `${who}${s.connected ? " ●" : s.claimed ? " ○" : " open"}`;
}

async function takeSeat(m, role) {
  try {
    const t = await api.claimSeat(m.id, role);
    saveToken(m.id, role, t.token);
    location.href = playUrl(m.id, role);
  } catch (e) {
    showError("quick-error", `cannot take the ${role} seat: ${e.message}`);
  }
}

/** The status, and for an ended match why it ended (MatchInfo.end_reason) in plain words. */
function statusCell(m) {
  const cell = td(m.paused ? "paused" : m.status, `status-${m.status}`); // an operator's pause
  if (m.status === "ended") {
    const why = document.createElement("div");
    why.className = `reason${failed(m.end_reason) ? " failed" : ""}`;
    why.dataset.reason = m.end_reason || "";
    why.textContent = endReasonText(m.end_reason);
    cell.append(why);
  }
  return cell;
}

function matchRow(m) {
  const tr = document.createElement("tr");
  tr.dataset.match = m.id;
  tr.dataset.status = m.status;
  const goals = (m.results || []).filter((r) => r.outcome === "goal").length;
  const played = (m.results || []).length;
  tr.append(
    td(m.label ? `${m.id} · ${m.label}` : m.id),
    td(seatText(m.seats.striker)),
    td(seatText(m.seats.keeper)),
    statusCell(m),
    td(m.status === "ended" ? `${played} of ${m.trials} played` : `${Math.min(m.trial + 1, m.trials)} of ${m.trials}`),
    td(`${count(goals, "goal")} in ${played}`),
  );
  const actions = document.createElement("td");
  if (m.status !== "ended") {
    const watch = document.createElement("a");
    watch.href = playUrl(m.id, "spectator");
    watch.textContent = "watch";
    actions.append(watch);
    for (const role of ["striker", "keeper"]) {
      const s = m.seats[role];
      if (s && s.kind !== "agent" && !s.claimed) {
        const b = document.createElement("button");
        b.className = "small";
        b.textContent = `take ${role} seat`;
        b.onclick = () => takeSeat(m, role);
        actions.append(" ", b);
      }
    }
  }
  tr.append(actions);
  return tr;
}

let protocolVersion = "?";

function render(ms, running) {
  const rows = ms.slice(0, 40).map(matchRow);
  if (!rows.length) {
    const tr = document.createElement("tr");
    tr.append(td("No matches yet: start one above.", "muted"));
    tr.firstChild.colSpan = 7;
    rows.push(tr);
  }
  document.querySelector("#matches tbody").replaceChildren(...rows);
  document.getElementById("health").textContent = `server ok · ${running} running · protocol v${protocolVersion}`;
}

/** Once at start, and while the push below is down: the matches and the server's health. */
async function refresh() {
  try {
    const ms = await api.matches();
    const h = await api.health();
    protocolVersion = h.protocol_version;
    render(ms, h.running);
    const link = document.getElementById("viewer-link");
    if (h.viewer_url) link.href = h.viewer_url;
    link.hidden = !h.viewer_url;
  } catch (e) {
    document.getElementById("health").textContent = `server unreachable: ${e.message}`;
  }
}

/** The server pushes the matches when they change (/ws/lobby, docs/server.md); no polling. */
function listen() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws/lobby`);
  ws.onmessage = (e) => {
    const m = JSON.parse(e.data);
    if (m.type === "lobby") render(m.matches, m.running);
  };
  ws.onclose = () => {
    // down (a restart, a network drop): poll once, then connect again in a few seconds
    setTimeout(() => refresh().then(listen), 3000);
  };
}

async function quick(kind) {
  const [spec, role] = QUICK[kind];
  showError("quick-error", "");
  for (const seat of [spec.striker, spec.keeper]) {
    if (seat.kind === "agent" && agents.length && !agents.includes(seat.agent)) {
      showError("quick-error", `this server has no '${seat.agent}' agent (it has: ${agents.join(", ")})`);
      return;
    }
  }
  try {
    const [, url] = await startMatch({ trials: 5, clock: "realtime", ...spec }, role);
    location.href = url;
  } catch (e) {
    showError("quick-error", `cannot start the match: ${e.message}`);
  }
}

function customSpec(form) {
  const f = new FormData(form);
  const me = f.get("me");
  const opponent = { kind: "agent", agent: f.get("opponent") };
  const spec = {
    trials: Number(f.get("trials")),
    time_limit_s: Number(f.get("time_limit_s")),
    clock: f.get("clock"),
    seed: Number(f.get("seed")),
    sensing: { opponent_delay_s: Number(f.get("delay")), full_visibility: f.get("full") === "on" },
    label: String(f.get("label") || ""),
  };
  // The template file a BIS striker plays from (arena serve --templates); "" is the default.
  const templates = String(f.get("templates") || "");
  if (templates && me !== "striker" && String(opponent.agent).split(":")[0] === "bis") {
    opponent.templates = templates;
  }
  if (me === "striker") Object.assign(spec, { striker: { kind: "human" }, keeper: opponent });
  else if (me === "keeper") Object.assign(spec, { striker: opponent, keeper: { kind: "human" } });
  else Object.assign(spec, { striker: opponent, keeper: { kind: "agent", agent: f.get("second") } });
  return [spec, me];
}

function fillAgents() {
  for (const name of ["opponent", "second"]) {
    const sel = document.querySelector(`#custom select[name=${name}]`);
    sel.replaceChildren(
      ...agents.map((a) => {
        const o = document.createElement("option");
        o.value = a;
        o.textContent = a;
        return o;
      }),
    );
    const preferred = name === "second" ? "hag" : "hag";
    if (agents.includes(preferred)) sel.value = preferred;
  }
}

async function fillTemplates() {
  // GET /api/templates: the server's template files, its default first.
  const sel = document.querySelector("#custom select[name=templates]");
  const r = await fetch("/api/templates");
  if (!r.ok) throw new Error(`HTTP ${r.status}`);
  const sets = await r.json();
  sel.replaceChildren(
    ...sets.map((t) => {
      const o = document.createElement("option");
      o.value = t.default ? "" : t.name;
      o.textContent =
        `${t.name}${t.default ? " (default)" : ""}: ${t.demonstrations} demonstrations, ` +
        `${t.regions} regions, sha256 ${t.sha256}`;
      return o;
    }),
  );
}

document.querySelectorAll("[data-quick]").forEach((b) => {
  b.addEventListener("click", () => quick(b.dataset.quick));
});

document.getElementById("custom").addEventListener("submit", async (e) => {
  e.preventDefault();
  showError("custom-error", "");
  const [spec, me] = customSpec(e.target);
  try {
    const [, url] = await startMatch(spec, me);
    location.href = url;
  } catch (err) {
    showError("custom-error", `cannot start the match: ${err.message}`);
  }
});

document.querySelector("#custom select[name=me]").addEventListener("change", (e) => {
  // Watching: the first agent is the striker; playing keeper: the opponent is a striker.
  const sel = document.querySelector("#custom select[name=opponent]");
  if (e.target.value !== "striker" && agents.includes("bis")) sel.value = "bis";
  if (e.target.value === "striker" && agents.includes("hag")) sel.value = "hag";
});

api
  .agents()
  .then((a) => {
    agents = Array.isArray(a) ? a : [];
    fillAgents();
  })
  .catch((e) => showError("custom-error", `cannot list agents: ${e.message}`));
fillTemplates().catch((e) => showError("custom-error", `cannot list templates: ${e.message}`));
refresh().then(listen);
