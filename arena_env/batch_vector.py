"""``BatchVectorEnv``: a native ``gymnasium.vector.VectorEnv``, n fields in one process.

``gym.make_vec("ShapingArena/Keeper-v0", n)`` (and Striker-v0) gives it: one
``arena_core.batch.TrialBatch`` of n slots, env i in slot i, every env-step one
batched control tick (or ``ticks_per_step`` of them) of all the envs at once. Each
env is the single-agent env of ``gym.make`` (``arena_env.single``) step for step:
the same observations, rewards, terminations, truncations and infos for the same
seeds and actions as ``SyncVectorEnv`` over n ``gym.make`` envs, in each of
Gymnasium's autoreset modes (tests/envs/test_batch_vector.py). As there, env i of a
``reset(seed=S)`` plays the set of seed S + i, and each later reset of it the
set's next trial.

The opponent: an agent with a batched form (``agents.batched``: HAG, ``feint``,
``corner``, a batched policy) acts once a tick for all the envs, each env with its
own generator for the per-trial draws (``agents.batched.PerSet``'s arrangement); any
other agent is built once per env and acts env by env on its ``Observation``, still
exact, at the scalar cost. ``max_episode_steps`` truncates as ``TimeLimit`` does.

Not here: rendering (``render_mode`` must be None; render one ``gym.make`` env), and
more cores: ``vectorization_mode="async"`` gives Gymnasium's ``AsyncVectorEnv`` of
single envs, and several processes each holding a ``BatchVectorEnv`` are for the user
to arrange.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from agents.base import Agent
from agents.batched import BatchedAgent, batched
from agents.policy import COMMAND_THRESHOLD, OBS_HIGH, OBS_LOW
from agents.registry import make_agent
from arena_core.batch import TrialBatch, sense_ended
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.rollout import agent_seed, trial_seed
from arena_core.tick import needs_of
from arena_core.types import Outcome, Role, TrialConfig, sanitize_action
from arena_env.episode import OUTCOME_REWARD, render_fps, trial_config
from arena_env.parallel import action_space, observation_space

_REWARD = {o: OUTCOME_REWARD[o] for o in Outcome}


class BatchVectorEnv(gym.vector.VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` single-agent envs of ``role`` in one ``TrialBatch`` (module's text)."""

    def __init__(
        self,
        role: Role,
        num_envs: int = 1,
        opponent: str | None = None,
        config: TrialConfig | None = None,
        full_visibility: bool = False,
        time_limit_s: float | None = None,
        shaping: float = 0.0,
        ticks_per_step: int = 1,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, not {num_envs!r}")
        if render_mode is not None:
            raise ValueError(
                "the batched vector env does not render: use gym.make for a rendered env"
            )
        if not 1 <= ticks_per_step <= 1000:
            raise ValueError(f"ticks_per_step must be in 1..1000, not {ticks_per_step}")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, not {max_episode_steps}")
        self.role = role
        self.num_envs = num_envs
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.opponent_name = opponent or ("hag" if role is Role.STRIKER else "feint")
        other = role.other
        first = make_agent(self.opponent_name, other, policies=True)
        full = {role: full_visibility, other: needs_of(first).full_visibility}
        cfg = trial_config(config, full, time_limit_s)
        self.config, self.geometry = cfg, geometry
        self.shaping = float(shaping)
        self.ticks_per_step = int(ticks_per_step)
        self.max_episode_steps = max_episode_steps
        self.batch = TrialBatch(num_envs, cfg, geometry, keep_traces=False)
        self._shared: BatchedAgent | None = batched(first)
        self._agents: list[Agent] = []
        if self._shared is not None:
            self._shared.reset(geometry, other, 0)
        else:
            self._agents = [first] + [
                make_agent(self.opponent_name, other, policies=True) for _ in range(num_envs - 1)
            ]
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._mine, self._theirs = (0, 1) if role is Role.STRIKER else (1, 0)
        self._sign = 1.0 if role is Role.STRIKER else -1.0
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {
            "autoreset_mode": self.autoreset_mode,
            "render_fps": render_fps(cfg, ticks_per_step),
        }
        self.render_mode = None
        self.set_seed: list[int | None] = [None] * num_envs
        self.index = [-1] * num_envs
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._obs = np.zeros((num_envs, 13))
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._outcomes: list[Outcome | None] = [None] * num_envs

    # --- one env's trial --------------------------------------------------------------

    def _begin(self, i: int, seed: int | None) -> None:
        """``Episode.begin`` and the single env's ``reset`` for env ``i``."""
        self.batch.discard(i)
        new_set = seed is not None or self.set_seed[i] is None
        if seed is not None:
            self.set_seed[i] = int(seed)
        elif self.set_seed[i] is None:
            self.set_seed[i] = int(np.random.SeedSequence().generate_state(1, np.uint32)[0])
        set_seed = self.set_seed[i]
        assert set_seed is not None
        self.index[i] = 0 if new_set else self.index[i] + 1
        other = self.role.other
        if new_set:
            if self._shared is not None:
                self._rngs[i] = np.random.default_rng(agent_seed(set_seed, other))
            else:
                self._agents[i].reset(self.geometry, other, agent_seed(set_seed, other))
        self.batch.start(i, trial_seed(set_seed, self.index[i]), self.index[i])
        if self._shared is not None:
            self._shared.rng = self._rngs[i]  # type: ignore[assignment]
            self._shared.start_trial(i, self.index[i])
        else:
            self._agents[i].start_trial(self.index[i])
        self._steps[i] = 0
        self._outcomes[i] = None

    def _info(self, i: int) -> dict[str, Any]:
        tick = int(self.batch.tick[i])
        d = float(self.batch.last_d_star[i])
        info: dict[str, Any] = {
            "tick": tick,
            "t": tick * self.config.control_dt,
            "trial": self.index[i],
            "d_star": d if not math.isnan(d) else math.nan,
        }
        outcome = self._outcomes[i]
        if outcome is not None:
            info["outcome"] = outcome.value
        return info

    def _decode(self, actions: np.ndarray) -> np.ndarray:
        """``action_from_vector`` of every row, as the batch's (n, 5) rows (the batch
        sanitises them as the core sanitises an ``Action``)."""
        rows = np.zeros((self.num_envs, 5))
        rows[:, :3] = actions[:, :3]
        command = actions[:, 3]
        if self.role is Role.STRIKER:
            rows[:, 3] = command > COMMAND_THRESHOLD
        else:
            rows[:, 4] = np.where(
                command > COMMAND_THRESHOLD, 1.0, np.where(command < -COMMAND_THRESHOLD, -1.0, 0.0)
            )
        return rows

    def _infos(self) -> dict[str, Any]:
        """Every env's ``_info`` as ``_add_info`` stacks them in env order, at once: the
        keys of env 0 (all envs have them), then ``outcome`` for the envs with one."""
        n = self.num_envs
        tick = self.batch.tick.astype(int)
        infos: dict[str, Any] = {
            "tick": tick,
            "_tick": np.ones(n, dtype=bool),
            "t": tick * self.config.control_dt,
            "_t": np.ones(n, dtype=bool),
            "trial": np.array(self.index, dtype=int),
            "_trial": np.ones(n, dtype=bool),
            "d_star": self.batch.last_d_star.copy(),
            "_d_star": np.ones(n, dtype=bool),
        }
        done = [i for i, o in enumerate(self._outcomes) if o is not None]
        if done:
            outcome = np.full(n, None, dtype=object)
            mask = np.zeros(n, dtype=bool)
            for i in done:
                outcome[i] = self._outcomes[i].value  # type: ignore[union-attr]
                mask[i] = True
            infos["outcome"], infos["_outcome"] = outcome, mask
        return infos

    def _observe(self, slots: list[int]) -> None:
        obs = self.batch.observations()[self._mine]
        if slots:
            self._obs[slots] = np.clip(obs[slots], OBS_LOW, OBS_HIGH)

    # --- the VectorEnv ----------------------------------------------------------------

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, int):
            super().reset(seed=seed)  # the vector env's own np_random, as gymnasium seeds it
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"{len(seeds)} seeds for {n} envs")
        mask = np.ones(n, dtype=bool)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (n,):
                raise ValueError(f"reset_mask must have shape ({n},), not {mask.shape}")
        todo = np.flatnonzero(mask).tolist()
        for i in todo:
            self._begin(i, seeds[i])
        self._observe(todo)
        infos: dict[str, Any] = {}
        for i in todo:
            infos = self._add_info(infos, self._info(i), i)
        self._autoreset[mask] = False
        return self._obs.copy(), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n = self.num_envs
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (n, 4):
            raise ValueError(f"actions must have shape ({n}, 4), not {actions.shape}")
        batch = self.batch
        resetting = (
            self._autoreset.copy() if self.autoreset_mode is AutoresetMode.NEXT_STEP else None
        )
        if self.autoreset_mode is AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError("an env's episode is over: reset it (options={'reset_mask': ...})")
        if resetting is not None:
            for i in np.flatnonzero(resetting).tolist():
                batch.discard(i)  # its trial (if truncated by max_episode_steps) ends here
        stepping = batch.active.copy()
        expected = ~resetting if resetting is not None else np.ones(n, dtype=bool)
        if (expected & ~stepping).any():
            raise RuntimeError("step() before reset()")
        mine = self._decode(actions)
        theirs = np.zeros((n, 5))
        rewards = np.zeros(n)
        ended: list[int] = []
        dt = self.config.control_dt
        for _ in range(self.ticks_per_step):
            live = batch.active.copy()
            if not live.any():
                break
            obs = batch.observations()
            idx = np.flatnonzero(live)
            if self._shared is not None:
                theirs[idx] = self._shared.act(obs[self._theirs][idx], idx)
            else:
                for i in idx.tolist():
                    a = sanitize_action(self._agents[i].act(batch.observation(i, self._theirs)))
                    theirs[i] = (a[0], a[1], a[2], 1.0 if a[3] else 0.0, float(a[4]))
            sa, ka = (mine, theirs) if self._mine == 0 else (theirs, mine)
            tick_r = np.zeros(n)
            for played in batch.step(sa, ka):
                i, outcome = played.slot, played.result.outcome
                self._outcomes[i] = outcome
                tick_r[i] = _REWARD[outcome]
                ended.append(i)
                if self._shared is not None:
                    self._shared.end_trial(i, outcome)
                else:
                    self._agents[i].end_trial(outcome)
            if self.shaping:
                d = np.nan_to_num(batch.last_d_star, nan=0.0)
                tick_r = tick_r + self.shaping * d * dt
            rewards[live] = rewards[live] + tick_r[live]
        rewards = self._sign * rewards
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        for i in ended:
            timeout = self._outcomes[i] is Outcome.TIMEOUT
            terminated[i], truncated[i] = not timeout, timeout
        self._steps[stepping] += 1
        if self.max_episode_steps is not None:
            truncated |= stepping & (self._steps >= self.max_episode_steps)
        if ended:
            sense_ended(batch, ended)
            self._obs[ended] = np.clip(batch.obs[self._mine][ended], OBS_LOW, OBS_HIGH)
        gone = set(ended)
        self._observe([i for i in np.flatnonzero(stepping).tolist() if i not in gone])
        done = terminated | truncated
        same_step = self.autoreset_mode is AutoresetMode.SAME_STEP and bool(done.any())
        # the infos one by one only for SAME_STEP's final ones (else _infos, all at once)
        step_infos: dict[int, Any] = (
            {i: self._info(i) for i in np.flatnonzero(stepping).tolist()} if same_step else {}
        )
        infos: dict[str, Any] = {}
        if resetting is not None:  # NEXT_STEP: the envs done last step start their next trial
            again = np.flatnonzero(resetting).tolist()
            for i in again:
                self._begin(i, None)
            self._observe(again)
            rewards[again] = 0.0
            self._autoreset = done
        elif self.autoreset_mode is AutoresetMode.SAME_STEP:
            for i in np.flatnonzero(done).tolist():
                final = {"final_obs": self._obs[i].copy(), "final_info": step_infos[i]}
                self._begin(i, None)
                self._observe([i])
                step_infos[i] = (final, self._info(i))
        else:
            self._autoreset = done
        if not any(isinstance(v, tuple) for v in step_infos.values()):
            return self._obs.copy(), rewards, terminated, truncated, self._infos()
        for i in range(n):
            info = step_infos.get(i)
            if isinstance(info, tuple):
                infos = self._add_info(infos, info[0], i)
                info = info[1]
            if info is not None:
                infos = self._add_info(infos, info, i)
        return self._obs.copy(), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        for i in range(self.num_envs):
            self.batch.discard(i)


def striker_batch_env(num_envs: int = 1, **kwargs: Any) -> BatchVectorEnv:
    """``gym.make_vec("ShapingArena/Striker-v0", n)``: a ``BatchVectorEnv`` of strikers."""
    return BatchVectorEnv(Role.STRIKER, num_envs, **kwargs)


def keeper_batch_env(num_envs: int = 1, **kwargs: Any) -> BatchVectorEnv:
    """``gym.make_vec("ShapingArena/Keeper-v0", n)``: a ``BatchVectorEnv`` of keepers."""
    return BatchVectorEnv(Role.KEEPER, num_envs, **kwargs)
