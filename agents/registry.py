"""Agents by name, as the command line and the server name them.

``make_agent("human-model:3")`` builds subject 3 of the human-model strikers;
a name's part after the colon is its variant. Later agents register here.
An agent that plays from shaping templates (BIS) registers with
``templated=True``; ``make_agent(spec, templates=...)`` hands it other
templates than the shipped ones, and ignores them for every other agent.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from agents.base import Agent
from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from agents.policy import is_policy_spec, policy_agent
from agents.strikers_baseline import CornerStriker, FeintStriker, RandomStriker
from arena_core.types import Role

if TYPE_CHECKING:
    from agents.bis.templates import Templates

Factory = Callable[[str | None], Agent]
TemplatedFactory = Callable[[str | None, "Templates | None"], Agent]

_REGISTRY: dict[str, Factory] = {
    "hag": lambda variant: HeuristicGoalkeeper(),
    "corner": lambda variant: CornerStriker(),
    "feint": lambda variant: FeintStriker(),
    "random": lambda variant: RandomStriker(),
}


_TEMPLATED: dict[str, TemplatedFactory] = {}


def register(name: str, factory: Callable[..., Agent], templated: bool = False) -> None:
    """``templated``: the factory takes ``(variant, templates)``, templates None for the shipped."""
    if templated:
        _TEMPLATED[name] = factory
        _REGISTRY[name] = lambda variant: factory(variant, None)
    else:
        _REGISTRY[name] = factory


def unregister(name: str) -> None:
    """Remove ``name`` (tests that register an agent of their own take it away again)."""
    _REGISTRY.pop(name, None)
    _TEMPLATED.pop(name, None)


def uses_templates(spec: str) -> bool:
    """Whether the agent ``NAME[:VARIANT]`` plays from shaping templates."""
    _load_optional()
    return spec.partition(":")[0] in _TEMPLATED


def _load_optional() -> None:
    """Agents in modules of their own register themselves on import."""
    import importlib

    for module in (
        "agents.bis.striker",
        "agents.human_model",
        "agents.goalkeeper_strategic",
        "agents.goalkeeper_variants",
    ):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name is None or not module.startswith(e.name):
                raise


def names() -> list[str]:
    _load_optional()
    return sorted(_REGISTRY)


def make_agent(
    spec: str,
    role: Role | None = None,
    templates: Templates | None = None,
    policies: bool = False,
) -> Agent:
    """Build an agent from ``NAME`` or ``NAME:VARIANT``; ValueError with a one-line reason.

    ``templates``: for an agent that uses them (``uses_templates``), play from
    these instead of the shipped ones; other agents do not take any.
    ``policies`` (the command line only): a Python callable ``module.path:function``
    or ``file.py:function`` plays as a policy in the seat (``agents/policy.py``); a
    server never imports code because a request named it.
    """
    if is_policy_spec(spec):
        if not policies:
            raise ValueError(f"{spec!r}: Python policies are loaded by the command line only")
        return policy_agent(spec)
    _load_optional()
    name, _, variant = spec.partition(":")
    factory = _REGISTRY.get(name)
    if factory is None:
        raise ValueError(f"unknown agent {spec!r}; known: {', '.join(sorted(_REGISTRY))}")
    agent: Agent
    if templates is not None and name in _TEMPLATED:
        agent = _TEMPLATED[name](variant or None, templates)
    else:
        agent = factory(variant or None)
    if role is not None and role not in agent.roles:
        raise ValueError(f"agent {name!r} cannot play {role.value}")
    return agent
