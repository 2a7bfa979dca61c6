"""The one in-memory force curve type of afmcell. All arrays SI.

Conventions (docs/curves.md explains them; checked against afmformats' columns on the real JPK
files, see tests/test_real_curves.py):

- ``height`` [m]: the *measured* piezo height (JPK "strainGaugeHeight", afmformats'
  "height (measured)"; the nominal piezo height where nothing better exists). It *decreases*
  while the tip approaches the sample (larger = farther away).
- ``deflection`` [m]: cantilever deflection, positive when the cantilever bends away from the
  sample (repulsive force). ``deflection = sensitivity * deflection_signal`` (signal in V, or
  in A for NT-MDT current exports, with the sensitivity in m/V or m/A:
  ``metadata.deflection_signal_unit`` is "V" or "A"; "m" when the file gave the deflection or
  the force itself and no signal is known), and
  ``force = spring_constant * deflection`` [N], positive = repulsive.
- ``tip_position`` [m] = ``height + deflection``: a repulsive force bends the lever up, so the
  tip lags behind the base and moves *less* than the piezo once in contact (on a hard
  substrate it stops). This is afmformats'/nanite's "tip position".
  Tip–sample *separation* is ``tip_position - contact_point`` (positive before contact, negative
  once the tip indents; indentation depth ``= -separation``); preprocessing computes it.
- ``segment``: 0 approach, 1 retract (int8 per point); 2 marks a dwell between them (afmformats'
  creep-compliance / stress-relaxation files), which the analysis ignores. ``metadata.extra["segment_source"]``
  is ``"file"`` when the file gave the segments, ``"none"`` when every point is marked
  approach because the file did not say (preprocess step ``split`` then splits at the
  extreme of the tip position).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

APPROACH, RETRACT = 0, 1
SIGNAL_UNITS = ("m", "V", "A")


@dataclass(frozen=True)
class CurveMetadata:
    spring_constant: float | None = None   # N/m
    sensitivity: float | None = None       # m/V
    tip_radius: float | None = None        # m
    half_angle: float | None = None        # rad (half-angle of the cone)
    medium: str | None = None              # a params.MEDIA key, if known
    ionic_strength: float | None = None    # mol/L
    debye_length: float | None = None      # m
    source_path: str | None = None
    sha256: str | None = None
    index: int = 0                         # curve index within a map file
    format: str | None = None              # reader id
    extra: dict = field(default_factory=dict)
    # the deflection signal's unit, what ``sensitivity`` is per: "V" (m/V), "A" (m/A, NT-MDT
    # current), "m" when the file gives the deflection (or the force) and no signal is known
    deflection_signal_unit: str = "m"

    def __post_init__(self):
        if self.deflection_signal_unit not in SIGNAL_UNITS:
            from ..errors import ParameterError
            raise ParameterError(f"deflection_signal_unit must be one of {SIGNAL_UNITS}, got "
                                 f"{self.deflection_signal_unit!r}")

    @property
    def sensitivity_unit(self) -> str:
        """Unit of ``sensitivity``: m/A for a current signal, else m/V."""
        return "m/A" if self.deflection_signal_unit == "A" else "m/V"

    def with_(self, **changes) -> "CurveMetadata":
        """A copy with the given fields replaced (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict:
        return {"spring_constant": self.spring_constant, "sensitivity": self.sensitivity,
                "tip_radius": self.tip_radius, "half_angle": self.half_angle,
                "medium": self.medium, "ionic_strength": self.ionic_strength,
                "debye_length": self.debye_length, "source_path": self.source_path,
                "sha256": self.sha256, "index": self.index, "format": self.format,
                "deflection_signal_unit": self.deflection_signal_unit}


@dataclass(frozen=True)
class Curve:
    """A force–distance curve: approach and retract points with their metadata."""

    height: np.ndarray            # m, piezo height
    force: np.ndarray             # N, positive repulsive
    segment: np.ndarray           # int8, 0 approach / 1 retract
    metadata: CurveMetadata = field(default_factory=CurveMetadata)
    deflection: np.ndarray | None = None   # m
    time: np.ndarray | None = None         # s
    tip_position: np.ndarray | None = None  # m; height corrected by deflection

    def __len__(self) -> int:
        return int(self.force.shape[0])

    def segment_view(self, which: int) -> "Curve":
        sel = self.segment == which
        pick = (lambda a: None if a is None else a[sel])
        return replace(self, height=self.height[sel], force=self.force[sel],
                       segment=self.segment[sel], deflection=pick(self.deflection),
                       time=pick(self.time), tip_position=pick(self.tip_position))

    @property
    def approach(self) -> "Curve":
        return self.segment_view(APPROACH)

    @property
    def retract(self) -> "Curve":
        return self.segment_view(RETRACT)


def build_curve(*, force=None, deflection=None, height=None, tip_position=None,
                segment=None, time=None, metadata: CurveMetadata | None = None) -> Curve:
    """Make a :class:`Curve` from whatever columns a file gives, filling the others.

    Needs ``force`` or ``deflection`` [m], and ``height`` or ``tip_position``. Missing pieces
    follow from ``force = k * deflection`` and ``tip_position = height + deflection``; where
    the spring constant is needed but unknown, raises :class:`~afmcell.errors.MetadataError`
    naming ``--spring-constant``. If only ``tip_position`` and ``force`` are given and ``k`` is
    unknown, ``height`` is set to the tip position and ``extra["height_from"]`` says so.
    """
    from ..errors import InputError, MetadataError

    md = metadata or CurveMetadata()
    extra = dict(md.extra)
    k = md.spring_constant
    arr = (lambda a: None if a is None else np.asarray(a, dtype=float))
    force, deflection, height, tip_position, time = map(arr, (force, deflection, height,
                                                              tip_position, time))
    where = f"{md.source_path}: " if md.source_path else ""
    if force is None and deflection is None:
        raise InputError(f"{where}the curve has neither a force nor a deflection column")
    if height is None and tip_position is None:
        raise InputError(f"{where}the curve has neither a height nor a tip-position/"
                         "separation column")
    given = [(name, a) for name, a in (("force", force), ("deflection", deflection),
                                       ("height", height), ("tip position", tip_position),
                                       ("time", time), ("segment", segment)) if a is not None]
    n = np.shape(given[0][1])[0] if np.ndim(given[0][1]) == 1 else -1
    for name, a in given:
        if np.ndim(a) != 1 or np.shape(a)[0] != n:
            raise InputError(f"{where}column {name} has {np.size(a)} points, "
                             f"{given[0][0]} has {np.size(given[0][1])} (broken file?)")
    if force is None:
        if k is None:
            raise MetadataError("spring constant", "--spring-constant", path=md.source_path)
        force = k * deflection
    if deflection is None and k is not None:
        deflection = force / k
    if tip_position is None:
        if deflection is None:
            raise MetadataError("spring constant (to correct the height by the deflection)",
                                "--spring-constant", path=md.source_path)
        tip_position = height + deflection
    if height is None:
        if deflection is not None:
            height = tip_position - deflection
        else:
            height = tip_position.copy()
            extra["height_from"] = "tip_position"
    if segment is None:
        segment = np.zeros(n, dtype=np.int8)
        extra.setdefault("segment_source", "none")
    else:
        segment = np.asarray(segment).astype(np.int8)
        extra.setdefault("segment_source", "file")
    return Curve(height=height, force=force, segment=segment, metadata=replace(md, extra=extra),
                 deflection=deflection, time=time, tip_position=tip_position)


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, streamed."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
