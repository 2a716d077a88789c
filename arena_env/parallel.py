"""The penalty trial as a PettingZoo ``ParallelEnv``: a striker and a keeper acting at once.

``PenaltyParallelEnv()`` has agents ``striker`` and ``keeper``. Each observes what
its robot senses in a match (``agents/policy.py``: 13 numbers, the server's
sensing with its noise and 0.2 s delay, or exact with ``full_visibility``) and
acts with ``[dx, dy, dtheta, command]`` (command: the striker kicks at > 0.5; the
keeper dives to its left at > 0.5, to its right at < -0.5). Seeds, rewards,
terminations and truncations: ``arena_env/episode.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from agents.policy import OBS_HIGH, OBS_LOW, action_from_vector, observation_vector
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.types import Role, TrialConfig
from arena_env.episode import Episode, render_fps, trial_config
from arena_env.render import TopView, ViserView

AGENTS = ("striker", "keeper")
RENDER_MODES = ["rgb_array", "human"]


def observation_space() -> spaces.Box:
    return spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float64)


def action_space() -> spaces.Box:
    # float64: the core's actions are Python floats, so a trace replays bit for bit
    return spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float64)


class PenaltyParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    metadata = {  # noqa: RUF012 (PettingZoo reads it as a class attribute)
        "name": "shaping_arena_penalty_v0",
        "render_modes": RENDER_MODES,
        "render_fps": 50,
        "is_parallelizable": True,
    }

    def __init__(
        self,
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
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        cfg = trial_config(config, full_visibility, time_limit_s)
        self.episode = Episode(cfg, geometry, shaping, ticks_per_step)  # checks ticks_per_step
        self.metadata = {**self.metadata, "render_fps": render_fps(cfg, ticks_per_step)}
        self._spaces = {a: (observation_space(), action_space()) for a in AGENTS}
        self._top: TopView | None = None
        self._viser: ViserView | None = None

    # The same space object at every call (PettingZoo's checker asks: seeding works on it).
    def observation_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][1]

    def _observe(self) -> dict[str, np.ndarray]:
        assert self.episode.trial is not None
        so, ko = self.episode.trial.observations()
        return {"striker": observation_vector(so), "keeper": observation_vector(ko)}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self.episode.begin(seed)
        self.agents = list(AGENTS)
        info = self.episode.info()
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, {a: dict(info) for a in AGENTS}

    def step(self, actions: dict[str, Any]) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:  # fmt: skip
        if not self.agents:
            raise RuntimeError("the trial is over: call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        sa = action_from_vector(actions["striker"], Role.STRIKER)
        ka = action_from_vector(actions["keeper"], Role.KEEPER)
        ep = self.episode
        r = 0.0
        for _ in range(ep.ticks_per_step):
            r += ep.step(sa, ka)
            if ep.outcome is not None:
                break
        terminated, truncated = ep.ended()
        info = self.episode.info()
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (
            obs,
            {"striker": r, "keeper": -r},
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            {a: dict(info) for a in agents},
        )

    def render(self) -> np.ndarray | None:
        trial = self.episode.trial
        if trial is None or self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":
            if self._top is None:
                self._top = TopView(self.episode.geometry)
            return self._top.draw(trial.state())
        if self._viser is None:
            self._viser = ViserView(self.episode.geometry, 1.0 / self.episode.config.control_dt)
        self._viser.show(trial.state())
        return None

    def close(self) -> None:
        if self._viser is not None:
            self._viser.close()
            self._viser = None

    @property
    def trial(self) -> Any:
        """The core's ``PenaltyTrial`` of this episode (its ``trace``, ``state()``)."""
        return self.episode.trial


def parallel_env(**kwargs: Any) -> PenaltyParallelEnv:
    """PettingZoo's conventional constructor name."""
    return PenaltyParallelEnv(**kwargs)
