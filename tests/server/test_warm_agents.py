"""The server prepares the BIS striker before its first match (server.app.warm_agents):
a BIS reset in a match then imports nothing on the tick loop."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

CHECK = textwrap.dedent(
    """
    import sys
    from server.app import warm_agents
    from agents import registry
    from agents.bis import compiled
    from arena_core.geometry import DEFAULT_GEOMETRY
    from arena_core.types import Role

    from agents.bis.sampling import kernel

    warm_agents()
    kernel(wait=None)  # a cold cache compiles for longer than the server waits
    before = set(sys.modules)
    agent = registry.make_agent("bis", Role.STRIKER, None)
    agent.reset(DEFAULT_GEOMETRY, Role.STRIKER, 7)
    print("new modules:", sorted(set(sys.modules) - before))
    print("numba loaded:", "numba" in sys.modules, "enabled:", compiled.enabled())
    """
)


def run(env_extra: dict[str, str]) -> str:
    env = {**os.environ, **env_extra}
    out = subprocess.run(
        [sys.executable, "-c", CHECK], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_a_bis_reset_after_the_warm_up_loads_nothing() -> None:
    got = run({})
    assert "new modules: []" in got
    if "enabled: True" in got:  # numba installed: it was loaded by the warm-up, not the match
        assert "numba loaded: True" in got


def test_the_warm_up_serves_the_numpy_passes_too() -> None:
    got = run({"ARENA_BIS_KERNEL": "python"})
    assert "new modules: []" in got and "enabled: False" in got
