"""Many independent trials stepped together: ``TrialBatch``, the batched core.

``TrialBatch(n, config)`` holds ``n`` slots; each slot plays one trial at a time
(``start(slot, seed, index)``), with its own seed, sensing noise, referee, events
and trace, and every trial's trace is bit-identical to ``PenaltyTrial``'s for the
same seed and actions (``PenaltyTrial`` stays the reference: tests/core/test_batch*.py
compare them row for row). A control tick of the whole batch:

  1. ``observations()``: the (n, 13) observation vectors of both sides
     (``agents.policy``'s layout, not clipped): the sensing model of ``sensing.py``
     done once for all the slots in numpy;
  2. ``step(striker_actions, keeper_actions)``: (n, 5) arrays ``[dx, dy, dtheta,
     kick, dive]``, sanitised as ``sanitize_action`` does; the walk model, the ball's
     rolling friction, d*, the referee's judgement and the trace row are array
     operations across the slots; what happens once a trial (a kick command, its
     contact, a dive) runs per slot with the scalar core's own code;
  3. the slots whose trials ended are returned; ``played(slot)`` gives the trial's
     ``TrialResult`` and ``Trace``, and the slot is free for ``start`` again.

Physics: one pymunk space per trial, as ``PenaltyTrial`` builds it (``field.py``),
stepped one after the other. Many fields in one space is cheaper to step, but a
field moved away from the origin computes in other floating-point numbers, and
fields on top of each other make every shape a candidate pair of every other
field's; neither is exact (docs/game.md, "Batched trials").

Exactness: numpy's ``sin``, ``cos``, ``tan`` and ``arctan2`` are the C library's on
this build and equal ``math``'s; this module checks that once on import
(``NUMPY_TRIG_EXACT``) and maps ``math``'s functions over the values otherwise.
``hypot`` is always ``math.hypot`` (CPython's own algorithm, not the C library's).

The package's modules, along the tick's seams: ``batch_math`` (the exact array
arithmetic), ``batch_sensing`` (noise blocks and observations), ``batch_physics`` (the
bodies' memory and the per-space stepping), ``batch_referee`` (d*, the judgement, the
trace rows), ``batch_trial`` (``TrialBatch``: slots, the tick's order, the rare per-slot
paths), ``batch_sets`` (``play_sets``: whole sets with batched and scalar players),
``batch_loop`` (which loop over the spaces runs: ``ARENA_BATCH_LOOP``) and ``batch_jit``
(that loop compiled with numba, when numba is installed: ``pip install
'shaping-arena[fast]'``; without it the same loop runs in Python, bit for bit alike).
"""

from arena_core.batch.batch_loop import loop_kind, prepare_loop
from arena_core.batch.batch_math import (
    ACTION_WIDTH,
    NUMPY_TRIG_EXACT,
    OBS_WIDTH,
    atan2,
    clip1,
    cos,
    hypot,
    sanitize_actions,
    sin,
    tan,
    wrap,
)
from arena_core.batch.batch_physics import BODY_LAYOUT
from arena_core.batch.batch_sensing import noise_block, sense_ended
from arena_core.batch.batch_sets import BatchPlayer, SetJob, is_batched, play_sets
from arena_core.batch.batch_trial import BatchPlayed, TrialBatch

__all__ = [
    "ACTION_WIDTH",
    "BODY_LAYOUT",
    "NUMPY_TRIG_EXACT",
    "OBS_WIDTH",
    "BatchPlayed",
    "BatchPlayer",
    "SetJob",
    "TrialBatch",
    "atan2",
    "clip1",
    "cos",
    "hypot",
    "is_batched",
    "loop_kind",
    "noise_block",
    "play_sets",
    "prepare_loop",
    "sanitize_actions",
    "sense_ended",
    "sin",
    "tan",
    "wrap",
]
