"""The mapping file: a good file changes the table, a bad one says what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from arena_core.types import Action, Role
from teleop.config import (
    DEFAULT_CONFIG,
    DEFAULT_TOML,
    AxisBinding,
    ConfigError,
    load_config,
    to_toml,
)
from teleop.mapping import PadMapper
from teleop.pad import state


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "pad.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_default_file_reads_back_to_the_default_table(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, DEFAULT_TOML)) == DEFAULT_CONFIG


def test_empty_file_is_the_default_table(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, "")) == DEFAULT_CONFIG


def test_a_file_changes_only_what_it_names(tmp_path: Path) -> None:
    cfg = load_config(
        write(
            tmp_path,
            """
            dead_zone = 0.1
            [axes]
            dtheta = "rightx"      # inverted turning
            [buttons]
            kick = "rightshoulder"
            """,
        )
    )
    assert cfg.dead_zone == 0.1
    assert cfg.dtheta == AxisBinding("rightx", 1.0)
    assert cfg.dx == DEFAULT_CONFIG.dx and cfg.dive == "a"
    assert to_toml(cfg) != DEFAULT_TOML
    assert load_config(write(tmp_path, to_toml(cfg))) == cfg
    a = PadMapper(Role.STRIKER, cfg).map(state({"rightx": 0.55}, ("rightshoulder",))).action
    assert a._replace(dtheta=0.0) == Action(kick=True)
    assert a.dtheta == pytest.approx(0.5)  # (0.55 - 0.1) / 0.9


def test_keyboard_table_replaces_the_default_keys(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, '[keyboard]\ni = "lefty-"\nreturn = "a"\n'))
    assert dict(cfg.keyboard) == {"i": "lefty-", "return": "a"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("dead_zone = ", "not valid TOML"),
        ("deadzone = 0.2", r"unknown key\(s\) in the file .*: deadzone"),
        ("dead_zone = 1.0", r"dead_zone must be in \[0, 1\)"),
        ("dead_zone = -0.1", r"dead_zone must be in \[0, 1\)"),
        ("dead_zone = 'big'", "dead_zone must be a number"),
        ("dead_zone = true", "dead_zone must be a number"),
        ("dead_zone = nan", "dead_zone must be a number"),
        ("axes = 3", r"\[axes\] must be a table"),
        ("[axes]\ndz = 'lefty'", r"unknown key\(s\) in \[axes\]: dz"),
        ("[axes]\ndx = 'leftz'", "axes.dx: unknown axis 'leftz'"),
        ("[axes]\ndx = '--lefty'", "axes.dx: unknown axis '-lefty'"),
        ("[axes]\ndx = 1", "axes.dx must be a string"),
        ("[axes]\ndx = 'leftx'", "three different axes"),
        ("[buttons]\nkick = 'z'", "buttons.kick: unknown button 'z'"),
        ("[buttons]\njump = 'b'", r"unknown key\(s\) in \[buttons\]: jump"),
        ("[buttons]\nmark_unsuccessful = 'y'", "must be different buttons"),
        ("[buttons]\nkick = 'y'", "buttons.kick must not also be a mark button"),
        ("[keyboard]\nw = 'forward'", "unknown pad control 'forward'"),
        ("[keyboard]\nw = 3", "keyboard.w must be a string"),
    ],
)
def test_bad_files_name_the_file_and_the_reason(tmp_path: Path, text: str, message: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as e:
        load_config(p)
    assert str(e.value).startswith(f"{p}: ")
    assert "\n" not in str(e.value)


def test_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="not a UTF-8 text file"):
        load_config(p)
