"""The client's hand decoding of observation frames equals the protocol model's."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from agents.client_core import ObsFrame, decode_server_message, observation_from
from arena_core.protocol import SERVER_ADAPTER, EventMsg, ObservationFrame
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, Role, TrialConfig
from server import encoding


def test_observation_frame_decodes_as_the_model_does() -> None:
    trial = PenaltyTrial(TrialConfig(), seed=9)
    for _ in range(25):
        trial.step(Action(0.8, -0.3, 0.2), Action(dy=0.6))
    for role in Role:
        obs = trial.observation(role)
        text = encoding.observation_frame(2, obs, 30.0, 4)
        fast = decode_server_message(text)
        model = SERVER_ADAPTER.validate_json(text)
        assert isinstance(fast, ObsFrame) and isinstance(model, ObservationFrame)
        assert (fast.trial, fast.tick) == (2, 25)
        assert fast.obs == observation_from(model.tick, model.t, model.obs) == obs


def test_other_messages_and_bad_frames_go_through_the_model() -> None:
    text = encoding.event("trial_start", 0, 0, 0.0, {"index": 0})
    assert isinstance(decode_server_message(text), EventMsg)
    bad = json.loads(
        encoding.observation_frame(
            0, PenaltyTrial(TrialConfig()).observation(Role.KEEPER), 1.0, None
        )
    )
    del bad["obs"]["ball"]
    with pytest.raises(ValidationError):
        decode_server_message(json.dumps(bad))
