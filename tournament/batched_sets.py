"""Tournament sets played in a batch (``arena_core.batch``) where both agents allow it.

``play_batch_batched`` is ``tournament.sets.play_batch`` with the sets whose two agents
have a batched form (``agents.batched.batched``: HAG, ``feint``, ``corner``, a policy
that takes an (m, 13) array) played together in one ``TrialBatch`` of ``slots``, and
every other set played as ``play_set`` plays it. A set's record is the scalar one's
(the batch's traces are ``PenaltyTrial``'s, tests/core/test_batch.py), but for
``elapsed_s``: the batch's time shared among its sets by their trials. An agent that
raises in the batch replays the batch's sets one at a time, so the failure is the
scalar path's, naming the agent and the set (``SetFailure``).
"""

from __future__ import annotations

import time
from functools import partial

from agents.batched import BatchedAgent, PerSet, batched
from agents.registry import make_agent
from arena_core.batch import SetJob, play_sets
from arena_core.types import Role, TrialConfig
from tournament.plan import SetTask
from tournament.sets import (
    BatchResult,
    SetFailure,
    SetRecord,
    play_set,
    record_of,
    set_config,
)

SLOTS = 64


def batched_pair(task: SetTask) -> tuple[BatchedAgent, BatchedAgent, TrialConfig] | None:
    """The set's two batched agents and its trial config, or None if it plays scalar
    (an agent without a batched form, a template file, an agent that cannot be built:
    ``play_set`` then says why)."""
    if task.templates is not None:
        return None
    try:
        striker = make_agent(task.striker, Role.STRIKER, None, policies=True)
        keeper = make_agent(task.keeper, Role.KEEPER, None, policies=True)
    except Exception:  # the scalar path reports it, as it does for any set
        return None
    s, k = batched(striker), batched(keeper)
    if s is None or k is None:
        return None
    return s, k, set_config(task, striker, keeper)


def _play_group(
    tasks: list[SetTask], pairs: list[tuple[BatchedAgent, BatchedAgent]], cfg: TrialConfig
) -> list[SetRecord]:
    start = time.perf_counter()
    # the sets of one pairing share its two agents (each set its own generators): one
    # act a tick for all their slots instead of one a set
    shared: dict[tuple[str, str], tuple[BatchedAgent, BatchedAgent]] = {}
    jobs = []
    for t, (s, k) in zip(tasks, pairs, strict=True):
        ss, kk = shared.setdefault((t.striker, t.keeper), (s, k))
        jobs.append(SetJob(PerSet(ss), PerSet(kk), t.trials, t.seed))
    traces = any(t.d_star_every_s is not None for t in tasks)
    played = play_sets(jobs, SLOTS, cfg, keep_traces=traces, keep_annotations=False)
    elapsed = time.perf_counter() - start
    total = max(1, sum(t.trials for t in tasks))
    return [
        record_of(t, p, partial(float, elapsed * t.trials / total))
        for t, p in zip(tasks, played, strict=True)
    ]


def play_batch_batched(tasks: list[SetTask]) -> BatchResult:
    """``play_batch`` with the batchable sets in one batch per trial config; the
    records in the tasks' order."""
    groups: list[tuple[TrialConfig, list[int], list[tuple[BatchedAgent, BatchedAgent]]]] = []
    records: dict[int, SetRecord] = {}
    scalar: list[int] = []
    for i, t in enumerate(tasks):
        pair = batched_pair(t)
        if pair is None:
            scalar.append(i)
            continue
        s, k, cfg = pair
        for g_cfg, idx, agents in groups:
            if g_cfg == cfg:
                idx.append(i)
                agents.append((s, k))
                break
        else:
            groups.append((cfg, [i], [(s, k)]))
    for cfg, idx, agents in groups:
        group = [tasks[i] for i in idx]
        try:
            for i, r in zip(idx, _play_group(group, agents, cfg), strict=True):
                records[i] = r
        except Exception:  # replay one by one: the scalar path names the agent and the set
            scalar.extend(idx)
    done: list[SetRecord] = []
    for i in sorted(scalar):
        try:
            records[i] = play_set(tasks[i])
        except Exception as e:  # the sets before it, in the tasks' order, still count
            done = [records[j] for j in range(i) if j in records]
            return BatchResult(done, SetFailure.of(tasks[i], e))
    return BatchResult([records[i] for i in range(len(tasks))])
