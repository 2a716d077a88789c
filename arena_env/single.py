"""Single-agent Gymnasium environments: the learner in one seat, an agent in the other.

``gymnasium.make("ShapingArena/Keeper-v0", opponent="feint")`` plays a keeper
against the feint striker; ``ShapingArena/Striker-v0`` a striker against
``opponent`` (default ``hag``). The opponent is any agent of the registry (or a
policy, ``module.path:function``), reset at every seeded ``reset`` as
``arena play`` resets it at the start of a set, told each trial's start and
outcome, and given exact sensing when it asks for it (the strategic keeper), as
in a tournament. Observations, actions, seeds and rewards: as the ParallelEnv's.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.policy import action_from_vector, observation_vector
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.rollout import agent_seed
from arena_core.tick import needs_of
from arena_core.types import Role, TrialConfig
from arena_env.episode import Episode, render_fps, trial_config
from arena_env.parallel import RENDER_MODES, action_space, observation_space
from arena_env.render import Renderer


class PenaltyEnv(gym.Env[np.ndarray, np.ndarray]):
    role: ClassVar[Role]
    default_opponent: ClassVar[str]
    metadata = {"render_modes": RENDER_MODES, "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        opponent: str | None = None,
        render_mode: str | None = None,
        config: TrialConfig | None = None,
        full_visibility: bool = False,
        time_limit_s: float | None = None,
        shaping: float = 0.0,
        ticks_per_step: int = 1,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, not {render_mode!r}")
        self.render_mode = render_mode
        self.opponent_name = opponent or self.default_opponent
        self.opponent: Agent = make_agent(self.opponent_name, self.role.other, policies=True)
        full = {  # the opponent's sensing is what its seat_needs ask, as in a tournament
            self.role: full_visibility,
            self.role.other: needs_of(self.opponent).full_visibility,
        }
        cfg = trial_config(config, full, time_limit_s)
        self.episode = Episode(cfg, geometry, shaping, ticks_per_step)
        # one frame a step: a recording plays at the speed of the game
        self.metadata = {**self.metadata, "render_fps": render_fps(cfg, ticks_per_step)}
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._sign = 1.0 if self.role is Role.STRIKER else -1.0
        self._mine = 0 if self.role is Role.STRIKER else 1
        self._renderer = Renderer(render_mode)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        ep = self.episode
        if ep.begin(seed):
            assert ep.set_seed is not None
            other = self.role.other
            self.opponent.reset(ep.geometry, other, agent_seed(ep.set_seed, other))
        self.opponent.start_trial(ep.index)
        assert ep.trial is not None
        obs = observation_vector(ep.trial.observations()[self._mine])
        if self.render_mode == "human":
            self.render()
        return obs, ep.info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ep = self.episode
        trial = ep.trial
        if trial is None or trial.referee.outcome is not None:
            raise RuntimeError("the trial is over: call reset()")
        mine = action_from_vector(action, self.role)
        opponent, referee = self.opponent, trial.referee
        striker, keeper = (mine, opponent) if self._mine == 0 else (opponent, mine)
        r = 0.0
        for _ in range(ep.ticks_per_step):
            r += ep.step(striker, keeper)  # the opponent acts on its observation of the tick
            if referee.outcome is not None:
                self.opponent.end_trial(referee.outcome)
                break
        terminated, truncated = ep.ended()
        obs = observation_vector(trial.observations()[self._mine])
        if self.render_mode == "human":
            self.render()
        return obs, self._sign * r, terminated, truncated, ep.info()

    def render(self) -> np.ndarray | None:
        return self._renderer.render(self.episode)

    def close(self) -> None:
        self._renderer.close()

    @property
    def trial(self) -> Any:
        """The core's ``PenaltyTrial`` of this episode (its ``trace``, ``state()``)."""
        return self.episode.trial


class StrikerEnv(PenaltyEnv):
    role = Role.STRIKER
    default_opponent = "hag"


class KeeperEnv(PenaltyEnv):
    role = Role.KEEPER
    default_opponent = "feint"
