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


# The pure layers: the game and the match rules take their clock and their randomness from
# the caller and do no I/O, so they import none of these, nor (inside server/) a module that
# does. Modules of server/ that are pure, by the rule above.
NOT_PURE = frozenset({"asyncio", "time", "secrets", "sqlite3", "socket"})
PURE_SERVER = ("match_rules", "roster", "seats", "match_effects", "record_types")
# What they still import, to be gone: nothing since issue 25 item 2 (one match state machine:
# the clock and the token source injected, the effects free of server.records).
KNOWN_IMPURE: dict[str, set[str]] = {}


def stdlib_and_server_imports(source: str) -> tuple[set[str], set[str]]:
    """The top-level modules ``source`` imports, and the ``server.X`` modules among them."""
    top: set[str] = set()
    server: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            top.add(name.split(".")[0])
            parts = name.split(".")
            if (
                parts[0] == "server"
                and len(parts) > 1
                and (REPO / "server" / f"{parts[1]}.py").exists()
            ):
                server.add(parts[1])
    return top, server


def impure_imports(path: Path) -> set[str]:
    """What of ``NOT_PURE`` the module at ``path`` imports, itself or through server/."""
    top, server = stdlib_and_server_imports(path.read_text())
    found = top & NOT_PURE
    seen: set[str] = set()
    server -= set(PURE_SERVER)  # checked on their own
    while server - seen:
        name = (server - seen).pop()
        seen.add(name)
        t, s = stdlib_and_server_imports((REPO / "server" / f"{name}.py").read_text())
        found |= {f"{bad} (server.{name})" for bad in t & NOT_PURE}
        server |= s - set(PURE_SERVER)
    return found


def pure_modules() -> list[Path]:
    return sorted((REPO / "arena_core").rglob("*.py")) + [
        REPO / "server" / f"{m}.py" for m in PURE_SERVER
    ]


def test_the_pure_layers_import_no_clock_socket_or_database() -> None:
    found = {str(p.relative_to(REPO)): impure_imports(p) for p in pure_modules()}
    assert {p: bad for p, bad in found.items() if bad} == KNOWN_IMPURE


def test_the_purity_check_sees_a_lazy_and_a_server_internal_import(tmp_path: Path) -> None:
    lazy = tmp_path / "lazy.py"
    lazy.write_text("def f():\n    import time\n    from asyncio import sleep\n")
    assert impure_imports(lazy) == {"time", "asyncio"}
    inner = tmp_path / "inner.py"
    inner.write_text("from server.records import TrialRow\n")
    assert impure_imports(inner) == {"sqlite3 (server.records)", "time (server.records)"}


# The client core (issue 25 item 1), the mirror of the match rules, is pure as they are: of
# the project it reads arena_core only (checked above), and of the rest nothing of NOT_PURE.
CLIENT_CORE = ("agents/client_core.py", "agents/match_url.py")


@pytest.mark.parametrize("module", CLIENT_CORE)
def test_the_client_core_imports_no_clock_socket_or_database(module: str) -> None:
    source = (REPO / module).read_text()
    top, _ = stdlib_and_server_imports(source)
    assert top & NOT_PURE == set()
    assert imported_packages(source) <= {"arena_core"}
