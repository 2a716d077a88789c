"""A seat's needs: declared once by the agent's class, read alike by every runner."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from agents import registry
from agents.base import Agent
from agents.goalkeeper_strategic import StrategicGoalkeeper
from agents.strikers_baseline import FeintStriker
from arena_core.protocol import MatchCreate, SeatKind, SeatSpec
from arena_core.tick import NO_NEEDS, SeatNeeds, needs_of, trial_config
from arena_core.types import Role, SensingConfig, TrialConfig
from server.match_config import trial_config_for
from tournament.plan import SetTask
from tournament.sets import guarded, set_config

EXACT = SeatNeeds(full_visibility=True)


def test_trial_config_gives_exact_sensing_to_the_side_that_needs_it() -> None:
    cfg = trial_config(NO_NEEDS, EXACT)
    assert cfg.striker_sensing == SensingConfig()
    assert cfg.keeper_sensing == SensingConfig(full_visibility=True)
    assert cfg.time_limit_s == TrialConfig().time_limit_s
    # a match's settings: the delay for both robots, exact for both, the time limit
    cfg = trial_config(EXACT, NO_NEEDS, opponent_delay_s=0.5, time_limit_s=12.0)
    assert cfg.striker_sensing == SensingConfig(opponent_delay_s=0.5, full_visibility=True)
    assert cfg.keeper_sensing == SensingConfig(opponent_delay_s=0.5)
    assert cfg.time_limit_s == 12.0
    both = trial_config(NO_NEEDS, NO_NEEDS, full_visibility=True)
    assert both.striker_sensing.full_visibility and both.keeper_sensing.full_visibility
    # everything else comes from the base
    base = TrialConfig(control_dt=0.04, keeper_sensing=SensingConfig(ball_noise=0.3))
    cfg = trial_config(NO_NEEDS, EXACT, base)
    assert cfg.control_dt == 0.04
    assert cfg.keeper_sensing == SensingConfig(ball_noise=0.3, full_visibility=True)
    with pytest.raises(ValueError, match="opponent_delay_s"):
        trial_config(NO_NEEDS, NO_NEEDS, opponent_delay_s=9.0)


class OldSpelling(FeintStriker):
    wants_full_visibility = True  # the spelling that is gone


class Wrong(FeintStriker):
    seat_needs = True  # type: ignore[assignment]


def test_needs_of_reads_the_class_declaration() -> None:
    assert needs_of(StrategicGoalkeeper()) == EXACT
    assert needs_of(StrategicGoalkeeper) == EXACT  # from the class, nothing built
    assert needs_of(FeintStriker()) == NO_NEEDS and needs_of(FeintStriker) == NO_NEEDS
    assert needs_of(object()) == NO_NEEDS
    with pytest.raises(TypeError, match="seat_needs must be a SeatNeeds"):
        needs_of(Wrong())


def test_the_old_spelling_is_an_error_not_noisy_sensing() -> None:
    assert not hasattr(StrategicGoalkeeper(), "wants_full_visibility")
    for player in (OldSpelling(), OldSpelling):
        with pytest.raises(TypeError, match=r"declare seat_needs = SeatNeeds\(full_visibility"):
            needs_of(player)


def test_the_registry_says_what_each_agent_declares() -> None:
    for name in registry.names():
        assert registry.seat_needs(name) == needs_of(registry.make_agent(name)), name
    assert registry.seat_needs("strategic") == EXACT
    assert registry.seat_needs("strategic:no-learning") == EXACT
    assert registry.seat_needs("hag") == NO_NEEDS
    assert registry.seat_needs("someone's bot") == NO_NEEDS  # a remote seat's mere label
    assert registry.seat_needs("my_policy.py:act") == NO_NEEDS


class Exact(Agent):
    name = "exact-test"
    seat_needs = EXACT


@pytest.fixture
def unbuildable() -> Iterator[str]:
    def factory(variant: str | None) -> Agent:
        raise AssertionError("seat_needs built the agent")

    registry.register("needs-test", factory, needs=EXACT)
    yield "needs-test"
    registry.unregister("needs-test")


def test_a_declared_entry_is_read_without_building_the_agent(unbuildable: str) -> None:
    assert registry.seat_needs(unbuildable) == EXACT
    registry.unregister(unbuildable)
    assert registry.seat_needs(unbuildable) == NO_NEEDS  # gone with its entry


@pytest.fixture
def undeclared() -> Iterator[str]:
    registry.register("needs-built", lambda variant: Exact())  # needs not given
    yield "needs-built"
    registry.unregister("needs-built")


def test_an_undeclared_entry_is_read_from_its_agent(undeclared: str) -> None:
    assert registry.seat_needs(undeclared) == EXACT


@pytest.mark.parametrize("keeper", ["strategic", "hag", "keeper-hedge"])
@pytest.mark.parametrize("striker", ["bis", "feint"])
def test_the_server_and_a_tournament_set_build_the_same_config(striker: str, keeper: str) -> None:
    task = SetTask("t", 0, striker, keeper, 0, 1, 3, 20.0, None)
    spec = MatchCreate(
        trials=3,
        seed=1,
        time_limit_s=20.0,
        striker=SeatSpec(kind=SeatKind.REMOTE_AGENT, agent=striker),
        keeper=SeatSpec(kind=SeatKind.AGENT, agent=keeper),
    )
    s, k = guarded(striker, Role.STRIKER), guarded(keeper, Role.KEEPER)
    assert needs_of(k) == needs_of(k.agent)  # the guard passes the agent's needs on
    cfg = set_config(task, s.agent, k.agent)
    assert trial_config_for(spec) == cfg
    assert cfg.keeper_sensing.full_visibility == (keeper == "strategic")
    assert not cfg.striker_sensing.full_visibility


def test_a_human_seat_needs_nothing_whatever_its_label() -> None:
    spec = MatchCreate(keeper=SeatSpec(kind=SeatKind.HUMAN, agent="strategic"))
    assert not trial_config_for(spec).keeper_sensing.full_visibility
