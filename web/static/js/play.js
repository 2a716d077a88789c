// The play page: ?match=ID&role=striker|keeper|spectator[&deadzone=0.2].
// The seat token comes from sessionStorage (put there by the lobby), or from
// the URL fragment #token=... (then moved to sessionStorage and removed).

import { loadToken, saveToken } from "./api.js";
import { Game, keyHelpTable } from "./game.js";
import { DEFAULT_DEAD_ZONE } from "./input.js";

const params = new URLSearchParams(location.search);
const matchId = params.get("match");
const role = params.get("role") || "spectator";
const psi = Number(params.get("deadzone") ?? DEFAULT_DEAD_ZONE);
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

root.querySelector("[data-hud=role]").textContent = role;
root.querySelector("[data-hud=psi]").textContent = Number.isFinite(psi) ? psi.toFixed(2) : "?";
if (role !== "spectator") root.querySelector("[data-hud=keys]").append(keyHelpTable(role));
else root.querySelector("[data-hud=keys]").textContent = "Watching: no controls.";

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
  game.start();
}
