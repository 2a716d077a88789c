"""One episode = one ``PenaltyTrial``, seeded as ``arena play`` seeds its sets.

``reset(seed=S)`` starts a set with seed S: its first episode is trial 0 of
``arena play --seed S`` (trial seed ``trial_seed(S, 0)``, agents reset with
``agent_seed(S, role)``), and each ``reset()`` without a seed goes on to the
next trial of the same set, so episode i after ``reset(seed=S)`` is trial i of
that command. A tick is the core's one tick path, ``arena_core.tick.play_tick``,
the one the server, the tournaments and ``arena play`` run; nothing here touches
the physics. The sensing comes from the seats' needs through the core's
``trial_config``, as for a match.

Rewards: at the outcome, +1 to the striker and -1 to the keeper for a goal, the
reverse for a save or a miss; 0 otherwise. A timeout (no kick within the time
limit) is a truncation with reward 0. ``shaping`` w adds, every tick, w * d* * dt
to the striker and takes it from the keeper (d*, the keeper's distance from the
optimal blocking point of figure 8(a); 0 while it is undefined): a dense signal
for the keeper to stay on the striker's line, and for the striker to pull it off.

``ticks_per_step`` k (default 1) holds each action for k control ticks (a
decision rate of 50/k Hz); the step's reward is the sum over its ticks, and a
step ends early at the outcome. The opponent agent of a single-agent env still
acts every tick, as it does in a match. With k = 1 an episode is exactly the
core's trial tick by tick.
"""

from __future__ import annotations

import math

import numpy as np

from arena_core import tick
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.rollout import trial_seed
from arena_core.tick import SeatNeeds, Side, play_tick
from arena_core.trial import PenaltyTrial
from arena_core.types import Outcome, Role, TrialConfig

OUTCOME_REWARD = {  # the striker's; the keeper gets the negation
    Outcome.GOAL: 1.0,
    Outcome.SAVED: -1.0,
    Outcome.MISSED: -1.0,
    Outcome.TIMEOUT: 0.0,
    Outcome.CONCEDED: -1.0,  # never in an environment (a server's players concede)
}


def trial_config(
    config: TrialConfig | None = None,
    full_visibility: bool | dict[Role, bool] = False,
    time_limit_s: float | None = None,
) -> TrialConfig:
    """The trial config of an environment: exact sensing for the roles asked, a time limit.

    ``full_visibility``: for both roles, or per role (a learner's flag and its
    opponent's ``seat_needs``); the core's ``arena_core.tick.trial_config`` applies it.
    """
    full = (
        full_visibility
        if isinstance(full_visibility, dict)
        else dict.fromkeys((Role.STRIKER, Role.KEEPER), full_visibility)
    )
    return tick.trial_config(
        SeatNeeds(full_visibility=bool(full.get(Role.STRIKER))),
        SeatNeeds(full_visibility=bool(full.get(Role.KEEPER))),
        config,
        time_limit_s=time_limit_s,
    )


def max_episode_steps(config: TrialConfig, ticks_per_step: int = 1) -> int:
    """The most steps an episode of ``config`` can last, for ``spec.max_episode_steps``.

    A trial ends at its outcome, and the latest outcome comes after a kick commanded
    just before the time limit: the wind-up, then the ball rolling to the settle limit
    (``arena_core/referee.py``). Two ticks more cover the tick the referee needs to see
    it and the rounding of the times to ticks. So a ``TimeLimit`` of this many steps
    never cuts an episode the trial would still have ended itself.
    """
    span = config.time_limit_s + config.kick.windup_s + config.settle_limit_s
    ticks = math.ceil(span / config.control_dt) + 2
    return -(-ticks // ticks_per_step)


def render_fps(config: TrialConfig, ticks_per_step: int) -> float:
    """Frames a second of a recording with one frame a step: the control rate over
    ``ticks_per_step`` (an int when it is a whole number, as gymnasium's wrappers expect)."""
    fps = 1.0 / (config.control_dt * ticks_per_step)
    return round(fps) if abs(fps - round(fps)) < 1e-9 else fps


class Episode:
    """The trial of the current episode and where it stands in its set."""

    def __init__(
        self,
        config: TrialConfig,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
        shaping: float = 0.0,
        ticks_per_step: int = 1,
    ) -> None:
        if not 1 <= ticks_per_step <= 1000:
            raise ValueError(f"ticks_per_step must be in 1..1000, not {ticks_per_step}")
        self.config = config
        self.geometry = geometry
        self.shaping = float(shaping)
        self.ticks_per_step = int(ticks_per_step)
        self.set_seed: int | None = None
        self.index = -1
        self.trial: PenaltyTrial | None = None

    def begin(self, seed: int | None) -> bool:
        """Set up the next trial; True when ``seed`` started a new set (reset the agents)."""
        new_set = seed is not None or self.set_seed is None
        if seed is not None:
            self.set_seed = int(seed)
        elif self.set_seed is None:  # no seed ever given: a set of fresh entropy
            self.set_seed = int(np.random.SeedSequence().generate_state(1, np.uint32)[0])
        self.index = 0 if new_set else self.index + 1
        assert self.set_seed is not None
        self.trial = PenaltyTrial(
            self.config, trial_seed(self.set_seed, self.index), self.index, self.geometry
        )
        return new_set

    def step(self, striker: Side, keeper: Side) -> float:
        """One control tick (its events go to the trace); the striker's reward (keeper: negated).

        Each side is an ``Action`` (a learner's) or an agent that acts on its own
        observation of this tick (a single-agent env's opponent), as ``play_tick`` takes them.
        """
        trial = self.trial
        assert trial is not None, "reset() before step()"
        play_tick(trial, striker, keeper, keep_annotations=False)
        outcome = trial.referee.outcome
        reward = 0.0 if outcome is None else OUTCOME_REWARD[outcome]
        if self.shaping:
            d = trial.last_d_star
            reward += self.shaping * (d or 0.0) * self.config.control_dt
        return reward

    @property
    def outcome(self) -> Outcome | None:
        return None if self.trial is None else self.trial.referee.outcome

    def ended(self) -> tuple[bool, bool]:
        """(terminated, truncated): an outcome ends the episode, a timeout truncates it."""
        outcome = self.outcome
        if outcome is None:
            return False, False
        return outcome is not Outcome.TIMEOUT, outcome is Outcome.TIMEOUT

    def info(self) -> dict[str, object]:
        trial = self.trial
        assert trial is not None
        info: dict[str, object] = {
            "tick": trial.tick,
            "t": trial.t,
            "trial": self.index,
            # NaN, not None, while undefined: the vector envs stack infos into float arrays
            "d_star": math.nan if trial.last_d_star is None else trial.last_d_star,
        }
        if trial.referee.outcome is not None:
            info["outcome"] = trial.referee.outcome.value
        return info
