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
from agents.policy import is_module_spec, is_policy_spec, policy_agent
from agents.strikers_baseline import CornerStriker, FeintStriker, RandomStriker
from arena_core.tick import NO_NEEDS, SeatNeeds, needs_of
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
# what the agent's class declares as seat_needs, read from the class, not an instance
_NEEDS: dict[str, SeatNeeds] = {
    "hag": HeuristicGoalkeeper.seat_needs,
    "corner": CornerStriker.seat_needs,
    "feint": FeintStriker.seat_needs,
    "random": RandomStriker.seat_needs,
}
_BUILT_NEEDS: dict[str, SeatNeeds] = {}  # read from a built agent, for entries without


def register(
    name: str,
    factory: Callable[..., Agent],
    templated: bool = False,
    needs: SeatNeeds | None = None,
) -> None:
    """``templated``: the factory takes ``(variant, templates)``, templates None for the shipped.

    ``needs``: the agent class's ``seat_needs``, so that ``seat_needs(name)`` reads it
    without building the agent; without it, ``seat_needs`` builds one once to read it.
    """
    if templated:
        _TEMPLATED[name] = factory
        _REGISTRY[name] = lambda variant: factory(variant, None)
    else:
        _REGISTRY[name] = factory
    _NEEDS.pop(name, None)
    _BUILT_NEEDS.clear()
    if needs is not None:
        _NEEDS[name] = needs


def unregister(name: str) -> None:
    """Remove ``name`` (tests that register an agent of their own take it away again)."""
    _REGISTRY.pop(name, None)
    _TEMPLATED.pop(name, None)
    _NEEDS.pop(name, None)
    _BUILT_NEEDS.clear()


def seat_needs(spec: str) -> SeatNeeds:
    """What the agent ``NAME[:VARIANT]`` asks of its seat (``arena_core.tick.SeatNeeds``).

    The one reader by name, for the server and ``--via``: a seat's agent name is
    all they have. A name the registry does not know (a remote seat's mere label,
    or a Python policy) needs nothing.
    """
    if is_policy_spec(spec):
        return NO_NEEDS
    _load_optional()
    name = spec.partition(":")[0]
    if name in _NEEDS:
        return _NEEDS[name]
    if name not in _REGISTRY:
        return NO_NEEDS
    if spec not in _BUILT_NEEDS:
        try:
            _BUILT_NEEDS[spec] = needs_of(make_agent(spec))
        except Exception:  # a variant its factory refuses: the server refuses the seat too
            _BUILT_NEEDS[spec] = NO_NEEDS
    return _BUILT_NEEDS[spec]


def uses_templates(spec: str) -> bool:
    """Whether the agent ``NAME[:VARIANT]`` plays from shaping templates."""
    _load_optional()
    return spec.partition(":")[0] in _TEMPLATED


def _load_optional() -> None:
    """Agents in modules of their own register themselves on import."""
    import importlib

    for module in (
        "agents.bis.variants",
        "agents.human_model",
        "agents.human_model_keeper",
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
    ``policies`` (the command line only): a Python callable ``module.path:function``,
    ``file.py:function`` or, when no agent has the name, ``module:function`` of a
    top-level module plays as a policy in the seat, ``@K`` after it for a decision
    every K ticks (``agents/policy.py``); a server never imports code because a
    request named it.
    """
    if is_policy_spec(spec):
        if not policies:
            raise ValueError(f"{spec!r}: Python policies are loaded by the command line only")
        return policy_agent(spec)
    _load_optional()
    name, _, variant = spec.partition(":")
    factory = _REGISTRY.get(name.partition("@")[0])
    if factory is not None and "@" in spec:
        raise ValueError(
            f"{spec!r}: a decision rate @K is for policies (module:function@K); "
            f"agent {name.partition('@')[0]!r} decides every tick"
        )
    if factory is None:
        known = ", ".join(sorted(_REGISTRY))
        if policies and is_module_spec(spec):  # mypol:act, as uvicorn's module:app
            return _top_level_policy(spec, known)
        raise ValueError(f"unknown agent {spec!r}; known: {known}")
    agent: Agent
    if templates is not None and name in _TEMPLATED:
        agent = _TEMPLATED[name](variant or None, templates)
    else:
        agent = factory(variant or None)
    if role is not None and role not in agent.roles:
        raise ValueError(f"agent {name!r} cannot play {role.value}")
    return agent


def _top_level_policy(spec: str, known: str) -> Agent:
    """``module:function[@K]`` of a top-level module: not an agent, so a policy, or an
    error that says it is neither."""
    module = spec.partition(":")[0]
    try:
        return policy_agent(spec)
    except ValueError as e:
        if f"no module {module!r}" in str(e):
            raise ValueError(
                f"unknown agent {spec!r}: no agent {module!r} (known: {known}) and no "
                f"module {module!r} to import a policy from"
            ) from None
        raise
