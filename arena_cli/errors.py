"""What a subcommand raises for a bad argument found after parsing, and for a missing extra."""

from __future__ import annotations

# The optional dependencies, by the extra of pyproject.toml that installs them: a command
# that needs one of them says which extra to install instead of showing a traceback.
EXTRA_OF_MODULE = {
    "fastapi": "server",
    "starlette": "server",
    "uvicorn": "server",
    "uvloop": "server",
    "mcap": "server",
    "viser": "viewer",
    "pygame": "teleop",
    "matplotlib": "report",
    "tqdm": "report",
    "ray": "ray",
    "gymnasium": "env",
    "pettingzoo": "env",
}


class UsageError(Exception):
    """A bad argument found after parsing: reported like argparse's own errors."""


def missing_extra(e: ModuleNotFoundError) -> str | None:
    """The one-line answer to an optional dependency that is not installed, else None."""
    top = (e.name or "").split(".")[0]
    extra = EXTRA_OF_MODULE.get(top)
    if extra is None:
        return None
    return (
        f"this command needs {top}, which the '{extra}' extra installs: "
        f"pip install 'shaping-arena[{extra}]' (make run and make test install every extra)"
    )
