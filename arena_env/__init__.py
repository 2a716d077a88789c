"""Gymnasium and PettingZoo environments on the penalty game core.

A package of its own, above ``arena_core`` and ``agents``: it imports both,
nothing below it imports it, and its dependencies (gymnasium, pettingzoo) are
the optional extra ``[env]``. Importing it registers the Gymnasium ids
``ShapingArena/Striker-v0`` and ``ShapingArena/Keeper-v0``; without the import,
``gymnasium.make("arena_env:ShapingArena/Keeper-v0")`` imports it first.
See docs/envs.md.
"""

from __future__ import annotations

import gymnasium

from arena_env.episode import max_episode_steps, trial_config
from arena_env.parallel import PenaltyParallelEnv, parallel_env
from arena_env.vector import async_vector_env

STRIKER_ID = "ShapingArena/Striker-v0"
KEEPER_ID = "ShapingArena/Keeper-v0"

# The default trial's bound (time limit, kick wind-up, settle limit) at one tick a step;
# a make with another time_limit_s or ticks_per_step passes its own (docs/envs.md)
MAX_EPISODE_STEPS = max_episode_steps(trial_config())

for _id, _entry, _vector_entry, _opponent in (
    (STRIKER_ID, "arena_env.single:StrikerEnv", "arena_env.batch_vector:striker_batch_env", "hag"),
    (KEEPER_ID, "arena_env.single:KeeperEnv", "arena_env.batch_vector:keeper_batch_env", "feint"),
):
    if _id not in gymnasium.registry:
        # gym.make_vec(id, n) without a vectorization_mode, or with "vector_entry_point":
        # the native BatchVectorEnv, n fields in one process (docs/envs.md, "Vector
        # environments"); "sync" and "async" are gymnasium's own
        gymnasium.register(
            _id,
            entry_point=_entry,
            vector_entry_point=_vector_entry,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"opponent": _opponent},  # spec.kwargs shows whom the learner plays
        )

__all__ = [
    "KEEPER_ID",
    "MAX_EPISODE_STEPS",
    "STRIKER_ID",
    "PenaltyParallelEnv",
    "async_vector_env",
    "parallel_env",
]
