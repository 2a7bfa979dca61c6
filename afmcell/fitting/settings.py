"""All options of one curve fit, as one frozen dataclass (SI values; ``None`` = not given).

``FitSettings.from_file(path)`` reads a TOML or JSON file whose keys are the field names
(values SI numbers, or strings with units such as ``"100nm"``; unknown keys are refused).
``to_dict()`` is what every FitResult records under ``settings``.

Precedence for the Debye length (docs/stage1.md): ``debye_length`` > ``ionic_strength`` >
``medium`` (given here) > the curve file's metadata (same order) > the params default (100 nm).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, asdict, replace
from pathlib import Path

from ..errors import ParameterError, UsageError
from ..params import PARAMS, medium as get_medium
from ..physics.double_layer import MODELS as STAGE1_MODELS
from ..units import parse_quantity

CONTACT_MODELS = ("hertz", "cone", "sphere", "capped-cone")
STAGE23_NAMES = ("t_c", "N", "p", "E_e")


def _stage23_value(name, v):
    return PARAMS[name].parse(v) if isinstance(v, str) else PARAMS[name].check(float(v))


def _stage23_values(given, what):
    """``fix`` / ``priors`` of the Stage II/III fit: known names, SI values (strings with
    units accepted: ``"115MPa"``), a prior as ``(lo, hi)`` with ``lo < hi``."""
    if not given:
        return None
    if not isinstance(given, dict):
        raise ParameterError(f"{what} must map parameter names to values")
    out = {}
    for name, v in given.items():
        if name not in STAGE23_NAMES:
            raise ParameterError(f"{what}: {name!r} is not a Stage II/III parameter "
                                 f"({', '.join(STAGE23_NAMES)})")
        if what == "priors":
            if isinstance(v, str):
                v = v.split(":")
            if len(v) != 2:
                raise ParameterError(f"prior range of {name}: give LO:HI with units, e.g. "
                                     "p=50kPa:150kPa")
            lo, hi = (_stage23_value(name, x) for x in v)
            if not lo < hi:
                raise ParameterError(f"prior range of {name}: need lo < hi, got {lo:g}, {hi:g}")
            out[name] = (lo, hi)
        else:
            out[name] = _stage23_value(name, v)
    return out

# field -> SI unit for strings with units
_UNITS = {"debye_length": "m", "ionic_strength": "M", "tip_radius": "m", "half_angle": "rad",
          "sigma_t": "C/m^2", "spring_constant": "N/m", "sensitivity": "m/V",
          "contact_depth_min": "m", "contact_depth_max": "m", "stage1_max_distance": "m",
          "T": "K", "slope_window": "m", "stage1_window": "m", "model_contact_max_stderr": "m",
          "cell_radius": "m"}


@dataclass(frozen=True)
class FitSettings:
    # Stage I
    model: str = "eq20"
    lambda_free: bool = False
    debye_length: float | None = None         # m
    ionic_strength: float | None = None       # mol/L
    medium: str | None = None                 # params.MEDIA key
    sigma_t: float | None = None              # C/m^2 (Table 1 default)
    tip_radius: float | None = None           # m (file metadata, else Table 1)
    half_angle: float | None = None           # rad, HALF-angle of the cone
    eps_r: float | None = None
    T: float | None = None                    # K
    stage1_max_distance: float | None = None  # m; default: all of the free approach
    stage1_baseline: str = "linear"           # residual baseline fitted with Stage I
    stage1_contact: str = "joint"             # joint: contact refined with the Stage I fit
    # reading (recorded; the readers apply them)
    spring_constant: float | None = None      # N/m
    sensitivity: float | None = None          # m/V
    # classic contact fit
    contact_model: str | None = "hertz"
    contact_depth_min: float | None = None    # m of indentation (default 0)
    contact_depth_max: float | None = None    # m (default: end of Stage II)
    poisson: float = 0.5
    # segmentation
    threshold: float = 2.0
    resolvable: float = 3.0
    slope_window: float = 12e-9
    stage1_window: float = 40e-9
    # model-based contact when the force does not resolve it (docs/segmentation.md)
    model_contact: bool = True
    model_contact_max_stderr: float = 5e-9    # m: larger uncertainty -> not claimed
    model_contact_family: str = "capsule-fe"   # fitting._model_contact.FAMILIES
    # Stages II/III: t_c, N, p, E_e (fitting.stage23 through fitting.cell_model)
    stage23: bool = True
    fix: dict | None = None                   # name -> SI value, e.g. {"E_e": 115e6}
    priors: dict | None = None                # name -> (lo, hi) SI, a uniform prior range
    cell_radius: float | None = None          # m (default: Table 1, 350 nm)
    stage23_starts: int = 3
    stage23_profile: bool = False             # profile-likelihood intervals (slower)
    refine: str | None = None                 # "fe": polish the optimum with the full FE
    refine_max_nfev: int = 15                 # FE runs the polish may take
    # output
    max_curve_points: int = 2000
    preprocessing: tuple | None = None        # step specs for preprocess.run_pipeline
    seed: int | None = None

    def __post_init__(self):
        if self.model not in STAGE1_MODELS:
            raise ParameterError(f"unknown Stage I model {self.model!r}; known: "
                                 f"{', '.join(STAGE1_MODELS)}")
        if self.stage1_baseline not in ("none", "offset", "linear"):
            raise ParameterError(f"stage1_baseline must be none, offset or linear, got "
                                 f"{self.stage1_baseline!r}")
        if self.stage1_contact not in ("joint", "fixed"):
            raise ParameterError(f"stage1_contact must be joint or fixed, got "
                                 f"{self.stage1_contact!r}")
        if self.contact_model is not None and self.contact_model not in CONTACT_MODELS:
            raise ParameterError(f"unknown contact model {self.contact_model!r}; known: "
                                 f"{', '.join(CONTACT_MODELS)}")
        if self.medium is not None:
            object.__setattr__(self, "medium", get_medium(self.medium).name)
        checks = {"debye_length": "lambda_D", "tip_radius": "R_t", "half_angle": "half_angle",
                  "eps_r": "eps_r", "T": "T", "spring_constant": "spring_constant",
                  "sensitivity": "sensitivity"}
        for f, key in checks.items():
            v = getattr(self, f)
            if v is not None:
                PARAMS[key].check(v)
        for f in ("ionic_strength", "stage1_max_distance", "contact_depth_max"):
            v = getattr(self, f)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{f} must be positive, got {v!r}")
        if (self.contact_depth_min is not None and self.contact_depth_max is not None
                and self.contact_depth_min >= self.contact_depth_max):
            raise ParameterError("contact depth range: min must be below max")
        if not (-1 < self.poisson <= 0.5):
            raise ParameterError(f"poisson must be in (-1, 0.5], got {self.poisson!r}")
        if not (math.isfinite(self.model_contact_max_stderr)
                and self.model_contact_max_stderr > 0):
            raise ParameterError("model_contact_max_stderr must be positive, got "
                                 f"{self.model_contact_max_stderr!r}")
        object.__setattr__(self, "fix", _stage23_values(self.fix, "fix"))
        object.__setattr__(self, "priors", _stage23_values(self.priors, "priors"))
        if self.cell_radius is not None:
            PARAMS["R"].check(self.cell_radius)
        if self.refine not in (None, "fe"):
            raise ParameterError(f"refine must be 'fe' or empty, got {self.refine!r}")
        if int(self.refine_max_nfev) < 1:
            raise ParameterError("refine_max_nfev must be at least 1")
        if int(self.stage23_starts) < 1:
            raise ParameterError("stage23_starts must be at least 1")
        if self.max_curve_points < 10:
            raise ParameterError("max_curve_points must be at least 10")
        if self.preprocessing is not None and not isinstance(self.preprocessing, tuple):
            object.__setattr__(self, "preprocessing", tuple(self.preprocessing))

    def with_(self, **changes) -> "FitSettings":
        """A copy with the given (not-``None``) fields replaced."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict:
        d = asdict(self)
        d["preprocessing"] = None if self.preprocessing is None else list(self.preprocessing)
        d["units"] = {k: u for k, u in _UNITS.items() if k in d}
        d["half_angle_is"] = "half-angle of the tip cone"
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FitSettings":
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if k not in ("units", "half_angle_is")}
        # aliases: the parameter names of params.py / the JSON contract
        if "lambda_D_mode" in d:
            mode = str(d.pop("lambda_D_mode")).lower()
            if mode not in ("fixed", "free"):
                raise UsageError(f"lambda_D_mode must be fixed or free, got {mode!r}")
            d.setdefault("lambda_free", mode == "free")
        for alias, name in (("lambda_D", "debye_length"), ("R_t", "tip_radius"),
                            ("R", "cell_radius")):
            if alias in d:
                d.setdefault(name, d.pop(alias))
        # a known Stage II/III parameter given as a setting (batch manifest column) is fixed
        for key in STAGE23_NAMES:
            if key in d:
                d["fix"] = {**(d.get("fix") or {}), key: d.pop(key)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise UsageError(f"unknown fit setting(s): {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known))}")
        out = {}
        for k, v in d.items():
            if isinstance(v, str) and k in _UNITS:
                v = parse_quantity(v, _UNITS[k], name=k)
            out[k] = v
        return cls(**out)

    @classmethod
    def from_file(cls, path) -> "FitSettings":
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as err:
            raise UsageError(f"cannot read settings file {p}: {err.strerror or err}") from None
        try:
            if p.suffix.lower() == ".toml":
                try:
                    import tomllib
                except ModuleNotFoundError:  # Python 3.10
                    raise UsageError("TOML settings need Python 3.11+; use JSON") from None
                d = tomllib.loads(text)
            else:
                d = json.loads(text)
        except (ValueError, TypeError) as err:
            raise UsageError(f"settings file {p} is not valid {p.suffix.lstrip('.') or 'JSON'}:"
                             f" {err}") from None
        if not isinstance(d, dict):
            raise UsageError(f"settings file {p} must hold a table/object of settings")
        d = d.get("fit", d) if isinstance(d.get("fit"), dict) else d
        return cls.from_dict(d)
