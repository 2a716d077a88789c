"""A match's trial config from its create request: the sensing of each seat, declared once.

An agent that declares ``wants_full_visibility`` gets exact sensing, in a seat
the server plays or a ``remote_agent`` seat naming it, as the in-process runner
(``tournament/sets.py``) gives it, so lockstep over the network equals in-process.
"""

from __future__ import annotations

import dataclasses
import functools

from agents import registry
from arena_core.protocol import MatchCreate, SeatKind, SeatSpec
from arena_core.types import SensingConfig, TrialConfig


@functools.lru_cache(maxsize=256)
def agent_wants_full_visibility(name: str) -> bool:
    """Whether the agent ``name`` (``NAME[:VARIANT]``) declares ``wants_full_visibility``.

    The in-process runner (``tournament/sets.py``) gives such an agent
    exact sensing; the server does the same for a seat it plays or a
    ``remote_agent`` seat naming it, so lockstep over the network equals
    in-process. A remote seat's name is only a label: an unknown one is False.
    """
    try:
        agent = registry.make_agent(name)
    except Exception:  # a label that names no agent, or a variant its factory refuses
        return False
    return bool(getattr(agent, "wants_full_visibility", False))


def _seat_full_visibility(seat: SeatSpec) -> bool:
    if seat.kind is SeatKind.HUMAN or seat.agent is None:
        return False
    return agent_wants_full_visibility(seat.agent)


def trial_config_for(spec: MatchCreate) -> TrialConfig:
    """The core's config of a match: its sensing for both robots, exact for an agent asking."""
    base = TrialConfig()
    delay, full = spec.sensing.opponent_delay_s, spec.sensing.full_visibility

    def sensing(cfg: SensingConfig, seat: SeatSpec) -> SensingConfig:
        exact = full or _seat_full_visibility(seat)
        return dataclasses.replace(cfg, opponent_delay_s=delay, full_visibility=exact)

    cfg = dataclasses.replace(
        base,
        time_limit_s=spec.time_limit_s,
        striker_sensing=sensing(base.striker_sensing, spec.striker),
        keeper_sensing=sensing(base.keeper_sensing, spec.keeper),
    )
    cfg.validate()
    return cfg
