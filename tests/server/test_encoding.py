"""The hand-built frames are exactly the protocol's models, field for field."""

from __future__ import annotations

from arena_core.protocol import SERVER_ADAPTER, ObservationFrame, StateFrame, encode
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, Role, TrialConfig
from server import encoding


def test_frames_parse_back_to_the_models() -> None:
    trial = PenaltyTrial(TrialConfig(), seed=5)
    for _ in range(30):
        trial.step(Action(1.0, 0.2, 0.1), Action(dy=0.5))
    obs = trial.observation(Role.STRIKER)
    text = encoding.observation_frame(0, obs, 12.5, 7)
    frame = SERVER_ADAPTER.validate_json(text)
    assert isinstance(frame, ObservationFrame)
    assert frame.tick == 30 and frame.obs.own.x == obs.own.x and frame.ack_seq == 7
    assert encode(frame) == text  # the same bytes as the model would give
    acts = (Action(0.5, kick=True), Action(dive=-1))
    text = encoding.state_frame(0, trial.state(), 12.5, acts, (3, None))
    state = SERVER_ADAPTER.validate_json(text)
    assert isinstance(state, StateFrame)
    assert state.state.ball.x == trial.state().ball.x and state.actions["striker"].kick
    assert state.actions["keeper"].dive == -1 and state.ack_seq == {"striker": 3, "keeper": None}
    assert encode(state) == text
