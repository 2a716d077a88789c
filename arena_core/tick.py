"""One control tick of a trial, and what a seat needs from the core: the one tick path.

``play_tick(trial, striker, keeper)`` is the order of a tick, written once, for
every runner (``arena_core.rollout.play_trial``, the match server's tick, the
tournament sets and so ``--via``; PettingZoo's ``ParallelEnv.step(actions)`` is the
shape):

  1. observe: both robots' observations of this tick (``PenaltyTrial.observations``);
  2. act: each side that is a player acts on its own observation, striker first; a
     side that is an ``Action`` already (a remote seat's input for this tick) is taken
     as it is; every action passes ``sanitize_action``, the one boundary of a player's
     output;
  3. annotate: per side, striker first, the annotations that side sent before this
     tick (``received``, each at its own tick: a remote client's), then the player's
     ``annotation()`` of this tick, at this tick; all go into the trial's trace;
  4. step: ``PenaltyTrial.step`` applies the striker's action, then the keeper's;
  5. the ``Tick`` returned holds what a runner broadcasts: the actions applied, the
     annotations recorded and the events of the tick (the outcome last).

``SeatNeeds`` is what a player asks of its seat's sensing. A player declares it once,
as a class attribute ``seat_needs`` (``agents.base.Agent`` has the default); a runner
reads it with ``needs_of(player)``, or, by name without building the agent, with
``agents.registry.seat_needs``; ``trial_config`` is the one place that turns the
two seats' needs into the trial's config, for the server, tournaments and ``--via``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

from arena_core.geometry import FieldGeometry
from arena_core.trial import PenaltyTrial
from arena_core.types import (
    Action,
    Event,
    Observation,
    Outcome,
    Role,
    SensingConfig,
    TrialConfig,
    plain_annotation,
)

_new: Any = tuple.__new__  # a NamedTuple without its Python-level __new__ (this runs every tick)
Note = tuple[int, str, dict[str, object]]  # (tick, role, data): an annotation in the trace
Received = Sequence[tuple[int, dict[str, object]]]  # a side's annotations from before this tick


class Player(Protocol):
    """The player interface, stated once: what every runner asks of a player.

    ``reset(geometry, role, seed)`` at the start of a set, then per trial
    ``start_trial(index)``, ``act(obs)`` once per control tick (a tick asks only ``act``
    and then ``annotation``), ``end_trial(outcome)``. A player may also declare
    ``seat_needs`` on its class (read with ``needs_of``). ``agents.base.Agent`` is the
    base class that implements it.
    """

    name: str

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None: ...
    def start_trial(self, index: int) -> None: ...
    def act(self, obs: Observation) -> Action: ...
    def end_trial(self, outcome: Outcome) -> None: ...
    def annotation(self) -> dict[str, object] | None: ...


Side = Player | Action  # a player that acts this tick, or the action already decided


class Tick(NamedTuple):
    """What one tick did, for the runner to broadcast."""

    tick: int  # the tick the actions were applied at
    striker_action: Action  # as applied (sanitised)
    keeper_action: Action
    annotations: tuple[Note, ...]  # recorded in the trace this tick, in trace order
    events: list[Event]  # the trial's events of this tick, the outcome last


def play_tick(
    trial: PenaltyTrial,
    striker: Side,
    keeper: Side,
    received: tuple[Received, Received] | None = None,
    keep_annotations: bool = True,
) -> Tick:
    """Play one tick of ``trial`` (see the module's text for the order).

    ``received``: (striker's, keeper's) annotations that arrived before this tick.
    ``keep_annotations=False``: players' ``annotation()`` is not asked (a tournament
    keeps results only); ``received`` ones are recorded all the same.
    Raises ``TrialOver`` if the trial has its outcome already.
    """
    tick = trial.tick
    so, ko = trial.observations()
    # A side that is a tuple is an Action already; a player acts on its observation.
    sp: Player | None
    kp: Player | None
    sa, sp = (striker, None) if isinstance(striker, tuple) else (striker.act(so), striker)
    ka, kp = (keeper, None) if isinstance(keeper, tuple) else (keeper.act(ko), keeper)
    notes: tuple[Note, ...] = ()
    s_note = sp.annotation() if keep_annotations and sp is not None else None
    k_note = kp.annotation() if keep_annotations and kp is not None else None
    if received is not None or s_note is not None or k_note is not None:
        mine = _notes(tick, "striker", s_note, received, 0)
        notes = (*mine, *_notes(tick, "keeper", k_note, received, 1))
        trial.trace.annotations.extend(notes)
    sa, ka, events = trial.advance(sa, ka)
    tick_: Tick = _new(Tick, (tick, sa, ka, notes, events))
    return tick_


def _notes(
    tick: int,
    role: str,
    note: dict[str, object] | None,
    received: tuple[Received, Received] | None,
    i: int,
) -> list[Note]:
    out: list[Note] = [] if received is None else [(t, role, data) for t, data in received[i]]
    if note is not None:
        out.append((tick, role, plain_annotation(note)))
    return out


# --- what a seat needs ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SeatNeeds:
    """What a player asks of the core for its seat.

    ``full_visibility``: exact, current sensing for its own robot (the strategic
    keeper plays as if it saw everything; the server, tournaments and ``--via`` give
    it the same).
    """

    full_visibility: bool = False


NO_NEEDS = SeatNeeds()


def needs_of(player: object) -> SeatNeeds:
    """The needs ``player`` (an agent, or its class) declares as ``seat_needs``.

    Raises TypeError for a ``seat_needs`` that is not a ``SeatNeeds``, and for a player
    that still says ``wants_full_visibility`` (a spelling that is gone: it would
    otherwise be played with the noisy sensing it did not ask for).
    """
    needs = getattr(player, "seat_needs", NO_NEEDS)
    if not isinstance(needs, SeatNeeds):
        raise TypeError(f"{player!r}: seat_needs must be a SeatNeeds, not {type(needs).__name__}")
    if hasattr(player, "wants_full_visibility"):
        raise TypeError(
            f"{player!r}: wants_full_visibility is no longer read; declare "
            "seat_needs = SeatNeeds(full_visibility=True) on the class"
        )
    return needs


def trial_config(
    striker: SeatNeeds,
    keeper: SeatNeeds,
    base: TrialConfig | None = None,
    *,
    opponent_delay_s: float | None = None,
    full_visibility: bool = False,
    time_limit_s: float | None = None,
) -> TrialConfig:
    """The trial config of two seats with these needs: the one place needs become sensing.

    ``base`` (default ``TrialConfig()``) gives everything else; ``opponent_delay_s``,
    ``full_visibility`` (exact sensing for both robots) and ``time_limit_s`` are a
    match's settings, None or False to keep the base's. Raises ValueError for a config
    the core cannot run.
    """
    cfg = base or TrialConfig()

    def sensing(needs: SeatNeeds, s: SensingConfig) -> SensingConfig:
        if opponent_delay_s is not None:
            s = dataclasses.replace(s, opponent_delay_s=opponent_delay_s)
        if full_visibility or needs.full_visibility:
            s = dataclasses.replace(s, full_visibility=True)
        return s

    cfg = dataclasses.replace(
        cfg,
        striker_sensing=sensing(striker, cfg.striker_sensing),
        keeper_sensing=sensing(keeper, cfg.keeper_sensing),
    )
    if time_limit_s is not None:
        cfg = dataclasses.replace(cfg, time_limit_s=time_limit_s)
    cfg.validate()
    return cfg
