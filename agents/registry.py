"""Agents by name, as the command line and the server name them.

``make_agent("human-model:3")`` builds subject 3 of the human-model strikers;
a name's part after the colon is its variant. Later agents register here.
"""

from __future__ import annotations

from collections.abc import Callable

from agents.base import Agent
from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from agents.strikers_baseline import CornerStriker, FeintStriker, RandomStriker
from server.core.types import Role

Factory = Callable[[str | None], Agent]

_REGISTRY: dict[str, Factory] = {
    "hag": lambda variant: HeuristicGoalkeeper(),
    "corner": lambda variant: CornerStriker(),
    "feint": lambda variant: FeintStriker(),
    "random": lambda variant: RandomStriker(),
}


def register(name: str, factory: Factory) -> None:
    _REGISTRY[name] = factory


def _load_optional() -> None:
    """Agents in modules of their own register themselves on import."""
    import importlib

    for module in ("agents.bis.agent", "agents.human_model", "agents.goalkeeper_strategic"):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name is None or not module.startswith(e.name):
                raise


def names() -> list[str]:
    _load_optional()
    return sorted(_REGISTRY)


def make_agent(spec: str, role: Role | None = None) -> Agent:
    """Build an agent from ``NAME`` or ``NAME:VARIANT``; ValueError with a one-line reason."""
    _load_optional()
    name, _, variant = spec.partition(":")
    factory = _REGISTRY.get(name)
    if factory is None:
        raise ValueError(f"unknown agent {spec!r}; known: {', '.join(sorted(_REGISTRY))}")
    agent = factory(variant or None)
    if role is not None and role not in agent.roles:
        raise ValueError(f"agent {name!r} cannot play {role.value}")
    return agent
