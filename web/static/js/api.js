// The server's REST API (docs/protocol.md, section 2), as small async functions.
// Every failure becomes an Error whose message is the server's one-line `detail`.
// On a server with an admin token (arena serve --lan) the operator logs in once at
// /operator.html; the browser then sends its cookie (same origin) with every call.

// A failure to reach the server (no answer, or a gateway's 502-504): worth a retry, unlike
// an answer that refuses the call. Every other failure is an Error with `status`.
export class Unreachable extends Error {}

export async function call(method, path, body) {
  const opts = { method, headers: {}, credentials: "same-origin" };
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  let r;
  try {
    r = await fetch(path, opts);
  } catch (e) {
    throw new Unreachable(`cannot reach the server (${e.message})`);
  }
  if (r.status >= 502 && r.status <= 504) throw new Unreachable(`the server answers ${r.status}`);
  const text = await r.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null;
  }
  if (!r.ok) {
    let detail = data && data.detail !== undefined ? data.detail : text || r.statusText;
    if (Array.isArray(detail)) detail = detail.map((d) => `${(d.loc || []).join(".")}: ${d.msg}`).join("; ");
    if (r.status === 401 && !path.startsWith("/api/operator")) detail = `${detail} (${operatorHint()})`;
    const err = new Error(`${r.status}: ${detail}`);
    err.status = r.status;
    throw err;
  }
  return data;
}

export const api = {
  health: () => call("GET", "/api/health"),
  agents: () => call("GET", "/api/agents"),
  matches: () => call("GET", "/api/matches"),
  match: (id) => call("GET", `/api/matches/${encodeURIComponent(id)}`),
  createMatch: (spec) => call("POST", "/api/matches", spec),
  claimSeat: (id, role) => call("POST", `/api/matches/${encodeURIComponent(id)}/seats/${role}`),
  trials: (id) => call("GET", `/api/matches/${encodeURIComponent(id)}/trials`),
  demonstrations: (participant) =>
    call("GET", `/api/demonstrations?participant=${encodeURIComponent(participant)}`),
  operator: () => call("GET", "/api/operator"),
  login: (token) => call("POST", "/api/operator/login", { token }),
  logout: () => call("POST", "/api/operator/logout"),
};

export function operatorUrl() {
  return `/operator.html?next=${encodeURIComponent(location.pathname + location.search)}`;
}

function operatorHint() {
  return `the operator logs in at ${operatorUrl()}`;
}

// Seat tokens stay out of URLs (history, logs): they go in sessionStorage,
// keyed by match and role, so a reload of the play page resumes the seat.
export function saveToken(matchId, role, token) {
  sessionStorage.setItem(`arena:${matchId}:${role}`, token);
}

export function loadToken(matchId, role) {
  return sessionStorage.getItem(`arena:${matchId}:${role}`);
}

export function playUrl(matchId, role) {
  return `/play.html?match=${encodeURIComponent(matchId)}&role=${role}`;
}

/** Create a match and, for a human seat, keep its token; returns [match, playUrl]. */
export async function startMatch(spec, humanRole) {
  const m = await api.createMatch(spec);
  if (humanRole && humanRole !== "spectator") {
    const token = m.seats[humanRole] && m.seats[humanRole].token;
    if (!token) throw new Error(`the server gave no token for the ${humanRole} seat`);
    saveToken(m.id, humanRole, token);
  }
  return [m, playUrl(m.id, humanRole || "spectator")];
}
