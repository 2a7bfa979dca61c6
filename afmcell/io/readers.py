"""Readers: afmcell's own CSV/TSV, plain two-column files, and every afmformats format.

Public API (other modules code against these names):

- :func:`read_curves(path, **overrides) <read_curves>` -> ``list[Curve]``
- :func:`iter_curves(path, **overrides) <iter_curves>` -> an iterator of :class:`Curve`
  (a map file yields one curve per pixel, converted one at a time)
- :func:`find_curve_files(folder) <find_curve_files>` -> every supported file, sorted
- :data:`SUPPORTED_EXTENSIONS`

``overrides`` (all optional; SI floats, or strings with units such as ``"0.05N/m"``):
``spring_constant`` [N/m], ``sensitivity`` [m/V] (or [m/A] for a current signal, NT-MDT),
``tip_radius`` [m], ``half_angle`` [rad, or "15deg"], ``medium``, ``ionic_strength`` [M],
``debye_length`` [m]; for plain headerless files ``x_unit`` (default none: required) and
``y_unit`` (a force unit such as ``nN``, or ``V``/``nm`` for a deflection), ``x_column``
(``"separation"`` (default), ``"height"`` or ``"tip_position"``). An override *replaces*
the file's value; a recalibrated spring constant or sensitivity rescales the force
(``force ∝ k * sensitivity``) and is recorded in ``metadata.extra["overridden"]``.

Metadata still missing when needed raises :class:`~afmcell.errors.MetadataError` naming the
CLI option (``--spring-constant``, ``--sensitivity``). Every curve carries its file's sha256.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputError, MetadataError, UnitError
from ..units import parse_quantity
from . import table
from .curve import Curve, CurveMetadata, build_curve, file_sha256

OWN_EXTENSIONS = (".csv", ".tsv", ".txt", ".dat")
AFMFORMATS_EXTENSIONS = (".h5", ".ibw", ".jpk-force", ".jpk-force-map", ".jpk-qi-data",
                         ".jpk-qi-series", ".tab", ".zip", ".csv", ".txt")
SUPPORTED_EXTENSIONS = tuple(sorted(set(OWN_EXTENSIONS) | set(AFMFORMATS_EXTENSIONS)))
OPTION = {"spring_constant": "--spring-constant", "sensitivity": "--sensitivity",
          "tip_radius": "--tip-radius", "half_angle": "--half-angle",
          "x_unit": "--x-unit", "y_unit": "--y-unit"}
_OVERRIDE_UNITS = {"spring_constant": "N/m", "tip_radius": "m", "half_angle": "rad",
                   "ionic_strength": "M", "debye_length": "m"}
_KNOWN_OVERRIDES = set(_OVERRIDE_UNITS) | {"sensitivity", "medium", "x_unit", "y_unit",
                                           "x_column"}


def _suffix(path: Path) -> str:
    name = path.name.lower()
    for ext in sorted(SUPPORTED_EXTENSIONS, key=len, reverse=True):
        if name.endswith(ext):
            return ext
    return path.suffix.lower()


def normalise_overrides(overrides: dict) -> dict:
    """Check names, drop ``None``, parse strings with units into SI floats."""
    unknown = set(overrides) - _KNOWN_OVERRIDES
    if unknown:
        raise UnitError(f"unknown reader option {sorted(unknown)[0]!r}")
    out = {}
    for key, value in overrides.items():
        if value is None:
            continue
        if key in _OVERRIDE_UNITS:
            unit = _OVERRIDE_UNITS[key]
            if isinstance(value, str):
                value = parse_quantity(value, unit, name=key, positive=key != "half_angle")
            value = float(value)
            if not (math.isfinite(value) and value > 0):
                raise UnitError(f"{key} must be positive, got {value!r}")
            if key == "half_angle" and not value < math.pi / 2:
                raise UnitError(f"half_angle = {value:g} rad is not below 90 deg; give a unit, "
                                "e.g. 15deg (the half opening angle)")
        elif key == "sensitivity":
            try:
                value = table.parse_sensitivity(value, where="--sensitivity")
            except InputError as err:
                raise UnitError(str(err)) from None
            if not (math.isfinite(value) and value > 0):
                raise UnitError(f"sensitivity must be positive, got {value!r}")
        out[key] = value
    return out


def _is_own_table(path: Path, head: list[str]) -> bool:
    """True if the first lines look like afmcell's table or a plain numeric file."""
    meta, header, data = table.split_sections(head)
    if any(":" in m for m in meta) or (meta and meta[0].lower().startswith("afmcell")):
        return True
    if header is not None:
        d = table._delimiter(header) or ","
        names = [table.split_name_unit(t)[0] for t in header.split(d)]
        return any(n in table.COLUMNS for n in names)
    if data:
        line = data[0][1]
        d = table._delimiter(line)
        toks = [t for t in (line.split(d) if d else line.split()) if t.strip()]
        return len(toks) >= 2 and all(table._is_number(t) for t in toks)
    return True  # empty: our reader gives the clear message


def _read_head(path: Path, n: int = 200) -> list[str]:
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            return [line for _, line in zip(range(n), fh)]
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None


def _check_file(path) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a curve file")
    if p.stat().st_size == 0:
        raise InputError(f"{p}: empty file")
    return p


def iter_curves(path, *, start: int = 0, stop: int | None = None,
                **overrides) -> Iterator[Curve]:
    """Yield the curves of one file, one at a time (maps: one per pixel).

    ``start``/``stop``: only the curves with index ``start <= i < stop``; the earlier ones are
    skipped without being converted (afmformats' JPK maps load each pixel lazily).
    """
    if start < 0 or (stop is not None and stop < start):
        raise InputError(f"bad curve range start={start}, stop={stop}")
    p = _check_file(path)
    ov = normalise_overrides(overrides)
    ext = _suffix(p)
    if ext not in SUPPORTED_EXTENSIONS:
        raise InputError(f"{p}: unsupported file type {ext!r} "
                         f"(supported: {', '.join(SUPPORTED_EXTENSIONS)})")
    sha = file_sha256(p)
    if ext in OWN_EXTENSIONS and _is_own_table(p, _read_head(p)):
        if start == 0 and (stop is None or stop > 0):
            yield _read_own(p, ov, sha)
        return
    if ext not in AFMFORMATS_EXTENSIONS or (ext in OWN_EXTENSIONS
                                            and not _afmformats_detects(p, ext)):
        raise InputError(f"{p}: not a curve table: the header must name the columns with "
                         "units, e.g. 'separation [nm],force [nN]'")
    from . import afmformats_adapter  # afmformats is imported only when needed
    yield from afmformats_adapter.iter_afmformats(p, ov, sha, start=start, stop=stop)


def read_curves(path, **overrides) -> list[Curve]:
    """All curves of one file as a list (for a large map prefer :func:`iter_curves`)."""
    return list(iter_curves(path, **overrides))


def find_curve_files(folder) -> list[Path]:
    """Every supported curve file below ``folder`` (recursively), sorted by path.

    Hidden files and folders are skipped; ``.csv``/``.tsv``/``.txt``/``.dat`` files are
    included only if they look like a curve (afmcell's header, plain numbers, or a format
    afmformats recognises), so result tables written beside the curves are not picked up.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    found = []
    for p in root.rglob("*"):
        rel = p.relative_to(root)
        if any(part.startswith(".") for part in rel.parts) or not p.is_file():
            continue
        ext = _suffix(p)
        if ext not in SUPPORTED_EXTENSIONS:
            continue
        if ext in OWN_EXTENSIONS and p.stat().st_size > 0:
            if not _is_own_table(p, _read_head(p, 60)) and not _afmformats_detects(p, ext):
                continue
        found.append(p)
    return sorted(found)


def _afmformats_detects(p: Path, ext: str) -> bool:
    if ext not in AFMFORMATS_EXTENSIONS:
        return False
    from . import afmformats_adapter
    return afmformats_adapter.detects(p)


# -------------------------------------------------------------------- own table format
def _metadata(meta_lines, ov, path: Path, sha: str, fmt: str) -> CurveMetadata:
    fields, extra = {}, {}
    for line in meta_lines:
        if ":" not in line:
            continue
        key, value = line.split(":", 1)
        k, v = table.parse_meta_value(key, value, path=str(path))
        if k in table.META_KEYS:
            fields[table.META_KEYS[k][1]] = v
            if k == "sensitivity":   # a deflection column in V or A overrides this
                fields["deflection_signal_unit"] = table.sensitivity_signal_unit(value)
        else:
            extra[k] = v
    overridden = {k: v for k, v in ov.items() if k in fields and fields[k] != v
                  and k in table.META_KEYS}
    for k in table.META_KEYS:
        if k in ov:
            fields[table.META_KEYS[k][1]] = ov[k]
    if overridden:
        extra["overridden"] = sorted(overridden)
    return CurveMetadata(source_path=str(path), sha256=sha, format=fmt, extra=extra, **fields)


def _read_own(p: Path, ov: dict, sha: str) -> Curve:
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file (cannot decode as UTF-8)") from None
    except OSError as err:
        raise InputError(f"{p}: cannot read ({err.strerror or err})") from None
    meta_lines, header, data = table.split_sections(text.splitlines())
    file_meta = {}
    if header is None:  # plain numeric columns, units from the caller
        return _read_plain(p, ov, sha, meta_lines, data)
    delim, cols = table.parse_header(header, path=str(p))
    seg_col = next((i for i, c in enumerate(cols) if c[0] == "segment"), None)
    arr = table.parse_rows(data, delim, len(cols), segment_col=seg_col, path=str(p))
    md = _metadata(meta_lines, ov, p, sha, "afmcell-table")
    for i, (role, unit, factor, dim) in enumerate(cols):
        if role.startswith("ignored:"):
            continue
        file_meta[role] = (arr[:, i], unit, factor, dim)
    return _curve_from_columns(p, file_meta, md)


def _curve_from_columns(p: Path, cols: dict, md: CurveMetadata) -> Curve:
    from ..units import parse_unit

    get = (lambda role: None if role not in cols else cols[role][0] * cols[role][2])
    deflection = None
    if "deflection" in cols:
        values, unit, factor, dim = cols["deflection"]
        if dim == parse_unit("m")[1]:
            deflection = values * factor
        else:
            if md.sensitivity is None:
                raise MetadataError("sensitivity (deflection is given in " + unit + ")",
                                    "--sensitivity", path=str(p))
            deflection = values * factor * md.sensitivity
            md = md.with_(deflection_signal_unit="A" if dim == parse_unit("A")[1] else "V")
    tip = get("tip_position")
    if tip is None and "separation" in cols:
        tip = get("separation")
        md = md.with_(extra={**md.extra, "x_is_separation": True})
    seg = None if "segment" not in cols else cols["segment"][0]
    curve = build_curve(force=get("force"), deflection=deflection, height=get("height"),
                        tip_position=tip, segment=seg, time=get("time"), metadata=md)
    return check_curve(curve, p)


def _read_plain(p: Path, ov: dict, sha: str, meta_lines, data) -> Curve:
    if "x_unit" not in ov or "y_unit" not in ov:
        missing = "x_unit" if "x_unit" not in ov else "y_unit"
        raise MetadataError(f"column units of a file without header ({missing.replace('_', ' ')})",
                            OPTION[missing], path=str(p))
    if not data:
        raise InputError(f"{p}: no data rows")
    first = data[0][1]
    delim = table._delimiter(first)
    ncol = len([t for t in (first.split(delim) if delim else first.split())])
    if ncol < 2:
        raise InputError(f"{p}: a plain file needs two columns (separation, force), found {ncol}")
    arr = table.parse_rows(data, delim, ncol, path=str(p))
    xrole = {"separation": "separation", "height": "height",
             "tip_position": "tip_position"}.get(ov.get("x_column", "separation"))
    if xrole is None:
        raise UnitError(f"x_column must be separation, height or tip_position, "
                        f"got {ov.get('x_column')!r}")
    header = f"{xrole.replace('_', ' ')} [{ov['x_unit']}],"
    yunit = ov["y_unit"]
    from ..units import parse_unit
    try:
        ydim = parse_unit(yunit)[1]
    except UnitError as err:
        raise UnitError(f"--y-unit: {err}") from None
    yname = "force" if ydim == parse_unit("N")[1] else "deflection"
    header += f"{yname} [{yunit}]"
    try:
        delim_h, cols = table.parse_header(header, path=str(p))
    except InputError as err:
        raise UnitError(str(err).replace(f"{p}: ", "--x-unit/--y-unit: ")) from None
    found = {}
    for i, (role, unit, factor, dim) in enumerate(cols):
        found[role] = (arr[:, i], unit, factor, dim)
    md = _metadata(meta_lines, ov, p, sha, "plain-columns")
    return _curve_from_columns(p, found, md)


def check_curve(curve: Curve, path) -> Curve:
    """Refuse curves no analysis can use: too short, NaN, retract only, flat x."""
    n = len(curve)
    if n < 10:
        raise InputError(f"{path}: only {n} points; a force curve needs at least 10")
    for name in ("force", "height", "tip_position", "time"):
        a = getattr(curve, name)
        if a is not None and not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise InputError(f"{path}: {name} is not finite (NaN/inf) at point {bad}")
    if not np.any(curve.segment == 0):
        raise InputError(f"{path}: no approach segment (every point is marked retract)")
    if np.ptp(curve.tip_position) <= 0:
        raise InputError(f"{path}: the tip position never changes")
    return curve
