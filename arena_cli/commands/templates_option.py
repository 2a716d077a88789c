"""``--templates PATH``: the BIS striker plays from a template file of ``arena learn``.

Shared by ``arena play|tournament|report|agent|serve``. A file that cannot be
read, or is not a template file, ends the command with one line
(``arena: error: PATH: ...``, status 2) before anything plays. Results name
the templates a striker used by file name and content digest
(``{"file": "mine.json.gz", "sha256": "<12 hex>"}``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from arena_cli.errors import UsageError

if TYPE_CHECKING:  # the templates need scipy: imported when a command runs, not to parse it
    from agents.base import Agent
    from agents.bis.templates import TemplateFile


def add_templates_option(p: argparse.ArgumentParser, many: bool = False) -> None:
    if many:
        p.add_argument(
            "--templates",
            metavar="PATH",
            action="append",
            default=[],
            help="a template file of arena learn for the BIS seats; repeatable: the first is "
            "the default, the lobby can pick the others (default: the shipped templates)",
        )
        return
    p.add_argument(
        "--templates",
        metavar="PATH",
        help="shaping templates for the BIS striker, from arena learn (default: the shipped ones)",
    )


def templates_from(path: str | None) -> TemplateFile | None:
    """The ``--templates`` file, read and checked; a bad file is a usage error."""
    if path is None:
        return None
    from agents.bis.templates import TemplateError, load_file

    try:
        return load_file(path)
    except TemplateError as e:
        raise UsageError(str(e)) from None


def templates_used(spec: str, given: TemplateFile | None) -> dict[str, str] | None:
    """What results say of an agent's templates: file name and digest; None if it uses none."""
    from agents.bis.templates import default_file
    from agents.registry import uses_templates

    if not uses_templates(spec):
        return None
    return (given or default_file()).ref()


def check_templated(specs: list[str], given: TemplateFile | None) -> None:
    """``--templates`` with no agent that uses templates is a mistake worth one line."""
    from agents.registry import uses_templates

    if given is not None and not any(uses_templates(s) for s in specs):
        raise UsageError(
            f"--templates is for the BIS striker; no striker here plays from templates: "
            f"{', '.join(specs)}"
        )


def striker_with(spec: str, templates: TemplateFile) -> Agent:
    """The striker ``spec`` playing from ``templates`` (it must be one that uses them)."""
    from agents.registry import make_agent
    from arena_core.types import Role

    check_templated([spec], templates)
    try:
        return make_agent(spec, Role.STRIKER, templates.templates)
    except ValueError as e:
        raise UsageError(str(e)) from None
