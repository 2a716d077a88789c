"""The BIS striker's parameters and its named variants: ``bis``, ``bis:no-update``, ...

``ExecutionParams`` is how the striker (``agents/bis/striker.py``) runs the
shaping model's choices; ``ShapingParams`` (``agents/bis/shaping.py``) is the
model's own. A variant is a named setting of both, never a fork of the code;
``bis:A+B`` applies A's settings, then B's. ``variant_settings`` turns a
variant name into the parameters, and the ``bis`` factory registered here
builds the striker from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.base import Agent
from agents.bis.shaping import ShapingParams
from agents.bis.templates import Templates
from agents.registry import register


@dataclass(frozen=True, slots=True)
class ExecutionParams:
    execution: str = "target"  # "target" (drive to the tactic's target pose) or "mean"
    psi: float = 0.4
    # "bayes" (equation 12), "sample" (a draw from eq. 12's posterior) or "random" (ablation)
    selection: str = "bayes"
    # (The keeper part of a target region is ShapingParams.keeper_sd, one test for all.)
    # Bring the keeper's delayed pose forward to now (see BisStriker._keeper_now).
    predict_keeper: bool = True
    # The striker part: its heading within this of the region's mean heading.
    heading_tol: float = 0.08  # rad
    # A moving tactic ends after dt or, with end_early, once its target pose is this near.
    end_early: bool = True
    reached_pos: float = 0.04  # m
    reached_angle: float = 0.08  # rad
    # A waiting tactic (mean input below psi): hold still, or drive to its target pose.
    hold_still: bool = False
    feed_forward: float = 1.0  # weight of the tactic's mean input added to the feedback
    # Fallback along the tactic graph when no sampled sequence reaches a target.
    descend: bool = True
    # Equation 13 measures the keeper on the pose estimate equation 4 uses
    # ("estimate": brought forward to now) or on the pose as received ("received").
    respond_on: str = "estimate"
    # The last shot (issue 21): from ``time_limit_s - last_shot_s`` on, the striker
    # lines up for the shot likeliest to score (``ShotModel.best_aim``) and takes
    # it, whatever the target test says. The trial's limit is not in the
    # Observation; 60 s is TrialConfig's and the server's default.
    time_limit_s: float = 60.0
    last_shot_s: float = 10.0


@dataclass(frozen=True, slots=True)
class Variant:
    """A named setting of the parameters (never a fork of the code)."""

    doc: str
    shaping: dict[str, Any]
    execution: dict[str, Any]
    delta: float | None = None  # relearn the shipped demonstrations with this delta


# ``bis:A+B`` combines named variants; ``bis`` alone is DEFAULT_VARIANT.
VARIANTS: dict[str, Variant] = {
    "no-update": Variant("no belief updates (eqs. 13 and 14 off)", {"learn": False}, {}),
    "random": Variant(
        "a uniformly random sampled sequence instead of eq. 12", {}, {"selection": "random"}
    ),
    "mean": Variant(
        "the paper's literal execution: each tactic's mean action for dt",
        {},
        {"execution": "mean"},
    ),
    "two-sided": Variant(
        "eq. 4 and Algorithm 1 with target regions' full Gaussian in y' (before issue 13)",
        {"one_sided": False},
        {},
    ),
    "m8": Variant(
        "eq. 13's bound m at least 8: responses averaged, not replaced", {"min_bound": 8}, {}
    ),
    "exec-dt": Variant(
        "eq. 6 over each tactic's mean executed duration", {"eq6_duration": "executed"}, {}
    ),
    "u3": Variant("a new sequence every 3 tactics (u = 3)", {"u": 3}, {}),
    "fine": Variant("regions at the paper's granularity: delta 1.0, 133 regions", {}, {}, 1.0),
    "full-dt": Variant("every moving tactic runs its whole dt", {}, {"end_early": False}),
    "save-dive": Variant(
        "a save counts as a dive in the dive belief (the keeper reached the shot)",
        {"save_is_dive": True},
        {},
    ),
    "forget": Variant(
        "the learned mobility, reaction and dive statistics decay by 0.7 per trial",
        {"forget": 0.7},
        {},
    ),
    "reset": Variant(
        "eqs. 13 and 14 back to the templates after each trial (learning within a trial)",
        {"reset_trial": True},
        {},
    ),
    "sample": Variant(
        "eq. 12 sampled: a sequence drawn from the posterior, not its argmax",
        {},
        {"selection": "sample"},
    ),
}
DEFAULT_VARIANT: tuple[str, ...] = ()
# Parts that change only the belief updates: with no-update they change nothing.
LEARNING_ONLY = frozenset({"m8", "exec-dt", "save-dive", "forget", "reset"})

_RELEARNED: dict[float, Templates] = {}


def relearned(delta: float) -> Templates:
    """The shipped demonstrations learned again with region threshold ``delta`` (cached)."""
    if delta not in _RELEARNED:
        from agents.bis.demonstrations import load_demonstrations
        from agents.bis.templates import DEFAULT_DEMONSTRATIONS, LearnParams, data_path, learn

        demos = load_demonstrations(data_path(DEFAULT_DEMONSTRATIONS))
        _RELEARNED[delta] = learn(demos, LearnParams(delta=delta))
    return _RELEARNED[delta]


def variant_settings(variant: str | None) -> tuple[ShapingParams, ExecutionParams, float | None]:
    """The parameters of ``bis[:A+B...]``; ValueError naming the unknown part."""
    tokens = list(DEFAULT_VARIANT) if variant is None else [v for v in variant.split("+") if v]
    if variant is not None and not tokens:
        raise ValueError(f"empty bis variant {variant!r}")
    shaping: dict[str, Any] = {}
    execution: dict[str, Any] = {}
    delta = None
    for tok in tokens:
        v = VARIANTS.get(tok)
        if v is None:
            raise ValueError(f"unknown bis variant {tok!r}; known: {', '.join(VARIANTS)}")
        shaping.update(v.shaping)
        execution.update(v.execution)
        delta = v.delta if v.delta is not None else delta
    return ShapingParams(**shaping), ExecutionParams(**execution), delta


def _factory(variant: str | None, templates: Templates | None = None) -> Agent:
    """``templates``: play from these instead of the shipped ones (``arena ... --templates``).

    A variant that relearns the regions (``fine``) relearns the shipped
    demonstrations; with ``templates`` given, those are played as they are.
    """
    from agents.bis.striker import BisStriker  # the agent imports its parameters from here

    params, execution, delta = variant_settings(variant)
    if templates is None and delta is not None:
        templates = relearned(delta)
    return BisStriker(params, execution, templates)


register("bis", _factory, templated=True)
