"""Shaping templates: the regions and tactics learned offline, and their file.

``learn(demos)`` runs section 3.2 end to end: tactics (equation 1), shaping
regions (equation 2), target regions (equation 15 and the clustered final
states). ``save``/``load`` keep them in a versioned JSON document (``.json`` or
``.json.gz``); a wrong format, a wrong version or a corrupt file raises
``TemplateError`` with one line naming the file.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from agents.bis import regions as reg
from agents.bis import tactics as tac
from agents.bis.demonstrations import Demonstration
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.types import KickConfig

FORMAT = "shaping-arena-templates"
FORMAT_VERSION = 1
DEFAULT_TEMPLATES = "templates.json.gz"
DEFAULT_DEMONSTRATIONS = "demonstrations.json.gz"


class TemplateError(ValueError):
    """A template file that cannot be used; the message is one line."""


@dataclass(frozen=True, slots=True)
class LearnParams:
    psi: float = tac.PSI
    n_bar: float = tac.N_BAR
    c: float = tac.C_BOUND
    delta: float = reg.DELTA
    scales: tuple[float, ...] = tuple(float(s) for s in reg.SCALES)
    reg_fraction: float = reg.REG_FRACTION
    # Equation 15's kicking distance (the paper: 190 mm, the NAO's). None: the
    # core's real foot reach, robot radius + ball radius + KickConfig.reach
    # (0.2525 m): the demonstrators' scoring states lie 0.16-0.23 m from the
    # mark (localisation noise), so 0.19 m rejected half of them.
    target_reach: float | None = None

    def reach(self, geometry: FieldGeometry) -> float:
        if self.target_reach is not None:
            return self.target_reach
        return geometry.robot_radius + geometry.ball_radius + KickConfig().reach

    def to_json(self) -> dict[str, Any]:
        return {
            "target_reach": self.target_reach,
            "psi": self.psi,
            "n_bar": self.n_bar,
            "c": self.c,
            "delta": self.delta,
            "scales": list(self.scales),
            "reg_fraction": self.reg_fraction,
        }


@dataclass(frozen=True, slots=True)
class Templates:
    tactics: tuple[tac.Tactic, ...]
    regions: tuple[reg.Region, ...]
    params: LearnParams = field(default_factory=LearnParams)
    demonstrations: int = 0
    longest_demo_tactics: int = 0  # max |q| in tactics: the paper's L_S
    learn_seconds: float = 0.0

    @property
    def targets(self) -> list[int]:
        return [i for i, r in enumerate(self.regions) if r.target]

    @property
    def largest_tactic_set(self) -> int:
        """max |rho.{tau}|: the paper's N_S."""
        return max((len(r.tactics) for r in self.regions), default=0)

    def summary(self) -> dict[str, int]:
        return {
            "demonstrations": self.demonstrations,
            "tactics": len(self.tactics),
            "regions": len(self.regions),
            "target_regions": len(self.targets),
        }


def learn(
    demos: Sequence[Demonstration],
    params: LearnParams | None = None,
    geometry: FieldGeometry = DEFAULT_GEOMETRY,
) -> Templates:
    """Templates from successful demonstrations (section 3.2)."""
    p = params or LearnParams()
    if not demos:
        raise TemplateError("no successful demonstrations to learn from")
    start = time.perf_counter()
    scales = np.array(p.scales, dtype=float)
    tactics = tac.extract_all(demos, p.psi, p.c, p.n_bar)
    isr = reg.shaping_regions(tactics, p.delta, scales, p.reg_fraction)
    finals = reg.final_target_regions(tactics, p.delta, scales, p.reg_fraction)
    regions = reg.with_targets(isr, finals, geometry.penalty_mark, p.reach(geometry))
    per_demo = [sum(1 for t in tactics if t.demo == i) for i in range(len(demos))]
    return Templates(
        tuple(tactics),
        tuple(regions),
        p,
        len(demos),
        max(per_demo),
        time.perf_counter() - start,
    )


def _r(a: np.ndarray, nd: int = 5) -> list[Any]:
    out: list[Any] = np.round(np.asarray(a, dtype=float), nd).tolist()
    return out


def to_json(t: Templates) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "params": t.params.to_json(),
        "demonstrations": t.demonstrations,
        "longest_demo_tactics": t.longest_demo_tactics,
        "tactics": [
            {
                "is": _r(x.input_state),
                "ts": _r(x.target_state),
                "a": _r(x.action),
                "dt": round(x.dt, 5),
                "r": _r(x.responses),
                "m": int(x.bound),
                "demo": int(x.demo),
                "last": bool(x.last),
            }
            for x in t.tactics
        ],
        "regions": [
            {
                "mu": _r(r.mean, 6),
                "cov": _r(r.cov, 8),
                "tactics": [int(i) for i in r.tactics],
                "target": bool(r.target),
            }
            for r in t.regions
        ],
    }


def from_json(doc: Any, where: str = "templates") -> Templates:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise TemplateError(f"{where}: not a template file (format {FORMAT!r} expected)")
    if doc.get("version") != FORMAT_VERSION:
        raise TemplateError(
            f"{where}: template format version {doc.get('version')!r}, expected {FORMAT_VERSION}; "
            "relearn with `arena learn`"
        )
    try:
        p = doc["params"]
        params = LearnParams(
            float(p["psi"]), float(p["n_bar"]), float(p["c"]), float(p["delta"]),
            tuple(float(s) for s in p["scales"]), float(p["reg_fraction"]),
            None if p.get("target_reach") is None else float(p["target_reach"]),
        )  # fmt: skip
        tactics = tuple(
            tac.Tactic(
                np.array(x["is"], dtype=float).reshape(6),
                np.array(x["ts"], dtype=float).reshape(6),
                np.array(x["a"], dtype=float).reshape(3),
                float(x["dt"]),
                np.array(x["r"], dtype=float).reshape(-1, 3),
                int(x["m"]),
                int(x["demo"]),
                bool(x["last"]),
            )
            for x in doc["tactics"]
        )
        regions = tuple(
            reg.Region(
                np.array(r["mu"], dtype=float).reshape(6),
                np.array(r["cov"], dtype=float).reshape(6, 6),
                tuple(int(i) for i in r["tactics"]),
                bool(r["target"]),
            )
            for r in doc["regions"]
        )
        out = Templates(
            tactics, regions, params, int(doc["demonstrations"]), int(doc["longest_demo_tactics"])
        )
    except (KeyError, TypeError, ValueError) as e:
        raise TemplateError(f"{where}: malformed template file ({type(e).__name__}: {e})") from None
    _check(out, where)
    return out


def _check(t: Templates, where: str) -> None:
    n = len(t.tactics)
    if not t.regions or n == 0:
        raise TemplateError(f"{where}: no regions or no tactics")
    for r in t.regions:
        if any(i < 0 or i >= n for i in r.tactics):
            raise TemplateError(f"{where}: a region names a tactic that does not exist")
        if not np.all(np.isfinite(r.cov)) or np.any(np.linalg.eigvalsh(r.cov) <= 0):
            raise TemplateError(f"{where}: a region covariance is not positive definite")
    if any(x.dt <= 0 or x.bound < 1 or not np.all(np.isfinite(x.responses)) for x in t.tactics):
        raise TemplateError(f"{where}: a tactic has a bad duration, bound or response")


def save(t: Templates, path: str | Path) -> None:
    text = json.dumps(to_json(t), separators=(",", ":"))
    p = Path(path)
    if p.name.endswith(".gz"):
        # mtime=0: the same templates give the same bytes, so regenerating diffs clean.
        with open(p, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
            f.write(text.encode("utf-8"))
    else:
        p.write_text(text, encoding="utf-8")


def digest(data: bytes) -> str:
    """What names a template file in results and records: sha256 of its bytes, first 12 hex."""
    return hashlib.sha256(data).hexdigest()[:12]


@dataclass(frozen=True, slots=True)
class TemplateFile:
    """Templates with the file they came from, so results can say which ones played."""

    path: Path
    digest: str
    templates: Templates

    @property
    def name(self) -> str:
        return self.path.name

    def ref(self) -> dict[str, str]:
        """``{"file": NAME, "sha256": DIGEST}``: what results JSON and records hold."""
        return {"file": self.name, "sha256": self.digest}


def load_file(path: str | Path) -> TemplateFile:
    """Read and check a template file once; TemplateError with one line naming the file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
        data = gzip.decompress(raw) if p.name.endswith(".gz") else raw
        doc = json.loads(data.decode("utf-8"))
    except (OSError, EOFError, zlib.error, UnicodeDecodeError, json.JSONDecodeError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        if isinstance(e, OSError) and e.strerror:
            reason = e.strerror
        raise TemplateError(f"{p}: cannot read templates: {reason}") from None
    return TemplateFile(p, digest(raw), from_json(doc, str(p)))


def load(path: str | Path) -> Templates:
    return load_file(path).templates


def data_path(name: str) -> Path:
    """A file shipped in ``agents/data`` (package data)."""
    return Path(str(resources.files("agents") / "data" / name))


def load_default() -> Templates:
    return default_file().templates


_DEFAULT_FILE: TemplateFile | None = None


def default_file() -> TemplateFile:
    """The shipped templates, read once per process."""
    global _DEFAULT_FILE
    if _DEFAULT_FILE is None:
        _DEFAULT_FILE = load_file(data_path(DEFAULT_TEMPLATES))
    return _DEFAULT_FILE
