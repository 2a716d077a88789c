"""The shaping-template files a server was given (``arena serve --templates PATH ...``).

Its in-process BIS seats play from the first file given, or from the shipped
templates when none was; a match's seat spec can name another of them
(``{"kind": "agent", "agent": "bis", "templates": "mine.json.gz"}``), and the
lobby lists them (``GET /api/templates``). The files are read once, when the
server starts, so a file changed on disk later changes nothing a match plays.
"""

from __future__ import annotations

from collections.abc import Sequence

from agents.bis.templates import TemplateFile, default_file
from agents.registry import uses_templates
from arena_core.protocol import TemplateSet, TemplatesRef

SHIPPED = "shipped"


class TemplateLibrary:
    def __init__(self, files: Sequence[TemplateFile] = ()) -> None:
        self.files: dict[str, TemplateFile] = {}
        for f in files:
            if f.name in self.files or f.name == SHIPPED:
                raise ValueError(f"two template files named {f.name!r}: give them other names")
            self.files[f.name] = f
        self.default = next(iter(self.files), SHIPPED)

    def _file(self, name: str) -> TemplateFile:
        if name == SHIPPED:
            return default_file()
        return self.files[name]

    def names(self) -> list[str]:
        return [*self.files, SHIPPED]

    def resolve(self, agent: str, name: str | None) -> TemplateFile | None:
        """The templates an ``agent`` seat plays from; None for an agent that uses none.

        ValueError (one line, answered as 422) for templates named for such an
        agent, or a name the server does not have.
        """
        if not uses_templates(agent):
            if name is not None:
                raise ValueError(f"agent {agent!r} plays from no templates")
            return None
        key = self.default if name is None else name
        if key not in self.names():
            raise ValueError(
                f"no templates {name!r} on this server; it has: {', '.join(self.names())}"
            )
        return self._file(key)

    def listing(self) -> list[TemplateSet]:
        out = []
        for name in self.names():
            f = self._file(name)
            s = f.templates.summary()
            out.append(
                TemplateSet(
                    name=name,
                    file=f.name,
                    sha256=f.digest,
                    default=name == self.default,
                    demonstrations=s["demonstrations"],
                    tactics=s["tactics"],
                    regions=s["regions"],
                    target_regions=s["target_regions"],
                )
            )
        return out


def ref_of(f: TemplateFile | None) -> TemplatesRef | None:
    return None if f is None else TemplatesRef(file=f.name, sha256=f.digest)
