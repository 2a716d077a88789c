"""Small study protocols (docs/study.md) for the tests of the study page: few, short trials."""

from __future__ import annotations

from pathlib import Path


def protocol(*blocks: tuple[str, str, int, float], practice: int = 0, pause: float = 0.5) -> str:
    """A protocol of one block per ``(role, opponent, trials, time limit)``, in that order,
    each its own condition (``striker-hag``, ``keeper-bis``...); ``practice`` trials before
    the first block."""
    out = [
        "[study]",
        'name = "test"',
        'title = "A test study"',
        'consent = "You agree to a test."',
        'instructions = "Trials end by themselves."',
        f"intermission_s = {pause}",
    ]
    for i, (role, opponent, trials, limit) in enumerate(blocks):
        out += [
            "",
            "[[condition]]",
            f'name = "{role}-{opponent}"',
            f'role = "{role}"',
            f'opponent = "{opponent}"',
            f"time_limit_s = {limit}",
        ]
        if practice and i == 0:
            out += ["[[condition.block]]", f'name = "practice-{i}"', "practice = true"]
            out += [f"trials = {practice}"]
        out += ["[[condition.block]]", f'name = "block-{i}"', f"trials = {trials}"]
    return "\n".join(out) + "\n"


def write_protocol(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path
