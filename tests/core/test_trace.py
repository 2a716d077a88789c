"""The trace's flat storage reads back as rows, columns and actions, value for value."""

from __future__ import annotations

from arena_core.trace import COLUMNS, WIDTH, Trace
from arena_core.types import Action, Observation, Pose, Vec2


def _obs(tick: int, base: float) -> Observation:
    return Observation(
        tick,
        tick * 0.02,
        Pose(base, base + 1, 0.5),
        Pose(base + 2, base + 3, -0.5),
        Vec2(base + 4, base + 5),
        Vec2(base + 6, base + 7),
        False,
        False,
        0.2,
    )


def _two_ticks() -> Trace:
    trace = Trace()
    for tick in range(2):
        state = (Pose(1.0, 2.0, 0.1 * tick), Pose(4.0, 0.0, 3.0), Vec2(2.5, 0.0), Vec2(0.0, 0.0))
        sa = Action(1.0, -0.5, 0.25, kick=tick == 1)
        ka = Action(0.0, 0.75, 0.0, dive=-1 if tick == 1 else 0)
        trace.append(tick, tick * 0.02, state, sa, ka, _obs(tick, 10.0), _obs(tick, 20.0), None)
    return trace


def test_width_is_the_column_count_and_a_row_holds_one_tick() -> None:
    trace = _two_ticks()
    assert WIDTH == len(COLUMNS) == 43  # 2 + 2 poses + ball 4 + 2 actions + 2 observations + d*
    assert trace.ticks == 2 and len(trace.flat) == 2 * WIDTH
    row = dict(zip(COLUMNS, trace.rows[1], strict=True))
    # hand-checked against the values appended for tick 1
    assert row["tick"] == 1 and row["t"] == 0.02
    assert (row["striker_x"], row["striker_y"], row["striker_theta"]) == (1.0, 2.0, 0.1)
    assert row["striker_action_kick"] == 1 and row["keeper_action_dive"] == -1
    assert row["striker_obs_own_x"] == 10.0 and row["keeper_obs_ball_vy"] == 27.0
    assert row["d_star"] is None


def test_columns_and_actions_read_the_flat_list() -> None:
    trace = _two_ticks()
    assert trace.column("tick") == [0, 1]
    assert trace.column("striker_theta") == [0.0, 0.1]
    assert trace.actions("striker") == [
        Action(1.0, -0.5, 0.25, kick=False),
        Action(1.0, -0.5, 0.25, kick=True),
    ]
    assert trace.actions("keeper")[1].dive == -1


def test_to_json_rows_are_the_rows_as_lists() -> None:
    trace = _two_ticks()
    js = trace.to_json()
    assert js["columns"] == list(COLUMNS)
    assert js["rows"] == [list(r) for r in trace.rows]
