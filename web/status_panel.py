"""The viewer's status panel: what a session shows of its match, in the pages' words."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from web.session import ViewerSession


@dataclass
class Status:
    match_id: str | None = None
    label: str = ""
    connection: str = "idle"
    detail: str = ""
    trial: int = 0  # 0-based, as on the wire; shown from 1
    trials: int = 0
    time_left_s: float | None = None
    results: list[dict[str, Any]] = field(default_factory=list)
    last_outcome: str = ""
    end_reason: str | None = None


def outcome_words(detail: dict[str, Any]) -> str:
    """The referee's outcome and reason in the browser pages' words (web/static/js/words.js)."""
    outcome, reason = str(detail.get("outcome", "?")), str(detail.get("reason", ""))
    if outcome == "goal":
        return "goal"
    if outcome == "saved":
        return "saved"
    if outcome == "timeout":
        return "time up"
    if outcome == "conceded":  # the referee's "the striker conceded"
        who = reason.removeprefix("the ").removesuffix(" conceded")
        return f"given up by the {who}" if who in ("striker", "keeper") else "given up"
    if outcome == "missed":
        why = {
            "ball out of play": "wide",
            "ball at rest before the line": "stopped short",
            "ball still rolling at the settle limit": "stopped short",
            "ball in the goal without a kick": "no kick",
            "ball out before the kick": "out before the kick",
        }.get(reason)
        return f"missed: {why}" if why else "missed"
    return outcome


def end_reason_words(reason: str | None) -> str:
    r = (reason or "").strip()
    if r in ("", "ended"):
        return "the match is over"
    if r == "set complete":
        return "all trials played"
    if r == "ended by admin":
        return "an operator ended it"
    if r.startswith("error:") or r == "server error":
        return f"the match failed ({r})"
    return r


def status_markdown(s: ViewerSession) -> str:
    st, pb = s.status, s.playback
    goals = sum(1 for r in st.results if r.get("outcome") == "goal")
    name = st.match_id or "no match"
    if st.label:
        name += f" · {st.label[:40]}"
    state = "playing" if pb.playing else "paused"
    pin = " · pinned" if pb.pinned else ""
    lines = [f"**{name}** · {pb.mode} · {state} · speed {pb.speed:g}x{pin}"]
    n = len(pb.timeline.frames)
    if pb.mode == "replay" and n:
        lines.append(
            f"trial {st.trial + 1} of {st.trials or '?'} · t = {pb.timeline.frames[pb.index].t:.2f}"
            f" / {pb.timeline.duration_s:.2f} s · tick {pb.timeline.frames[pb.index].tick}"
        )
    elif pb.mode == "live":
        left = "-" if st.time_left_s is None else f"{float(st.time_left_s):.1f} s"
        shown = f" · t = {pb.timeline.frames[pb.index].t:.2f} s" if n else ""
        lines.append(
            f"trial {st.trial + 1} of {st.trials or '?'}{shown} · time left {left} · "
            f"{goals} {'goal' if goals == 1 else 'goals'} in {len(st.results)}"
        )
        rtt = s.sub.rtt_s if s.sub else None
        lines.append(
            f"connection: {st.connection}" + (f" · rtt {rtt * 1000:.0f} ms" if rtt else "")
        )
    if st.last_outcome:
        lines.append(f"last: {st.last_outcome}")
    if st.end_reason:
        lines.append(f"ended: {end_reason_words(st.end_reason)}")
    if st.detail and st.connection not in ("connected", "ended"):
        lines.append(f"_{st.detail[:160]}_")
    return "  \n".join(lines)
