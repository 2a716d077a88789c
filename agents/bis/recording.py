"""The default demonstration set: human-model subjects against HAG, recorded.

The demonstrators are the most skilled ``demonstrators`` of the 30 subjects
(the paper's had prior experience with the robots). Each plays
``trials_per_subject`` trials against HAG in-process
(``arena_core.rollout``); every trial's trace goes through ``Trace.to_json()``
and ``demonstrations.from_trace_json``, the path a trial played by a person on
the server takes, and the successful ones (goals) are kept, in the order
played, up to ``max_demos`` (the paper kept 29). ``arena learn
--record-defaults`` writes the set and the templates learned from it into
``agents/data``.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.bis.demonstrations import Demonstration, from_trace_json
from agents.human_model import HumanModelStriker, Subject
from agents.registry import make_agent
from arena_core.rollout import iter_set

RECORD_SEED = 2013
SUBJECTS = 30
TRIALS_PER_SUBJECT = 10
MAX_DEMOS = 29
# The paper's demonstrators had "prior experience of the NAO robots" (section
# 5.1), unlike the varied 30 subjects it evaluated: the most skilled third.
DEMONSTRATORS = 10


def experienced_subjects(count: int = DEMONSTRATORS, population: int = SUBJECTS) -> list[int]:
    """The ``count`` most skilled of subjects 0..population-1, in subject order."""
    ranked = sorted(range(population), key=lambda n: -Subject.of(n).skill)
    return sorted(ranked[:count])


@dataclass(frozen=True, slots=True)
class RecordingPlan:
    seed: int = RECORD_SEED
    subjects: int = SUBJECTS
    demonstrators: int = DEMONSTRATORS
    trials_per_subject: int = TRIALS_PER_SUBJECT
    max_demos: int = MAX_DEMOS

    def to_json(self) -> dict[str, int | list[int]]:
        return {
            "seed": self.seed,
            "subjects": self.subjects,
            "demonstrators": experienced_subjects(self.demonstrators, self.subjects),
            "trials_per_subject": self.trials_per_subject,
            "max_demos": self.max_demos,
        }


def record(plan: RecordingPlan = RecordingPlan()) -> tuple[list[Demonstration], int]:
    """(successful demonstrations, trials played), subjects interleaved round by round.

    Rounds (trial k of every subject, then trial k + 1) spread the kept set over
    the subjects instead of filling it with the first subjects' goals.
    """
    who = experienced_subjects(plan.demonstrators, plan.subjects)
    sets = []
    for n in who:
        striker = HumanModelStriker(n)
        sets.append(iter_set(striker, make_agent("hag"), plan.trials_per_subject, plan.seed + n))
    kept: list[Demonstration] = []
    played = 0
    for _ in range(plan.trials_per_subject):
        for n, it in zip(who, sets, strict=True):
            trial = next(it)
            played += 1
            doc = trial.trace.to_json()
            doc["outcome"] = trial.result.outcome.value
            demo = from_trace_json(doc, f"human-model:{n} trial {trial.result.index}")
            if demo.successful:
                kept.append(demo)
            if len(kept) >= plan.max_demos:
                return kept, played
    return kept, played
