// What a person reads: outcomes, end reasons, counts and trial numbers in plain words.
//
// The protocol keeps its codes (outcome "missed" with the referee's reason,
// end_reason "set complete", 0-based trial indices); these turn them into the
// words the pages show. Trial numbers a person reads start at 1.

/** Number a person reads for a 0-based trial index. */
export const trialNumber = (index) => Number(index) + 1;

/** "1 goal", "2 goals". */
export function count(n, one, many = `${one}s`) {
  return `${n} ${n === 1 ? one : many}`;
}

// The referee's reasons (arena_core/referee.py) for a ball that did not score.
const MISSED = {
  "ball out of play": "wide",
  "ball out before the kick": "ball out before the kick",
  "ball at rest before the line": "stopped short",
  "ball still rolling at the settle limit": "stopped short",
  "ball in the goal without a kick": "no kick",
};

/** Short words for an outcome, e.g. "Goal!", "Saved", "Missed: wide", "Time up". */
export function outcomeText(outcome, reason = "") {
  if (outcome === "goal") return "Goal!";
  if (outcome === "saved") return "Saved";
  if (outcome === "timeout") return "Time up";
  if (outcome === "conceded") {
    const who = /^the (striker|keeper) conceded$/.exec(reason);
    return who ? `Given up by the ${who[1]}` : "Given up";
  }
  if (outcome === "missed") {
    const why = MISSED[reason];
    return why ? `Missed: ${why}` : "Missed";
  }
  return String(outcome || "?");
}

/**
 * What an outcome means for the person playing ``role``: "good", "bad" or "neutral"
 * (spectators side with the striker). The striker wants a goal; anything else is bad.
 * The keeper: a goal against is bad, a save (the keeper touched the kicked ball) good; a
 * miss, a timeout or a trial the striker gave up is no goal but no stop either (neutral);
 * a trial the keeper gave up is bad. ``reason`` is the referee's (arena_core/referee.py).
 */
export function verdict(role, outcome, reason = "") {
  if (role !== "keeper") return outcome === "goal" ? "good" : "bad";
  if (outcome === "goal") return "bad";
  if (outcome === "saved") return "good";
  if (outcome === "conceded" && reason === "the keeper conceded") return "bad";
  return "neutral";
}

/** Whether the outcome is good for the person playing ``role`` (see ``verdict``). */
export function goodFor(role, outcome, reason = "") {
  return verdict(role, outcome, reason) === "good";
}

/** A match's end_reason (MatchInfo.end_reason, match_end's detail.reason) in a sentence. */
export function endReasonText(reason) {
  const r = String(reason || "").trim();
  if (!r || r === "ended") return "The match is over.";
  if (r === "set complete") return "All trials played.";
  if (r === "server stopped") return "The server was stopped.";
  if (r === "ended by admin") return "An operator ended the match.";
  if (r === "the match is over") return "The match is over.";
  const abandoned = /^abandoned: (striker|keeper) seat empty past the (.+) grace$/.exec(r);
  if (abandoned) {
    return `Abandoned: the ${abandoned[1]}'s seat was empty for longer than the ${abandoned[2]} grace period (no trial in play was kept).`;
  }
  if (r.startsWith("error:") || r === "server error") {
    const what = r.startsWith("error:") ? r.slice(6).trim() : "an error on the server";
    return `The match failed: ${what}.`;
  }
  return `${r[0].toUpperCase()}${r.slice(1)}.`;
}

/** True when the match did not end as planned (the end screen says it failed). */
export function failed(reason) {
  const r = String(reason || "");
  return r.startsWith("error:") || r === "server error";
}

/**
 * "3 goals in 5 trials" for a striker; "2 saves, 1 goal against in 5 trials" for a keeper:
 * only a save (the keeper touched the kicked ball) counts as a stop, not a miss, a
 * timeout or a trial given up.
 */
export function scoreText(results, role) {
  const goals = results.filter((r) => r.outcome === "goal").length;
  const n = count(results.length, "trial");
  if (role === "keeper") {
    const saves = results.filter((r) => r.outcome === "saved").length;
    return `${count(saves, "save")}, ${count(goals, "goal")} against in ${n}`;
  }
  return `${count(goals, "goal")} in ${n}`;
}

/**
 * A word on the opponent for a player of ``role`` in ``match`` (MatchInfo), or "".
 * What a keeper faces against the BIS striker (docs/bis.md, "The target test"): it
 * feints to draw the keeper aside and shoots once it judges that the keeper cannot
 * reach the shot; a keeper who stands still is shot past, and as the time limit nears
 * it takes its best shot. Not on the study page: there the participants' own
 * behaviour is what is measured.
 */
export function opponentHint(role, match) {
  const striker = match && match.seats && match.seats.striker;
  if (role !== "keeper" || !striker || striker.kind !== "agent") return "";
  if (String(striker.agent || "").split(":")[0] !== "bis") return "";
  return "The BIS striker feints to draw you aside and shoots when it judges you cannot reach the ball: standing still does not stop it.";
}
