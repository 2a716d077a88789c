// Study mode, the paper's human experiments: participant code, a schedule of
// blocks (one match each), an instruction screen per block, then the
// participant's stored demonstrations.

import { api, loadToken, startMatch } from "./api.js";
import { Game, keyHelpTable } from "./game.js";
import { endReasonText, outcomeText, trialNumber } from "./words.js";

const BLOCKS = {
  striker: { role: "striker", striker: { kind: "human" }, keeper: { kind: "agent", agent: "hag" }, against: "the HAG goalkeeper" },
  keeper: { role: "keeper", striker: { kind: "agent", agent: "bis" }, keeper: { kind: "human" }, against: "the BIS striker" },
};
const SCHEDULES = { "striker-hag": ["striker"], "keeper-bis": ["keeper"], both: ["striker", "keeper"] };

const INSTRUCTIONS = {
  striker: [
    "You control the blue striker robot, seen from above. The ball is just in front of you.",
    "Score past the red goalkeeper. You have one kick per trial: walk so the ball is at your feet, face where you want it to go, and kick.",
    "You may walk and turn as much as you like before kicking, within the time limit. Try to make the keeper move the wrong way.",
    "Each trial ends with a goal, a save, a miss or when the time runs out. Then the next one starts by itself.",
  ],
  keeper: [
    "You control the red goalkeeper, seen from behind your goal (your goal is at the bottom of the screen).",
    "Stop the striker's kick. You can walk along your line and dive once per trial, to your left or right.",
    "A dive cannot be undone: once down you stay down. Dive too early and the striker can shoot the other way.",
    "Each trial ends with a goal, a save, a miss or when the time runs out. Then the next one starts by itself.",
  ],
};

const state = { participant: "", blocks: [], index: 0, trials: 5, timeLimit: 60, matches: [], schedule: "", failures: [] };
const CARDS = ["setup", "instructions", "failed", "results"];
const HOLD_MS = 1500; // the last outcome stays on the field this long before the next card

const $ = (id) => document.getElementById(id);
/** Only the card of the current step is shown (or the game, during a block). */
function show(id) {
  for (const s of CARDS) $(s).hidden = s !== id;
  $("setup-main").hidden = id === "game";
  $("game").hidden = id !== "game";
  document.body.classList.toggle("in-game", id === "game");
}

function progress() {
  $("progress").textContent = `participant ${state.participant} · block ${state.index + 1} of ${state.blocks.length}`;
}

function instructions() {
  const b = BLOCKS[state.blocks[state.index]];
  const who = b.role === "keeper" ? "goalkeeper" : "striker";
  $("instr-title").textContent = `Block ${state.index + 1}: you play the ${who} against ${b.against} (${state.trials} trials)`;
  $("instr-text").replaceChildren(
    ...INSTRUCTIONS[b.role].map((t) => {
      const li = document.createElement("li");
      li.textContent = t;
      return li;
    }),
  );
  $("instr-keys").replaceChildren(keyHelpTable(b.role));
  progress();
  show("instructions");
}

async function runBlock() {
  const b = BLOCKS[state.blocks[state.index]];
  const spec = {
    trials: state.trials,
    time_limit_s: state.timeLimit,
    clock: "realtime",
    striker: b.striker,
    keeper: b.keeper,
    label: `study ${state.participant} block ${state.index + 1}`,
    study: {
      participant: state.participant,
      schedule: state.blocks.map((k) => ({ role: BLOCKS[k].role, against: BLOCKS[k].striker.agent || BLOCKS[k].keeper.agent, trials: state.trials })),
      condition: state.schedule,
      notes: `block ${state.index + 1} of ${state.blocks.length}`,
    },
  };
  let match;
  try {
    [match] = await startMatch(spec, b.role);
  } catch (e) {
    $("instr-title").textContent = `Cannot start the block: ${e.message}`;
    return;
  }
  state.matches.push(match.id);
  const root = $("game");
  root.querySelector("[data-hud=role]").textContent = b.role;
  root.querySelector("[data-hud=keys]").replaceChildren(keyHelpTable(b.role));
  show("game");
  const game = new Game(root, { matchId: match.id, role: b.role, token: loadToken(match.id, b.role) });
  window.arena = { game, study: state };
  game.addEventListener("end", (e) => {
    const { reason } = e.detail;
    setTimeout(() => {
      game.stop();
      if (reason !== "set complete") return blockFailed(reason);
      nextBlock();
    }, HOLD_MS);
  });
  game.start();
}

function nextBlock() {
  state.index += 1;
  if (state.index < state.blocks.length) instructions();
  else results();
}

/** A block that ended early (the server failed or stopped, an operator ended it): say why. */
function blockFailed(reason) {
  state.failures.push({ block: state.index + 1, reason });
  $("failed-title").textContent = `Block ${state.index + 1} did not finish`;
  $("failed-reason").textContent = endReasonText(reason);
  $("failed-next").textContent = state.index + 1 < state.blocks.length ? "Go on with the next block" : "Go on to the results";
  progress();
  show("failed");
}

async function results() {
  show("results");
  $("progress").textContent = `participant ${state.participant} · done`;
  // The title and the failed blocks first: they need no request, and must show even if
  // the stored demonstrations cannot be read.
  const fails = state.failures.map((f) => `block ${f.block} did not finish (${endReasonText(f.reason)})`);
  $("results-title").textContent = fails.length ? "Session over" : "Thank you!";
  $("results-failures").textContent = fails.length ? `Note: ${fails.join("; ")}` : "";
  $("results-failures").hidden = !fails.length;
  let demos = [];
  try {
    demos = await api.demonstrations(state.participant);
  } catch (e) {
    $("results-summary").textContent = `Cannot read the stored demonstrations: ${e.message}`;
    return;
  }
  demos = demos.filter((d) => state.matches.includes(d.match_id));
  const mine = (role) => demos.filter((d) => d.role === role);
  const parts = [];
  if (mine("striker").length) parts.push(`as striker: ${mine("striker").filter((d) => d.outcome === "goal").length} goals in ${mine("striker").length} trials`);
  if (mine("keeper").length) parts.push(`as goalkeeper: ${mine("keeper").filter((d) => d.outcome !== "goal").length} stops in ${mine("keeper").length} trials`);
  $("results-summary").textContent = `Participant ${state.participant}: ${parts.join("; ") || "no trials were recorded"}.`;
  $("results-table").querySelector("tbody").replaceChildren(
    ...demos.map((d) => {
      const tr = document.createElement("tr");
      tr.dataset.outcome = d.outcome;
      const setBy = d.source === "manual" ? "the experimenter" : "the outcome";
      const row = [d.match_id, trialNumber(d.trial), d.role, outcomeText(d.outcome), d.successful ? "successful" : "not successful", setBy];
      for (const v of row) {
        const c = document.createElement("td");
        c.textContent = String(v);
        tr.append(c);
      }
      return tr;
    }),
  );
}

$("setup-form").addEventListener("submit", (e) => {
  e.preventDefault();
  const f = new FormData(e.target);
  state.participant = String(f.get("participant")).trim();
  state.schedule = String(f.get("schedule"));
  state.blocks = SCHEDULES[state.schedule];
  state.trials = Number(f.get("trials"));
  state.timeLimit = Number(f.get("time_limit_s"));
  state.index = 0;
  state.matches = [];
  state.failures = [];
  instructions();
});
$("begin").addEventListener("click", () => runBlock());
$("failed-retry").addEventListener("click", () => instructions());
$("failed-next").addEventListener("click", () => nextBlock());
$("failed-end").addEventListener("click", () => results());
