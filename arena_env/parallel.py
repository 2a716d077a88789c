"""The penalty trial as a PettingZoo ``ParallelEnv``: a striker and a keeper acting at once.

``PenaltyParallelEnv()`` has agents ``striker`` and ``keeper``. Each observes what
its robot senses in a match (``agents/policy.py``: 13 numbers, the server's
sensing with its noise and 0.2 s delay, or exact with ``full_visibility``) and
acts with ``[dx, dy, dtheta, command]`` (command: the striker kicks at > 0.5; the
keeper dives to its left at > 0.5, to its right at < -0.5). Seeds, rewards,
terminations and truncations: ``arena_env/episode.py``.

``state()``: the global state for a centralised critic (MAPPO and the like), the
true world of the core's ``PenaltyTrial.state()``, without sensing noise or
delay, 13 float64 numbers in the field frame (``arena_core/geometry.py``: origin
at the field's centre, x towards the goal the striker attacks, y to its left;
metres, seconds, radians):
  0-2   striker x, y, theta      3-5   keeper x, y, theta
  6-7   ball x, y                8-9   ball vx, vy
  10    ball struck (0 or 1)     11    keeper's dive (+1 its left, -1 its right, 0 none)
  12    t (s)
``state_space`` bounds it as the observation Box bounds an observation.

``max_cycles`` (PettingZoo's name): the steps after which every agent is truncated;
by default ``max_episode_steps``, the most an episode can last, so it never cuts a
trial. A truncation by ``max_cycles`` leaves the trial without an outcome.
``env(**kwargs)`` is the AEC form (``pettingzoo.utils.parallel_to_aec``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from agents.policy import OBS_HIGH, OBS_LOW, action_from_vector, observation_vector
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.types import Role, TrialConfig, WorldState
from arena_env.episode import Episode, max_episode_steps, render_fps, trial_config
from arena_env.render import Renderer

AGENTS = ("striker", "keeper")
RENDER_MODES = ["rgb_array", "human"]
STATE_FIELDS = (
    *("striker_x", "striker_y", "striker_theta", "keeper_x", "keeper_y", "keeper_theta"),
    *("ball_x", "ball_y", "ball_vx", "ball_vy", "ball_struck", "keeper_dive", "t"),
)
STATE_LOW = np.concatenate([OBS_LOW[:11], [-1.0], OBS_LOW[12:]])
STATE_HIGH = OBS_HIGH.copy()


def state_vector(w: WorldState) -> np.ndarray:
    """The world ``w`` as the 13 numbers of ``state()``, clipped to ``state_space``."""
    v = np.array(
        (*w.striker, *w.keeper, *w.ball, *w.ball_velocity, 1.0 if w.kicked else 0.0,
         float(w.keeper_dive), w.t),
        dtype=np.float64,
    )  # fmt: skip
    return np.clip(v, STATE_LOW, STATE_HIGH, out=v)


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
        max_cycles: int | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, not {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        cfg = trial_config(config, full_visibility, time_limit_s)
        self.episode = Episode(cfg, geometry, shaping, ticks_per_step)  # checks ticks_per_step
        self.metadata = {**self.metadata, "render_fps": render_fps(cfg, ticks_per_step)}
        if max_cycles is None:
            max_cycles = max_episode_steps(cfg, ticks_per_step)
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, int) or max_cycles < 1:
            raise ValueError(f"max_cycles must be a positive int, not {max_cycles!r}")
        self.max_cycles = max_cycles
        self._cycles = 0
        self._spaces = {a: (observation_space(), action_space()) for a in AGENTS}
        self.state_space = spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float64)
        self._renderer = Renderer(render_mode)

    # The same space object at every call (PettingZoo's checker asks: seeding works on it).
    def observation_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent][1]

    def state(self) -> np.ndarray:
        """The global state (the module's docstring gives its 13 numbers); after ``reset``."""
        trial = self.episode.trial
        if trial is None:
            raise RuntimeError("no state before reset()")
        return state_vector(trial.state())

    def _observe(self) -> dict[str, np.ndarray]:
        assert self.episode.trial is not None
        so, ko = self.episode.trial.observations()
        return {"striker": observation_vector(so), "keeper": observation_vector(ko)}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self.episode.begin(seed)
        self.agents = list(AGENTS)
        self._cycles = 0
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
        self._cycles += 1
        truncated = truncated or (not terminated and self._cycles >= self.max_cycles)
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
        return self._renderer.render(self.episode)

    def close(self) -> None:
        self._renderer.close()

    @property
    def trial(self) -> Any:
        """The core's ``PenaltyTrial`` of this episode (its ``trace``, ``state()``)."""
        return self.episode.trial


def parallel_env(**kwargs: Any) -> PenaltyParallelEnv:
    """PettingZoo's conventional constructor name."""
    return PenaltyParallelEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv[str, np.ndarray, np.ndarray]:
    """The AEC form of ``parallel_env(**kwargs)``, PettingZoo's other conventional name."""
    return parallel_to_aec(PenaltyParallelEnv(**kwargs))
