"""Demonstrations from traces, files and SQLite; template learning and its file; arena learn."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pymunk
import pytest

from agents.bis import templates as tpl
from agents.bis.demonstrations import (
    DemonstrationError,
    from_trace,
    from_trace_json,
    load_demonstrations,
)
from agents.bis.recording import experienced_subjects
from agents.human_model import Subject
from agents.registry import make_agent
from arena_cli.main import main
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.robots import ball_in_reach
from arena_core.rollout import iter_set
from arena_core.types import Outcome, TrialConfig


@pytest.fixture(scope="module")
def played() -> list[tuple[dict[str, object], str]]:
    """Four human-model trials against HAG, as the server would store them."""
    out = []
    for p in iter_set(make_agent("human-model:14"), make_agent("hag"), 4, 5):
        out.append((p.trace.to_json(), p.result.outcome.value))
    return out


def test_from_trace_and_its_json_agree(played: list[tuple[dict[str, object], str]]) -> None:
    doc, outcome = played[0]
    d = from_trace_json(doc, "t")  # outcome from the trace's events
    assert d.outcome is Outcome(outcome)
    assert d.successful == (outcome == "goal")
    assert d.striker.shape == (len(d.times), 3) and d.inputs.shape[1] == 4
    assert d.striker[0].tolist() == pytest.approx([2.7, 0.0, 0.0], abs=1e-9)


def test_annotation_overrides_the_outcome(played: list[tuple[dict[str, object], str]]) -> None:
    doc, _ = played[0]
    assert from_trace_json({"trace": doc, "successful": True}).successful
    assert not from_trace_json({**doc, "successful": False}).successful


def test_directory_sources(tmp_path: Path, played: list[tuple[dict[str, object], str]]) -> None:
    for i, (doc, _) in enumerate(played):
        (tmp_path / f"t{i}.json").write_text(json.dumps({**doc, "successful": i % 2 == 0}))
    with gzip.open(tmp_path / "extra.json.gz", "wt") as f:
        json.dump([{**played[0][0], "successful": True}], f)
    assert len(load_demonstrations(tmp_path)) == 3  # t0, t2 and extra
    assert len(load_demonstrations(tmp_path, successful_only=False)) == 5
    # The server's own SQLite records: tests/bis/test_server_trials.py and
    # tests/flows/test_learning_loop.py (a database the running server wrote).


def test_bad_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DemonstrationError, match=r"bad\.json"):
        load_demonstrations(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"columns": ["t"], "rows": [[0.0]]}))
    with pytest.raises(DemonstrationError, match=r"wrong.json.*not a trace"):
        load_demonstrations(wrong)
    gz = tmp_path / "cut.json.gz"
    gz.write_bytes(gzip.compress(b'{"a": 1}')[:-6])
    with pytest.raises(DemonstrationError, match=r"cut\.json\.gz"):
        load_demonstrations(gz)
    with pytest.raises(DemonstrationError, match="no such file"):
        load_demonstrations(tmp_path / "missing")


def test_learn_save_load_round_trip(
    tmp_path: Path, played: list[tuple[dict[str, object], str]]
) -> None:
    demos = [from_trace_json({**d, "successful": True}) for d, _ in played]
    t = tpl.learn(demos)
    assert t.demonstrations == 4 and len(t.tactics) > 4
    # Every tactic belongs to exactly one shaping region.
    owned = sorted(i for r in t.regions for i in r.tactics)
    assert owned == list(range(len(t.tactics)))
    path = tmp_path / "t.json.gz"
    tpl.save(t, path)
    back = tpl.load(path)
    assert back.summary() == t.summary() and back.targets == t.targets
    assert back.params == t.params


def test_wrong_version_and_corrupt_templates(tmp_path: Path) -> None:
    p = tmp_path / "old.json"
    p.write_text(json.dumps({"format": tpl.FORMAT, "version": 0}))
    with pytest.raises(tpl.TemplateError, match=r"old.json.*version 0"):
        tpl.load(p)
    p.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(tpl.TemplateError, match="not a template file"):
        tpl.load(p)
    q = tmp_path / "broken.json.gz"
    q.write_bytes(b"\x1f\x8b garbage")
    with pytest.raises(tpl.TemplateError, match=r"broken\.json\.gz"):
        tpl.load(q)


def test_shipped_templates_load() -> None:
    t = tpl.load_default()
    s = t.summary()
    assert s["demonstrations"] >= 1 and s["regions"] >= 1 and s["target_regions"] >= 1
    shipped = load_demonstrations(tpl.data_path(tpl.DEFAULT_DEMONSTRATIONS))
    assert len(shipped) == t.demonstrations
    size = sum(tpl.data_path(n).stat().st_size for n in (tpl.DEFAULT_TEMPLATES,
                                                          tpl.DEFAULT_DEMONSTRATIONS))  # fmt: skip
    assert size < 1_000_000


def test_arena_learn(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine.json.gz"
    assert main(["learn", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    t = tpl.load(out)
    s = t.summary()
    expected = (f"demonstrations {s['demonstrations']}  tactics {s['tactics']}  "
                f"regions {s['regions']}  target regions {s['target_regions']}")  # fmt: skip
    assert expected in text
    assert t.summary() == tpl.load_default().summary()


def test_arena_learn_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    with pytest.raises(SystemExit) as e:
        main(["learn", "--demos", str(bad), "--out", str(tmp_path / "x.json")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("arena: error:") and "bad.json" in err and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main(["learn"])
    assert "--out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["learn", "--out", "x.json", "--c", "0.5"])
    assert "--c must be >= 1" in capsys.readouterr().err


def test_from_trace_in_process() -> None:
    p = next(iter_set(make_agent("human-model:2"), make_agent("hag"), 1, 0))
    d = from_trace(p.trace, p.result.outcome)
    assert d.successful == (p.result.outcome is Outcome.GOAL)
    assert len(d.times) == len(p.trace.rows)


def test_eq15_reach_is_the_foot_reach_unless_given() -> None:
    # Worked by hand from the field: a kick connects while the ball's centre lies in front of
    # the robot's centre by at most the body's radius (0.12 m), the ball's radius (0.0325 m,
    # the 65 mm ball) and the foot's reach beyond the body (0.10 m):
    # 0.12 + 0.0325 + 0.10 = 0.2525 m, the kicking distance of equation 15 by default.
    g = DEFAULT_GEOMETRY
    assert tpl.LearnParams().reach(g) == pytest.approx(0.2525, abs=1e-12)
    # It is where the core's kick stops connecting: a ball 1 mm inside is in reach, 1 mm out not.
    kick = TrialConfig().kick
    robot = pymunk.Body()  # at the origin, facing +x

    def in_reach(x: float) -> bool:
        return ball_in_reach(robot, (x, 0.0), g.robot_radius, g.ball_radius, kick.reach, 0.07)

    assert in_reach(0.2515) and not in_reach(0.2535)
    # The paper's 190 mm, when given, is used as it is.
    assert tpl.LearnParams(target_reach=0.19).reach(g) == 0.19


def test_demonstrators_are_the_most_skilled_subjects() -> None:
    who = experienced_subjects(10, 30)
    assert len(who) == 10 and who == sorted(who)
    skills = {n: Subject.of(n).skill for n in range(30)}
    assert min(skills[n] for n in who) > max(s for n, s in skills.items() if n not in who)
