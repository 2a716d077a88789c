"""A match's trial config from its create request: the sensing of each seat.

What a seat's agent needs (exact sensing, say) is declared once, by the agent's
class (``seat_needs``), read by name with ``agents.registry.seat_needs``, in a
seat the server plays or a ``remote_agent`` seat naming it; ``arena_core.tick.
trial_config`` turns it into sensing, as for the in-process runner
(``tournament/sets.py``), so lockstep over the network equals in-process.
"""

from __future__ import annotations

from agents import registry
from arena_core.protocol import MatchCreate, SeatKind, SeatSpec
from arena_core.tick import NO_NEEDS, SeatNeeds, trial_config
from arena_core.types import TrialConfig


def seat_needs(seat: SeatSpec) -> SeatNeeds:
    """A seat's needs: its agent's, by name (a remote seat's name is only a label)."""
    if seat.kind is SeatKind.HUMAN or seat.agent is None:
        return NO_NEEDS
    return registry.seat_needs(seat.agent)


def trial_config_for(spec: MatchCreate) -> TrialConfig:
    """The core's config of a match: its sensing for both robots, exact for an agent asking."""
    return trial_config(
        seat_needs(spec.striker),
        seat_needs(spec.keeper),
        opponent_delay_s=spec.sensing.opponent_delay_s,
        full_visibility=spec.sensing.full_visibility,
        time_limit_s=spec.time_limit_s,
    )
