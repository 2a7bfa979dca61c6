"""Results as frozen data: the JSON contract that reports, batch mode and other programs read.

Schema (``SCHEMA_VERSION``), all values SI with their unit beside them:

``{"schema": "afmcell.fit", "schema_version": 1,
   "input": {"path", "sha256", "index", "format", "deflection_signal_unit"},
   "versions": {"afmcell", "python", "numpy", "scipy", "lmfit", "numba"},
   "settings": {...}, "seed": int|null, "preprocessing": [{"step", "options", ...}],
   "stages": [{"name": "I"|"II"|"III", "present", "start", "end", "start_stderr",
               "end_stderr", "unit": "m", "start_method"?, "end_method"?}],
   "parameters": {name: {"value", "stderr", "unit", "status", "reason", "model"}},
   "correlations": {"a|b": r, ...},
   "models": {fit_name: {"model", "equation", "valid", "notes", "chisqr", "aic", "bic", ...}},
   "curves": {name: {"x": [...], "y": [...], "x_unit", "y_unit"}},
   "quality": {...}, "warnings": [...]}``

``status`` is one of ``fitted``, ``fixed``, ``not_determinable`` (with a ``reason``), ``failed``
(with a ``reason``). Separation ``x`` is tip–sample separation in metres: positive before contact,
negative once the tip indents. Stage ``start``/``end`` are separations (``start > end`` on the
approach, the tip travelling toward negative separation).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field, asdict
from typing import Any

SCHEMA = "afmcell.fit"
SCHEMA_VERSION = 1
STATUSES = ("fitted", "fixed", "not_determinable", "failed")


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class ParamResult:
    name: str
    value: float | None
    unit: str
    status: str = "fitted"
    stderr: float | None = None
    reason: str | None = None
    model: str | None = None

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")
        if self.status in ("not_determinable", "failed") and not self.reason:
            raise ValueError(f"{self.name}: status {self.status!r} needs a reason")
        if self.status in ("fitted", "fixed") and _num(self.value) is None:
            raise ValueError(f"{self.name}: status {self.status!r} needs a finite value")

    def to_dict(self) -> dict:
        d = {"value": _num(self.value), "stderr": _num(self.stderr), "unit": self.unit,
             "status": self.status}
        if self.reason:
            d["reason"] = self.reason
        if self.model:
            d["model"] = self.model
        return d

    @classmethod
    def from_dict(cls, name: str, d: dict) -> "ParamResult":
        return cls(name=name, value=d.get("value"), unit=d.get("unit", ""),
                   status=d.get("status", "fitted"), stderr=d.get("stderr"),
                   reason=d.get("reason"), model=d.get("model"))


@dataclass(frozen=True)
class StageResult:
    name: str                       # "I", "II", "III"
    present: bool
    start: float | None = None      # separation [m]
    end: float | None = None        # separation [m]
    start_stderr: float | None = None
    end_stderr: float | None = None
    reason: str | None = None       # why absent, if absent
    unit: str = "m"
    start_method: str | None = None  # how a boundary was found (e.g. the contact's method:
    end_method: str | None = None    # "double-layer" | "model" | "stage23-fit" | "force-threshold")

    def to_dict(self) -> dict:
        d = {"name": self.name, "present": bool(self.present), "start": _num(self.start),
             "end": _num(self.end), "start_stderr": _num(self.start_stderr),
             "end_stderr": _num(self.end_stderr), "unit": self.unit}
        if self.reason:
            d["reason"] = self.reason
        for k in ("start_method", "end_method"):
            if getattr(self, k):
                d[k] = getattr(self, k)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "StageResult":
        return cls(name=d["name"], present=d["present"], start=d.get("start"),
                   end=d.get("end"), start_stderr=d.get("start_stderr"),
                   end_stderr=d.get("end_stderr"), reason=d.get("reason"),
                   unit=d.get("unit", "m"), start_method=d.get("start_method"),
                   end_method=d.get("end_method"))


@dataclass(frozen=True)
class CurveData:
    """A curve to draw: measured data or a fitted model, x and y in SI."""

    x: tuple
    y: tuple
    x_unit: str = "m"
    y_unit: str = "N"
    label: str = ""

    def to_dict(self) -> dict:
        return {"x": [_num(v) for v in self.x], "y": [_num(v) for v in self.y],
                "x_unit": self.x_unit, "y_unit": self.y_unit, "label": self.label}

    @classmethod
    def from_dict(cls, d: dict) -> "CurveData":
        return cls(x=tuple(d["x"]), y=tuple(d["y"]), x_unit=d.get("x_unit", "m"),
                   y_unit=d.get("y_unit", "N"), label=d.get("label", ""))


@dataclass(frozen=True)
class FitResult:
    input: dict
    versions: dict
    settings: dict
    stages: tuple = ()                       # of StageResult
    parameters: dict = field(default_factory=dict)   # name -> ParamResult
    correlations: dict = field(default_factory=dict)  # "a|b" -> float
    models: dict = field(default_factory=dict)        # fit name -> dict (JSON-able)
    curves: dict = field(default_factory=dict)        # name -> CurveData
    preprocessing: tuple = ()                # of dicts
    quality: dict = field(default_factory=dict)
    warnings: tuple = ()
    seed: int | None = None

    def param(self, name: str) -> ParamResult | None:
        return self.parameters.get(name)

    def stage(self, name: str) -> StageResult | None:
        for s in self.stages:
            if s.name == name:
                return s
        return None

    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
            "input": dict(self.input), "versions": dict(self.versions),
            "settings": _jsonable(self.settings), "seed": self.seed,
            "preprocessing": [_jsonable(p) for p in self.preprocessing],
            "stages": [s.to_dict() for s in self.stages],
            "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
            "correlations": {k: _num(v) for k, v in self.correlations.items()},
            "models": _jsonable(self.models),
            "curves": {k: v.to_dict() for k, v in self.curves.items()},
            "quality": _jsonable(self.quality),
            "warnings": list(self.warnings),
        }

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

    @classmethod
    def from_dict(cls, d: dict) -> "FitResult":
        if d.get("schema") != SCHEMA:
            raise ValueError("not an afmcell fit result (schema field missing or wrong)")
        return cls(
            input=d.get("input", {}), versions=d.get("versions", {}),
            settings=d.get("settings", {}),
            stages=tuple(StageResult.from_dict(s) for s in d.get("stages", [])),
            parameters={k: ParamResult.from_dict(k, v) for k, v in d.get("parameters", {}).items()},
            correlations=dict(d.get("correlations", {})), models=dict(d.get("models", {})),
            curves={k: CurveData.from_dict(v) for k, v in d.get("curves", {}).items()},
            preprocessing=tuple(d.get("preprocessing", [])), quality=dict(d.get("quality", {})),
            warnings=tuple(d.get("warnings", [])), seed=d.get("seed"))


def _jsonable(obj: Any):
    """Make settings and model dicts JSON-safe (NaN/inf -> None, tuples -> lists)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "to_dict"):
        return _jsonable(obj.to_dict())
    if hasattr(obj, "__dataclass_fields__"):
        return _jsonable(asdict(obj))
    if isinstance(obj, float):
        return _num(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return _jsonable(obj.item())
    return obj


def versions() -> dict:
    """Versions of afmcell and the numerical stack, for every result (a fresh copy)."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict:
    # looked up once per process: importlib.metadata scans site-packages on every call
    import platform
    from importlib import metadata
    from . import __name__ as _  # noqa: F401
    from .. import __version__
    out = {"afmcell": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "lmfit", "numba", "afmformats"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out
