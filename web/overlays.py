"""Overlays read from a BIS striker's annotation: shaping regions, targets, the plan.

A shaping region (equation 2 of the paper) is a normal distribution over the
joint state of both robots. The viewer draws its striker part and its keeper
part as the ellipses of the marginal covariance of (x, y), ``n_sigma`` standard
deviations out, in the field frame. Tactic sequences are drawn as the path
through their target states.

The annotation format belongs to the BIS agent (``agents/bis``); this reader
never raises: what it cannot read is left out of the drawing, so a new or
missing field costs an overlay, never the viewer. ``docs/viewer.md`` lists the
keys it looks for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

XY = tuple[float, float]
RegionTable = Mapping[str, Mapping[str, Any]]

# Where (x, y) of each robot sit in a joint state vector of a given length,
# when the annotation does not name its dimensions.
_DEFAULT_LAYOUT: dict[int, tuple[tuple[int, int] | None, tuple[int, int] | None]] = {
    2: ((0, 1), None),
    3: ((0, 1), None),
    4: ((0, 1), (2, 3)),
    6: ((0, 1), (3, 4)),
}
_STRIKER_NAMES = (("striker_x", "striker_y"), ("sx", "sy"), ("x", "y"), ("own_x", "own_y"))
_KEEPER_NAMES = (("keeper_x", "keeper_y"), ("kx", "ky"), ("opp_x", "opp_y"))


@dataclass(frozen=True, slots=True)
class Ellipse:
    """Centre, semi-axes (m) and the angle of the first axis from +x (rad)."""

    centre: XY
    a: float
    b: float
    angle: float

    def points(self, n: int = 48) -> np.ndarray:
        """``n`` points on the ellipse, shape (n, 2)."""
        s = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        c, sn = math.cos(self.angle), math.sin(self.angle)
        ex, ey = self.a * np.cos(s), self.b * np.sin(s)
        return np.stack(
            [self.centre[0] + c * ex - sn * ey, self.centre[1] + sn * ex + c * ey], axis=1
        )


def covariance_ellipse(mean: XY, cov: Sequence[Sequence[float]], n_sigma: float = 2.0) -> Ellipse:
    """The ``n_sigma`` ellipse of a 2x2 covariance; ValueError if it is not one."""
    m = np.asarray(cov, dtype=float)
    if m.shape != (2, 2) or not np.all(np.isfinite(m)):
        raise ValueError("covariance must be a finite 2x2 matrix")
    m = 0.5 * (m + m.T)
    values, vectors = np.linalg.eigh(m)  # ascending
    if values[0] < -1e-12:
        raise ValueError("covariance is not positive semi-definite")
    big, small = max(values[1], 0.0), max(values[0], 0.0)
    vx, vy = vectors[0, 1], vectors[1, 1]
    angle = math.atan2(vy, vx)
    # An axis direction is a line, not a ray: keep the angle in (-pi/2, pi/2].
    if angle <= -math.pi / 2:
        angle += math.pi
    elif angle > math.pi / 2:
        angle -= math.pi
    return Ellipse(
        (float(mean[0]), float(mean[1])),
        n_sigma * math.sqrt(big),
        n_sigma * math.sqrt(small),
        angle,
    )


@dataclass(frozen=True, slots=True)
class RegionShape:
    label: str
    striker: Ellipse | None
    keeper: Ellipse | None


@dataclass(frozen=True, slots=True)
class PlanStep:
    label: str
    striker: XY | None
    keeper: XY | None


@dataclass(frozen=True, slots=True)
class BisOverlay:
    current: RegionShape | None = None
    targets: tuple[RegionShape, ...] = ()
    expected_next: RegionShape | None = None
    plan: tuple[PlanStep, ...] = ()
    text: str = ""


def _first(d: Mapping[str, Any], *keys: str) -> Any:
    for k in keys:
        if k in d and d[k] is not None:
            return d[k]
    return None


def _floats(v: object) -> list[float] | None:
    if not isinstance(v, Sequence) or isinstance(v, str):
        return None
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError):
        return None
    return out if all(math.isfinite(x) for x in out) else None


def _layout(dims: object, n: int) -> tuple[tuple[int, int] | None, tuple[int, int] | None]:
    if isinstance(dims, Sequence) and not isinstance(dims, str) and len(dims) == n:
        names = [str(d) for d in dims]

        def find(candidates: tuple[tuple[str, str], ...]) -> tuple[int, int] | None:
            for x, y in candidates:
                if x in names and y in names:
                    return names.index(x), names.index(y)
            return None

        return find(_STRIKER_NAMES), find(_KEEPER_NAMES)
    return _DEFAULT_LAYOUT.get(n, (None, None))


def _marginal(
    mean: list[float], cov: list[list[float]] | None, ix: tuple[int, int] | None, n_sigma: float
) -> Ellipse | None:
    if ix is None:
        return None
    i, j = ix
    centre = (mean[i], mean[j])
    if cov is None:
        return Ellipse(centre, 0.0, 0.0, 0.0)
    try:
        sub = [[cov[i][i], cov[i][j]], [cov[j][i], cov[j][j]]]
        return covariance_ellipse(centre, sub, n_sigma)
    except (IndexError, ValueError, TypeError):
        return None


def _cov(v: object, n: int) -> list[list[float]] | None:
    if not isinstance(v, Sequence) or isinstance(v, str):
        return None
    flat = _floats(v)
    if flat is not None and len(flat) == n:  # a diagonal given as a vector of variances
        return [[flat[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
    rows = [_floats(r) for r in v]
    if len(rows) != n or any(r is None or len(r) != n for r in rows):
        return None
    return rows  # type: ignore[return-value]


def _split_state(v: object, dims: object) -> tuple[XY | None, XY | None]:
    """(striker xy, keeper xy) of a joint state given as a vector or as two poses."""
    if isinstance(v, Mapping):
        out: list[XY | None] = []
        for key in ("striker", "keeper"):
            p = v.get(key)
            xy = _floats(p[:2]) if isinstance(p, Sequence) and not isinstance(p, str) else None
            if isinstance(p, Mapping):
                xy = _floats([p.get("x"), p.get("y")])
            out.append((xy[0], xy[1]) if xy else None)
        return out[0], out[1]
    vec = _floats(v)
    if vec is None:
        return None, None
    si, ki = _layout(dims, len(vec))
    return (
        (vec[si[0]], vec[si[1]]) if si else None,
        (vec[ki[0]], vec[ki[1]]) if ki else None,
    )


class _Reader:
    def __init__(
        self, data: Mapping[str, Any], n_sigma: float, table: RegionTable | None = None
    ) -> None:
        self.data = data
        self.n_sigma = n_sigma
        self.dims = _first(data, "dims", "state_dims", "state_names")
        self.by_id: dict[str, Mapping[str, Any]] = dict(table or {})
        table = _first(data, "regions", "shaping_regions")
        if isinstance(table, Sequence) and not isinstance(table, str):
            for k, r in enumerate(table):
                if isinstance(r, Mapping):
                    self.by_id[str(_first(r, "id", "index", "name") or k)] = r
        elif isinstance(table, Mapping):
            self.by_id.update({str(k): r for k, r in table.items() if isinstance(r, Mapping)})

    def region(self, v: object) -> RegionShape | None:
        if isinstance(v, bool):
            return None
        ref_id = ""
        if isinstance(v, int | str):
            ref_id = str(v)
            ref = self.by_id.get(ref_id)
            if ref is None:
                return None
            v = ref
        if not isinstance(v, Mapping):
            return None
        mean = _floats(_first(v, "mean", "mu", "centre", "center"))
        if mean is None or len(mean) < 2:
            return None
        cov = _cov(_first(v, "cov", "covariance", "sigma", "Sigma"), len(mean))
        si, ki = _layout(_first(v, "dims", "state_names") or self.dims, len(mean))
        label = str(_first(v, "label", "name", "id", "index") or v.get("id") or ref_id)
        shape = RegionShape(
            label,
            _marginal(mean, cov, si, self.n_sigma),
            _marginal(mean, cov, ki, self.n_sigma),
        )
        return shape if shape.striker or shape.keeper else None

    def regions(self, v: object) -> tuple[RegionShape, ...]:
        if not isinstance(v, Sequence) or isinstance(v, str):
            return ()
        return tuple(r for r in (self.region(x) for x in v) if r is not None)

    def plan(self, v: object) -> tuple[PlanStep, ...]:
        if isinstance(v, Mapping):  # {"tactics": [...], "posterior": ...}
            v = _first(v, "tactics", "sequence", "steps")
        if not isinstance(v, Sequence) or isinstance(v, str):
            return ()
        steps = []
        for k, t in enumerate(v):
            if not isinstance(t, Mapping):
                continue
            target = _first(t, "expected_state", "target", "target_state", "ts")
            s, kp = _split_state(target, _first(t, "dims") or self.dims)
            label = str(_first(t, "label", "name", "id", "index") or k)
            steps.append(PlanStep(label, s, kp))
        return tuple(steps)

    def bis_current(self, data: Mapping[str, Any]) -> RegionShape | None:
        """agents/bis/striker.py's form: ``region_mean`` with the two 2x2 (x, y) blocks."""
        mean = _floats(data.get("region_mean"))
        if mean is None or len(mean) < 5:
            return None

        def block(key: str, i: int) -> Ellipse:
            centre = (mean[i], mean[i + 1])
            try:
                return covariance_ellipse(centre, data.get(key), self.n_sigma)  # type: ignore[arg-type]
            except (ValueError, TypeError):
                return Ellipse(centre, 0.0, 0.0, 0.0)

        label = str(data.get("region", ""))
        return RegionShape(
            label, block("region_cov_striker_xy", 0), block("region_cov_keeper_xy", 3)
        )

    def bis_plan(self, data: Mapping[str, Any]) -> tuple[PlanStep, ...]:
        """``sequence`` (tactic indices) with ``expected_regions``: each step ends in a region."""
        seq, nxt = data.get("sequence"), data.get("expected_regions")
        if not isinstance(seq, Sequence) or isinstance(seq, str):
            return ()
        ends = list(nxt) if isinstance(nxt, Sequence) and not isinstance(nxt, str) else []
        steps = []
        for k, tactic in enumerate(seq):
            if isinstance(tactic, Mapping):
                return ()  # tactic objects: the generic reader's form
            region = self.region(ends[k]) if k < len(ends) else None
            s = region.striker.centre if region and region.striker else None
            kp = region.keeper.centre if region and region.keeper else None
            to = f">{ends[k]}" if k < len(ends) else ""
            steps.append(PlanStep(f"t{tactic}{to}", s, kp))
        return tuple(steps)


def _bis_text(data: Mapping[str, Any]) -> str:
    parts = []
    if "region" in data and not isinstance(data["region"], Mapping):
        parts.append(f"region {data['region']}" + (" (target)" if data.get("in_target") else ""))
    if data.get("tactic") is not None and not isinstance(data["tactic"], Mapping | list):
        parts.append(f"tactic {data['tactic']}")
    p = data.get("posterior")
    if isinstance(p, int | float) and not isinstance(p, bool) and math.isfinite(p):
        parts.append(f"P {float(p):.2f}")
    if data.get("fallback") is True:
        parts.append("fallback")
    return " · ".join(parts)[:200]


def read_bis_annotation(
    data: object, n_sigma: float = 2.0, regions: RegionTable | None = None
) -> BisOverlay:
    """The overlay of one annotation; an empty overlay for anything unreadable.

    ``regions`` maps region ids to ``{"mean", "cov"}`` for annotations that name
    regions by index only (the BIS agent's targets and expected regions).
    """
    if not isinstance(data, Mapping):
        return BisOverlay()
    r = _Reader(data, n_sigma, regions)
    text = _first(data, "summary", "text", "status", "phase")
    if "region_mean" in data:
        current = r.bis_current(data)
    else:
        current = r.region(_first(data, "current_region", "region", "rho_t"))
    plan = r.plan(_first(data, "plan", "tactic_sequence"))
    if not plan:
        plan = r.bis_plan(data) or r.plan(_first(data, "sequence", "tactics"))
    return BisOverlay(
        current=current,
        targets=r.regions(_first(data, "target_regions", "targets")),
        expected_next=r.region(
            _first(data, "expected_next_region", "next_region", "expected_next")
        ),
        plan=plan,
        text=str(text)[:200] if text is not None else _bis_text(data),
    )


def bis_region_table() -> RegionTable | None:
    """The default BIS templates' regions by index, if the BIS agent and its file are here."""
    try:
        from agents.bis.templates import load_default

        t = load_default()
    except Exception:  # the agent and its templates file are optional for the viewer
        return None
    return {
        str(i): {"id": i, "mean": r.mean.tolist(), "cov": r.cov.tolist()}
        for i, r in enumerate(t.regions)
    }
