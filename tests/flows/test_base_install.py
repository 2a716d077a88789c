"""The base install (``pip install .``, no extras) plays, in-process and over the network.

The extras' distributions, and everything only they pull in, are made unimportable in a
child process (a meta-path finder that raises ``ModuleNotFoundError`` for their modules),
which is what a machine with the base install alone sees. Which modules those are is read
from pyproject.toml and the installed distributions' own metadata, not from the code.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import tomllib
from functools import cache
from importlib import metadata

from tests.flows.conftest import ServeFactory
from tests.loopback import REPO

BASE_PACKAGES = ("arena_core", "agents")  # what a player imports: the core, protocol, agents

RUN_BLOCKED = """
import importlib.abc, sys
BLOCKED = set(sys.argv[1].split(","))
class NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, NotInstalled())
from arena_cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def _name(requirement: str) -> str:
    return re.split(r"[\s\[;<>=!~(]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-")


def _closure(names: set[str]) -> set[str]:
    """The distributions ``names`` need, transitively (markers of extras left out)."""
    seen: set[str] = set()
    todo = list(names)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue  # not installed here (a platform marker): nothing to block
        todo += [_name(r) for r in requires if "extra ==" not in r]
    return seen


@cache
def project() -> dict[str, list[str]]:
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extras = {k: v for k, v in meta["optional-dependencies"].items() if k not in ("dev", "all")}
    return {"base": meta["dependencies"], **extras}


@cache
def base_distributions() -> set[str]:
    return _closure({_name(r) for r in project()["base"]})


@cache
def blocked_modules() -> set[str]:
    extra = {_name(r) for k, v in project().items() if k != "base" for r in v}
    only_extras = _closure(extra) - base_distributions() - {"shaping-arena"}
    modules = metadata.packages_distributions()
    return {
        m
        for m, dists in modules.items()
        if {d.lower().replace("_", "-") for d in dists} <= only_extras and not m.startswith("_")
    }


def arena_base_only(*argv: str, timeout_s: float = 240) -> subprocess.CompletedProcess[str]:
    blocked = ",".join(sorted(blocked_modules()))
    return subprocess.run(
        [sys.executable, "-c", RUN_BLOCKED, blocked, *argv],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def test_the_blocked_set_is_what_the_extras_alone_install() -> None:
    blocked = blocked_modules()
    for module in ("fastapi", "uvicorn", "viser", "pygame", "matplotlib", "tqdm", "mcap"):
        assert module in blocked, module
    for module in ("numpy", "scipy", "pymunk", "pydantic", "websockets", "httpx", "msgspec"):
        assert module not in blocked, module


# Modules of the base packages that exist to use an extra (numba, the `fast` extra): each
# is imported only under ``try: ... except ImportError`` (checked below), so the base
# install runs without them (the numpy and Python paths, the same results).
OPTIONAL_MODULES = {"arena_core.batch.batch_jit"}


def _guarded(tree: ast.AST) -> set[int]:
    """ids of the import nodes inside a ``try`` whose handlers catch ImportError."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Try):
            continue
        caught = {
            n.id
            for h in node.handlers
            if h.type is not None
            for n in ast.walk(h.type)
            if isinstance(n, ast.Name)
        }
        if caught & {"ImportError", "ModuleNotFoundError"}:
            out |= {
                id(n)
                for stmt in node.body
                for n in ast.walk(stmt)
                if isinstance(n, ast.Import | ast.ImportFrom)
            }
    return out


def _imports(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom) and not node.level:
        mod = node.module or ""
        return [mod] + [f"{mod}.{a.name}" for a in node.names]
    return []


def test_the_base_packages_import_only_base_distributions() -> None:
    """Every third-party module arena_core and agents import belongs to the base install,
    but for optional imports (under ``except ImportError``) and the modules that only
    optional imports reach (OPTIONAL_MODULES, each imported nowhere else)."""
    allowed = base_distributions()
    owners = metadata.packages_distributions()
    local = {p.name for p in REPO.iterdir() if (p / "__init__.py").exists()}
    wrong: list[str] = []
    optional_seen: set[str] = set()
    for package in BASE_PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            module = ".".join(path.relative_to(REPO).with_suffix("").parts)
            tree = ast.parse(path.read_text())
            guarded = _guarded(tree)
            for node in ast.walk(tree):
                names = _imports(node)
                for name in names:
                    if name in OPTIONAL_MODULES:
                        optional_seen.add(name)
                        if id(node) not in guarded:
                            wrong.append(f"{module} imports {name} outside try/except ImportError")
                if module in OPTIONAL_MODULES or id(node) in guarded:
                    continue
                for top in {n.split(".")[0] for n in names}:
                    if top in sys.stdlib_module_names or top in local or top == "__future__":
                        continue
                    dists = {d.lower().replace("_", "-") for d in owners.get(top, [top])}
                    if not dists & allowed:
                        wrong.append(f"{path.relative_to(REPO)} imports {top} ({dists})")
    assert wrong == []
    assert optional_seen == OPTIONAL_MODULES  # each still used, so still checked


def test_arena_play_runs_on_the_base_install() -> None:
    res = arena_base_only("play", "--striker", "bis", "--keeper", "hag", "--trials", "1")
    assert res.returncode == 0, res.stderr
    assert re.search(r"^bis vs hag: [01]/1 goals", res.stdout, re.M), res.stdout


def test_arena_agent_bis_plays_a_server_match_on_the_base_install(
    arena_serve: ServeFactory,
) -> None:
    served = arena_serve()  # the server itself runs on the full install
    m = served.create(
        trials=2,
        clock="lockstep",
        seed=3,
        striker={"kind": "remote_agent", "agent": "bis"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    url = f"{served.url}/api/matches/{m['id']}"
    argv = ("agent", "--agent", "bis", "--role", "striker", "--url", url, "--json", "-")
    res = arena_base_only(*argv)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["end_reason"] == "set complete" and len(out["trials"]) == 2
    assert len(served.get(f"/api/matches/{m['id']}/trials")) == 2


def test_a_command_of_a_missing_extra_says_which_extra_to_install() -> None:
    res = arena_base_only("serve", "--port", "0")
    assert res.returncode == 2
    assert "'server' extra" in res.stderr and "pip install 'shaping-arena[server]'" in res.stderr
    assert "Traceback" not in res.stderr
    res = arena_base_only("report", "--quick")
    assert res.returncode == 2 and "'report' extra" in res.stderr, res.stderr
    listing = arena_base_only("--help")
    assert listing.returncode == 0 and "agent" in listing.stdout
    assert re.search(r"report\s+\(not installed", listing.stdout), listing.stdout


def test_pyproject_lists_what_the_docs_say() -> None:
    assert set(project()) >= {"base", "server", "viewer", "teleop", "report", "ray", "env"}
    readme = (REPO / "README.md").read_text()
    assert "pip install ." in readme, "the README tells how to install the base alone"
