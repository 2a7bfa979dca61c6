"""Adapter to afmformats (the only module of afmcell that imports it).

afmformats' exceptions derive from ``BaseException``; they are caught here explicitly and
re-raised as :class:`~afmcell.errors.InputError` / :class:`~afmcell.errors.MetadataError`.
Its loader logs a traceback through ``logging`` when a file is broken: a ``NullHandler`` on
the ``afmformats`` logger keeps that off the terminal.

Columns used: ``force`` [N] (afmformats converts the deflection signal with the file's
spring constant and sensitivity), ``height (measured)`` [m] (else ``height (piezo)``),
``segment``, ``time``. afmcell then sets ``deflection = force / k`` and
``tip_position = height + deflection`` (afmformats'/nanite's "tip position").

Maps: afmformats' JPK readers load columns lazily, so iterating converts one pixel at a time
(the other readers read the whole file first; afmformats offers nothing lazier).
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

import afmformats
import afmformats.errors as aerr

from ..errors import InputError, MetadataError
from .curve import Curve, CurveMetadata, build_curve
from .readers import OPTION, check_curve

logging.getLogger("afmformats").addHandler(logging.NullHandler())
logging.getLogger("afmformats").propagate = False

_AF_KEYS = {"spring constant": "spring_constant", "sensitivity": "sensitivity"}
_NEEDS_OVERRIDE = {"NT-MDT": ("spring constant", "sensitivity")}
_AF_ERRORS = (aerr.AFMFileFormatError, aerr.MissingMetaDataError)


def detects(path: Path) -> bool:
    """True if afmformats has a recipe that recognises ``path``.

    afmformats' AFM Workshop recipe accepts any ``.csv`` by its suffix; here a ``.csv`` must
    also carry the Workshop header ("Force-Distance Curve" or "Z-Sense").
    """
    if path.suffix.lower() == ".csv":
        try:
            with open(path, "r", encoding="utf-8", errors="replace") as fh:
                head = fh.read(4096)
        except OSError:
            return False
        if "Force-Distance Curve" not in head and "Z-Sense" not in head:
            return False
    try:
        afmformats.formats.get_recipe(path)
        return True
    except (Exception, *_AF_ERRORS):  # noqa: BLE001 - any failure means "not recognised"
        return False


def _one_line(err) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) < 200 else text[:197] + "..."


def _load(path: Path, ov: dict):
    try:
        recipe = afmformats.formats.get_recipe(path)
    except _AF_ERRORS:
        raise InputError(f"{path}: not a curve file afmcell or afmformats can read") from None
    except Exception as err:  # noqa: BLE001
        raise InputError(f"{path}: cannot identify the format ({_one_line(err)})") from None
    override = {}
    needs = next((v for k, v in _NEEDS_OVERRIDE.items() if k in recipe.maker), ())
    for key in needs:  # formats without metadata need them at load time (NT-MDT)
        ours = _AF_KEYS[key]
        if ours not in ov:
            raise MetadataError(key, OPTION[ours], path=str(path))
        override[key] = ov[ours]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            data = afmformats.load_data(path, meta_override=override)
        except aerr.MissingMetaDataError as err:
            key = (err.meta_keys or ["metadata"])[0]
            raise MetadataError(key, OPTION.get(_AF_KEYS.get(key, ""), None),
                                path=str(path)) from None
        except _AF_ERRORS as err:
            raise InputError(f"{path}: unreadable {recipe.maker} file "
                             f"({_one_line(err)})") from None
        except Exception as err:  # noqa: BLE001 - broken zip, short read, bad numbers, ...
            raise InputError(f"{path}: unreadable {recipe.maker} file "
                             f"({type(err).__name__}: {_one_line(err)})") from None
    notes = sorted({_one_line(w.message) for w in caught
                    if not issubclass(w.category, DeprecationWarning)})
    if len(data) == 0:
        raise InputError(f"{path}: the file holds no force-distance curve")
    return recipe, data, notes


def _column(fd, name, path):
    try:
        return np.asarray(fd[name], dtype=float)
    except _AF_ERRORS as err:
        raise InputError(f"{path}: cannot read column {name!r} ({_one_line(err)})") from None
    except Exception as err:  # noqa: BLE001
        raise InputError(f"{path}: cannot read column {name!r} "
                         f"({type(err).__name__}: {_one_line(err)})") from None


def iter_afmformats(path: Path, ov: dict, sha: str, *, start: int = 0,
                    stop: int | None = None) -> Iterator[Curve]:
    recipe, data, notes = _load(path, ov)
    n = len(data) if stop is None else min(stop, len(data))
    for i in range(start, n):
        fd = data[i]
        data[i] = None  # drop our reference: the map is never held converted in memory
        yield _convert(fd, i, path, ov, sha, recipe, notes)


def _convert(fd, i, path, ov, sha, recipe, notes) -> Curve:
    try:
        meta = dict(fd.metadata)
        cols = list(fd.columns)
    except (Exception, *_AF_ERRORS) as err:  # noqa: BLE001
        raise InputError(f"{path}: curve {i}: bad metadata ({_one_line(err)})") from None
    k_file = meta.get("spring constant")
    s_file = meta.get("sensitivity")
    k = ov.get("spring_constant", k_file)
    s = ov.get("sensitivity", s_file)
    if k is None:
        raise MetadataError("spring constant", "--spring-constant", path=str(path))
    force = _column(fd, "force", path)
    extra = {"reader": "afmformats", "afmformats_format": meta.get("format"),
             "reader_warnings": notes}
    overridden = []
    scale = 1.0
    if k_file is not None and "spring_constant" in ov and ov["spring_constant"] != k_file:
        scale *= ov["spring_constant"] / k_file
        overridden.append("spring_constant")
    if (s_file is not None and "sensitivity" in ov and ov["sensitivity"] != s_file
            and "NT-MDT" not in recipe.maker):
        scale *= ov["sensitivity"] / s_file
        overridden.append("sensitivity")
    if overridden:
        force = force * scale
        extra["overridden"] = overridden
        extra["force_rescaled_by"] = scale
    hname = "height (measured)" if "height (measured)" in cols else "height (piezo)"
    if hname not in cols:
        raise InputError(f"{path}: curve {i} has no height column")
    height = _column(fd, hname, path)
    extra["height_column"] = hname
    if "height (piezo)" in cols and hname != "height (piezo)":
        extra["has_piezo_height"] = True
    seg = _column(fd, "segment", path).astype(np.int8) if "segment" in cols else None
    modality = str(meta.get("imaging mode", "force-distance"))
    if seg is not None and modality != "force-distance":
        # creep-compliance / stress-relaxation: 0 approach, 1 dwell, 2 retract -> afmcell's
        # 0 approach, 2 dwell (ignored by the analysis), 1 retract
        seg = np.choose(np.clip(seg, 0, 2), np.array([0, 2, 1], dtype=np.int8)).astype(np.int8)
        extra["dwell_segment"] = True
    extra["modality"] = modality
    time = _column(fd, "time", path) if "time" in cols else None
    if seg is not None and not np.any(seg == 1):
        extra["segment_source"] = "none"  # e.g. Asylum .ibw: every point in segment 0
    # NT-MDT exports the deflection as a current (sensitivity in m/A); the other formats'
    # sensitivity converts volts (JPK vDeflection, Asylum InvOLS); none known: force given
    signal = "A" if "NT-MDT" in recipe.maker else ("V" if s is not None else "m")
    for key in ("position x", "position y", "grid index x", "grid index y", "setpoint",
                "duration", "date", "time"):
        if key in meta and meta[key] is not None:
            extra[key] = meta[key] if isinstance(meta[key], (int, float)) else str(meta[key])
    md = CurveMetadata(spring_constant=float(k), sensitivity=None if s is None else float(s),
                       tip_radius=ov.get("tip_radius"), half_angle=ov.get("half_angle"),
                       medium=ov.get("medium"), ionic_strength=ov.get("ionic_strength"),
                       debye_length=ov.get("debye_length"), source_path=str(path),
                       sha256=sha, index=int(i), format=recipe.maker + " " + recipe.descr,
                       extra=extra, deflection_signal_unit=signal)
    curve = build_curve(force=force, height=height, segment=seg, time=time, metadata=md)
    return check_curve(curve, f"{path} (curve {i})")
