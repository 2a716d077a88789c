// The play page: ?match=ID&role=striker|keeper|spectator[&deadzone=0.3].
// The seat token comes from sessionStorage (put there by the lobby), or from
// the URL fragment #token=... (then moved to sessionStorage and removed).
// When the match is over an end screen shows the set's results, why it ended,
// and "Play again" (the same match, next seed) / "Back to the lobby".

import { loadToken, playUrl, saveToken, startMatch } from "./api.js";
import { Game, keyHelpTable } from "./game.js";
import { DEFAULT_DEAD_ZONE } from "./input.js";
import { endReasonText, failed, scoreText } from "./words.js";

const params = new URLSearchParams(location.search);
const matchId = params.get("match");
const role = params.get("role") || "spectator";
const psi = Number(params.get("deadzone") ?? DEFAULT_DEAD_ZONE);
const OUTCOME_HOLD_MS = 1500;
const root = document.body; // the HUD spans the header and the side panel

const frag = new URLSearchParams(location.hash.slice(1));
if (frag.get("token") && matchId) {
  saveToken(matchId, role, frag.get("token"));
  history.replaceState(null, "", location.pathname + location.search);
}

function fail(text) {
  const b = root.querySelector("[data-hud=banner]");
  b.textContent = text;
  b.dataset.kind = "error";
  b.hidden = false;
}

/** The spec of a match like ``m`` (MatchInfo), with the next seed: what "Play again" creates. */
export function againSpec(m) {
  const seat = (s) => (s.kind === "human" ? { kind: "human" } : { kind: s.kind, agent: s.agent });
  return {
    trials: m.trials,
    clock: m.clock,
    seed: (m.seed + 1) % 2 ** 32,
    time_limit_s: m.time_limit_s,
    sensing: m.sensing,
    striker: seat(m.seats.striker),
    keeper: seat(m.seats.keeper),
    label: m.label || "",
  };
}

function endScreen(game, { reason, results, nextMatch, match }) {
  const box = root.querySelector("[data-hud=end]");
  const q = (k) => box.querySelector(`[data-end=${k}]`);
  const complete = reason === "set complete";
  q("title").textContent = failed(reason) ? "The match failed" : complete ? "Set over" : "Match over";
  q("reason").textContent = endReasonText(reason);
  q("reason").className = failed(reason) ? "error" : "muted";
  q("summary").textContent = results.length ? (role === "spectator" ? scoreText(results, "striker") : `You: ${scoreText(results, role)}`) : "No trial was played.";
  q("results").replaceChildren(...results.map((r) => game.resultItem(r)));
  const again = q("again");
  again.hidden = role === "spectator" || !match;
  again.onclick = async () => {
    again.disabled = true;
    try {
      const [, url] = await startMatch(againSpec(match), role);
      location.href = url;
    } catch (e) {
      q("error").textContent = `cannot start a new match: ${e.message}`;
      q("error").hidden = false;
      again.disabled = false;
    }
  };
  if (nextMatch) {
    q("next").href = playUrl(nextMatch, "spectator");
    q("next").hidden = role !== "spectator";
  }
  box.hidden = false;
  if (!again.hidden) again.focus();
}

root.querySelector("[data-hud=role]").textContent = role;
root.querySelector("[data-hud=psi]").textContent = Number.isFinite(psi) ? psi.toFixed(2) : "?";
if (role !== "spectator") {
  root.querySelector("[data-hud=keys]").append(keyHelpTable(role));
  root.querySelector(".keys-box").open = window.innerHeight >= 900; // room to spare: show the keys
} else root.querySelector("[data-hud=keys]").textContent = "Watching: no controls.";

if (!matchId) {
  fail("No match given: start one from the lobby.");
} else if (!["striker", "keeper", "spectator"].includes(role)) {
  fail(`Unknown role ${role}`);
} else if (role !== "spectator" && !loadToken(matchId, role)) {
  fail("This browser has no token for that seat: take the seat from the lobby.");
} else if (!(psi >= 0 && psi < 1)) {
  fail("deadzone must be in [0, 1)");
} else {
  const game = new Game(root, { matchId, role, token: loadToken(matchId, role), deadZone: psi });
  window.arena = { game }; // for the browser tests and for curious people
  // The last trial's outcome stays on the field a moment before the end screen covers it.
  game.addEventListener("end", (e) => {
    const since = game.lastOutcome ? performance.now() - game.lastOutcome.at : Infinity;
    setTimeout(() => endScreen(game, e.detail), Math.max(0, OUTCOME_HOLD_MS - since));
  });
  game.start();
}
