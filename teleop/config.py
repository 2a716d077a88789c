"""The mapping table of ``arena teleop`` and its TOML file.

The table says which pad axis drives each action component (with its sign),
which buttons kick, dive and mark a trial, the dead zone, and the keys of the
keyboard fallback. ``DEFAULT_CONFIG`` is the paper's layout (section 4.1); a
file loaded with ``load_config`` changes any part of it. docs/teleop.md
documents the format; ``DEFAULT_TOML`` is the default table written as a file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from arena_core.protocol import STICK_DEAD_ZONE
from teleop.pad import AXES, BUTTONS, parse_control

# The one stick dead zone of the pad clients, defined in arena_core.protocol (the browser's
# gamepad reads the same value from the generated web/static/js/protocol.js): XInput's
# documented noise floor of the Xbox 360 pad's left stick, 0.24, for every stick axis.
DEFAULT_DEAD_ZONE = STICK_DEAD_ZONE


class ConfigError(Exception):
    """A bad mapping file: one line naming the file and what is wrong."""


@dataclass(frozen=True, slots=True)
class AxisBinding:
    """Action component = ``sign`` * pad ``axis`` (after the dead zone)."""

    axis: str
    sign: float

    def to_toml(self) -> str:
        return ("-" if self.sign < 0 else "") + self.axis


DEFAULT_KEYBOARD: Mapping[str, str] = MappingProxyType(
    {
        "w": "lefty-",  # forward
        "up": "lefty-",
        "s": "lefty+",  # backward
        "down": "lefty+",
        "a": "leftx-",  # step left
        "d": "leftx+",  # step right
        "q": "rightx-",  # turn counter-clockwise
        "left": "rightx-",
        "e": "rightx+",  # turn clockwise
        "right": "rightx+",
        "space": "a",  # kick (striker); dive towards the A/D side (keeper)
        "y": "y",  # mark the last trial successful
        "n": "x",  # mark the last trial not successful
        "g": "b",  # give the trial in play up (before the kick)
    }
)


@dataclass(frozen=True, slots=True)
class TeleopConfig:
    dead_zone: float = DEFAULT_DEAD_ZONE
    dx: AxisBinding = AxisBinding("lefty", -1.0)  # forward = stick up (SDL's +y is down)
    dy: AxisBinding = AxisBinding("leftx", -1.0)  # left = stick left
    dtheta: AxisBinding = AxisBinding("rightx", -1.0)  # counter-clockwise = stick left
    kick: str = "a"  # striker only
    dive: str = "a"  # keeper only: with the side the dy stick is pushed to
    mark_successful: str = "y"
    mark_unsuccessful: str = "x"
    concede: str = "b"  # give the trial in play up (the protocol's concede, before the kick)
    keyboard: Mapping[str, str] = field(default_factory=lambda: DEFAULT_KEYBOARD)


DEFAULT_CONFIG = TeleopConfig()

_SECTIONS = {"dead_zone", "axes", "buttons", "keyboard"}
_AXIS_KEYS = ("dx", "dy", "dtheta")
_BUTTON_KEYS = ("kick", "dive", "mark_successful", "mark_unsuccessful", "concede")


def _binding(text: object, key: str) -> AxisBinding:
    if not isinstance(text, str):
        raise ValueError(f'axes.{key} must be a string such as "-lefty", not {text!r}')
    sign = -1.0 if text.startswith("-") else 1.0
    axis = text[1:] if text[:1] in ("-", "+") else text
    if axis not in AXES:
        raise ValueError(f"axes.{key}: unknown axis {axis!r}; known: {', '.join(AXES)}")
    return AxisBinding(axis, sign)


def _check_keys(table: Mapping[str, Any], allowed: tuple[str, ...] | set[str], where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ValueError(f"unknown key(s) in {where}: {', '.join(unknown)}")


def _table(data: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise ValueError(f"[{name}] must be a table")
    return t


def parse_config(data: Mapping[str, Any], base: TeleopConfig = DEFAULT_CONFIG) -> TeleopConfig:
    """The config ``data`` (a parsed TOML document) makes of ``base``; ValueError if bad."""
    _check_keys(data, _SECTIONS, "the file (allowed: dead_zone, [axes], [buttons], [keyboard])")
    cfg = base
    if "dead_zone" in data:
        dz = data["dead_zone"]
        if isinstance(dz, bool) or not isinstance(dz, int | float) or not math.isfinite(dz):
            raise ValueError(f"dead_zone must be a number, not {dz!r}")
        if not 0.0 <= dz < 1.0:
            raise ValueError(f"dead_zone must be in [0, 1), not {dz}")
        cfg = replace(cfg, dead_zone=float(dz))
    axes = _table(data, "axes")
    _check_keys(axes, _AXIS_KEYS, "[axes]")
    for k, v in axes.items():
        cfg = replace(cfg, **{k: _binding(v, k)})  # type: ignore[arg-type]
    buttons = _table(data, "buttons")
    _check_keys(buttons, _BUTTON_KEYS, "[buttons]")
    for k, v in buttons.items():
        if v not in BUTTONS:
            raise ValueError(f"buttons.{k}: unknown button {v!r}; known: {', '.join(BUTTONS)}")
    cfg = replace(cfg, **dict(buttons))
    if "keyboard" in data:
        keys = _table(data, "keyboard")
        for k, v in keys.items():
            if not isinstance(v, str):
                raise ValueError(f"keyboard.{k} must be a string, not {v!r}")
            parse_control(v)
        cfg = replace(cfg, keyboard=MappingProxyType(dict(keys)))
    _check_consistent(cfg)
    return cfg


def _check_consistent(cfg: TeleopConfig) -> None:
    used = [cfg.dx.axis, cfg.dy.axis, cfg.dtheta.axis]
    if len(set(used)) < 3:
        raise ValueError(f"dx, dy and dtheta need three different axes, got {', '.join(used)}")
    marks = {cfg.mark_successful, cfg.mark_unsuccessful}
    if len(marks) < 2:
        raise ValueError("mark_successful and mark_unsuccessful must be different buttons")
    for action in ("kick", "dive"):
        if getattr(cfg, action) in marks:
            raise ValueError(f"buttons.{action} must not also be a mark button")
    if cfg.concede in marks | {cfg.kick, cfg.dive}:
        raise ValueError("buttons.concede must differ from kick, dive and the mark buttons")


def load_config(path: str | Path) -> TeleopConfig:
    """The mapping in TOML file ``path`` over the defaults; ConfigError with the reason."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    try:
        return parse_config(data)
    except ValueError as e:
        raise ConfigError(f"{p}: {e}") from None


def to_toml(cfg: TeleopConfig) -> str:
    """``cfg`` as a TOML file that ``load_config`` reads back to ``cfg``."""
    lines = [
        "# arena teleop mapping; see docs/teleop.md",
        f"dead_zone = {cfg.dead_zone}",
        "",
        '[axes]  # component = "axis" or "-axis" (SDL: stick up and stick left are negative)',
    ]
    lines += [f'{k} = "{getattr(cfg, k).to_toml()}"' for k in _AXIS_KEYS]
    lines += ["", "[buttons]"]
    lines += [f'{k} = "{getattr(cfg, k)}"' for k in _BUTTON_KEYS]
    lines += ["", "[keyboard]  # pygame key name = pad control it acts as"]
    lines += [f'"{k}" = "{v}"' for k, v in cfg.keyboard.items()]
    return "\n".join(lines) + "\n"


DEFAULT_TOML = to_toml(DEFAULT_CONFIG)
