"""The strategic goalkeeper's person: what it learns of a striker, and its limits at the pad.

``Habits`` is what the keeper has learned about this striker in the current set (Beta
counts per episode number, feint holds, shot widths); ``Operator`` a human operator's
limits at the gamepad; ``MACHINE`` the operator with none of them. The keeper itself,
which uses both, is ``agents.goalkeeper_strategic.StrategicGoalkeeper``;
docs/strategic_keeper.md gives the model and every parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

MAX_EPISODE = 3  # episodes numbered 1, 2 and "3 or later"
PRIOR_WIDTH = 0.43  # m: crossing of a corner shot at the keeper line, before any is seen


@dataclass(slots=True)
class Episode:
    number: int  # 1, 2 or MAX_EPISODE (for the 3rd and later)
    side: int  # +1 left (+y), -1 right
    start_t: float
    end_t: float
    guess: float = 0.5  # the operator's draw for this episode: follows the side if belief >= it


@dataclass(slots=True)
class Habits:
    """What the keeper has learned about this striker in the current set."""

    shot_from: list[int] = field(default_factory=lambda: [0] * MAX_EPISODE)
    left: list[int] = field(default_factory=lambda: [0] * MAX_EPISODE)
    feint_holds: list[list[float]] = field(default_factory=lambda: [[] for _ in range(MAX_EPISODE)])
    widths: list[float] = field(default_factory=list)
    prior_real: float = 1.0  # Beta prior pseudo-counts: shots from an episode,
    prior_feint: float = 1.0  # and episodes abandoned

    def p_real(self, number: int) -> float:
        """Posterior mean that episode ``number`` is the one shot from (Beta prior)."""
        i = number - 1
        a = self.shot_from[i] + self.prior_real
        return a / (a + self.left[i] + self.prior_feint)

    def p_real_after(self, number: int, held_s: float) -> float:
        """``p_real`` given that the episode has lasted ``held_s`` so far.

        A feint ends after some hold; a real episode lasts until the kick. Having
        lasted ``held_s`` is likelier for the real one by 1 / S(held_s), with S
        the (Laplace-smoothed) share of this striker's feints that lasted longer.
        """
        p = self.p_real(number)
        holds = self.feint_holds[number - 1]
        survive = (sum(h > held_s for h in holds) + 1.0) / (len(holds) + 2.0)
        return p / (p + (1.0 - p) * survive)

    def width(self) -> float:
        """Expected |crossing| of a shot at the keeper line: prior of one pseudo-shot."""
        return (PRIOR_WIDTH + sum(self.widths)) / (1 + len(self.widths))


@dataclass(frozen=True, slots=True)
class Operator:
    """A human operator's limits at the gamepad (docs/strategic_keeper.md, section 5).

    Seconds, metres, and stick fractions (the Action's [-1, 1] scale).
    """

    reaction_min_s: float = 0.20  # reaction time to a change of the striker's heading:
    reaction_max_s: float = 0.35  # drawn uniformly in [min, max] at each decision
    notice_still_s: float = 0.10  # the striker must stand still this long to read a wind-up
    dive_reaction_s: float = 0.15  # from the ball struck (as seen) to pressing dive
    stick_noise: float = 0.15  # standard deviation of the operator's stick tremor
    stick_noise_tau_s: float = 0.30  # correlation time of the tremor
    dead_zone: float = 0.15  # stick deflections below this read as zero
    correction_sd: float = 0.25  # each move goes (1 + N(0, sd)) of the way: over/undershoot
    trust: float = 1.0  # how far a learned belief moves away from 1/2 (1 = fully)
    prior_real: float = 6.0  # before any evidence the operator believes what he sees
    prior_feint: float = 1.0  # by these Beta pseudo-counts
    guessing: bool = True  # per episode, follow the side with probability = belief

    def validate(self) -> None:
        checks = {
            "reaction_min_s": self.reaction_min_s >= 0.0,
            "reaction_max_s": self.reaction_max_s >= self.reaction_min_s,
            "notice_still_s": self.notice_still_s >= 0.0,
            "dive_reaction_s": self.dive_reaction_s >= 0.0,
            "stick_noise": self.stick_noise >= 0.0,
            "stick_noise_tau_s": self.stick_noise_tau_s > 0.0,
            "dead_zone": 0.0 <= self.dead_zone < 1.0,
            "correction_sd": self.correction_sd >= 0.0,
            "trust": 0.0 <= self.trust <= 1.0,
            "prior_real": self.prior_real > 0.0,
            "prior_feint": self.prior_feint > 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(float(value))):
                raise ValueError(f"Operator.{name} out of range: {value!r}")


# The keeper with none of a person's limits: instant, exact, fully trusting.
# Kept for tests and ablations; it is what the keeper was before it was made human.
MACHINE = Operator(
    reaction_min_s=0.0,
    reaction_max_s=0.0,
    notice_still_s=0.0,
    dive_reaction_s=0.0,
    stick_noise=0.0,
    dead_zone=0.0,
    correction_sd=0.0,
    trust=1.0,
    guessing=False,
)
