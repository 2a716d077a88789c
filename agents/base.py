"""The agents' base class: one object plays in-process and over the network.

``Agent`` implements ``arena_core.tick.Player``, the player interface (stated there
once), with defaults: ``reset(geometry, role, seed)`` at the start of a set (an agent
forgets what it learned; a role it cannot play is a ValueError), then per trial
``start_trial(index)``, ``act(obs)`` once per control tick, ``end_trial(outcome)``.
``annotation()`` may return the agent's current beliefs (a JSON-able dict) after
``act``; the runner stores it in the trace and the server forwards it to spectators.
Agents see the world only through ``Observation`` and the ``FieldGeometry``.
"""

from __future__ import annotations

import numpy as np

from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.tick import NO_NEEDS, Player, SeatNeeds
from arena_core.types import NEUTRAL, Action, Observation, Outcome, Role


class Agent(Player):
    name: str = "agent"
    roles: tuple[Role, ...] = (Role.STRIKER, Role.KEEPER)
    # What the agent asks of its seat (exact sensing, say), declared once here on its
    # class; every runner reads it with arena_core.tick.needs_of or registry.seat_needs.
    seat_needs: SeatNeeds = NO_NEEDS

    def __init__(self) -> None:
        self.geometry: FieldGeometry = DEFAULT_GEOMETRY
        self.role: Role = self.roles[0]
        self.rng: np.random.Generator = np.random.default_rng(0)

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        if role not in self.roles:
            raise ValueError(f"agent {self.name!r} cannot play {role.value}")
        self.geometry = geometry
        self.role = role
        self.rng = np.random.default_rng(seed)

    def start_trial(self, index: int) -> None:
        """Called before the first ``act`` of a trial."""

    def act(self, obs: Observation) -> Action:
        return NEUTRAL

    def end_trial(self, outcome: Outcome) -> None:
        """Called once the referee has given the trial's outcome."""

    def annotation(self) -> dict[str, object] | None:
        return None
