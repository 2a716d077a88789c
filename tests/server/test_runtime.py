"""The tick loop's runtime: a finished trial is freed at once, not by the cyclic collector."""

from __future__ import annotations

import gc
import weakref

from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig


def test_a_finished_trial_is_freed_by_reference_counting() -> None:
    """With the collector off, dropping the last reference frees the trial and its trace.

    A trial whose contact callbacks were its own bound methods formed a cycle with
    its physics space: a server played thousands of them and each waited for a full
    collection, which then took 70-150 ms with all matches stopped.
    """
    striker, keeper = make_agent("corner"), make_agent("hag")
    striker.reset(DEFAULT_GEOMETRY, Role.STRIKER, 1)
    keeper.reset(DEFAULT_GEOMETRY, Role.KEEPER, 2)
    striker.start_trial(0)
    keeper.start_trial(0)
    trial = PenaltyTrial(TrialConfig(time_limit_s=20.0), 5, 0)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        events = []
        while not trial.done:
            obs_s, obs_k = trial.observation(Role.STRIKER), trial.observation(Role.KEEPER)
            events += trial.step(striker.act(obs_s), keeper.act(obs_k))
        # the contact callbacks still work through their weak references
        kinds = {e.kind for e in events}
        assert "outcome" in kinds and trial.tick > 100
        alive = weakref.ref(trial)  # the trial holds the trace and the sensors' histories
        del trial
        assert alive() is None
    finally:
        if was_enabled:
            gc.enable()
