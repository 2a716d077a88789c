"""Imports point down only, and no two modules share a file name (docs/architecture.md).

Layers, bottom first; a package may import its own modules and any lower layer, never a
package of its own layer or above. Imports inside functions count too: a lazy import
is still a dependency.
"""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

LAYERS: tuple[tuple[str, ...], ...] = (
    ("arena_core",),  # the game and the wire messages: no network, no clock
    ("agents",),  # players, and the network client they play through
    ("server", "web", "teleop"),  # the match server, the viewer and pages, the gamepad client
    ("tournament", "arena_env"),  # tournaments and reports; Gymnasium/PettingZoo environments
    ("arena_cli",),  # the `arena` command puts everything together
)
LAYER_OF = {package: i for i, layer in enumerate(LAYERS) for package in layer}


def imported_packages(source: str) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            found.add(node.module.split(".")[0])
    return found & set(LAYER_OF)


def wrong_imports(package: str, source: str) -> list[str]:
    """The imports of ``source`` (a module of ``package``) that point sideways or up."""
    mine = LAYER_OF[package]
    return sorted(p for p in imported_packages(source) if p != package and LAYER_OF[p] >= mine)


def modules() -> list[tuple[str, Path]]:
    return [(p, f) for p in LAYER_OF for f in sorted((REPO / p).rglob("*.py"))]


def test_every_package_of_the_repository_has_a_layer() -> None:
    packages = {p.name for p in REPO.iterdir() if (p / "__init__.py").exists()} - {"tests"}
    assert packages == set(LAYER_OF)


def test_imports_point_down_only() -> None:
    wrong = [
        f"{f.relative_to(REPO)} imports {', '.join(bad)}"
        for package, f in modules()
        if (bad := wrong_imports(package, f.read_text()))
    ]
    assert wrong == []


@pytest.mark.parametrize(
    ("package", "source", "bad"),
    [
        ("agents", "from server.records import Records", ["server"]),
        ("arena_core", "def f():\n    import agents.registry", ["agents"]),
        ("server", "import web.viewer", ["web"]),  # sideways: same layer
        ("tournament", "from server.matches import Match\nfrom agents import base", []),
        ("arena_cli", "from tournament import runner", []),
    ],
)
def test_the_check_sees_an_upward_or_sideways_import(
    package: str, source: str, bad: list[str]
) -> None:
    assert wrong_imports(package, source) == bad


def test_no_two_modules_share_a_file_name() -> None:
    names = Counter(f.name for _, f in modules() if f.name not in ("__init__.py", "__main__.py"))
    assert [n for n, k in names.items() if k > 1] == []
