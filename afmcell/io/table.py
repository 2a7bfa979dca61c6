"""afmcell's own curve table (CSV/TSV) and plain two-column files: parsing only, no I/O policy.

Format (docs/curves.md is the specification)::

    # afmcell curve 1
    # spring_constant: 0.05 N/m
    # sensitivity: 60 nm/V
    # tip_radius: 20 nm
    height [nm],deflection [V],segment,time [s]
    1500.0,0.0012,0,0.0
    ...

- ``#`` lines before the header: ``# key: value unit`` metadata (keys in :data:`META_KEYS`;
  others are kept as text in ``metadata.extra``), or free comments (no colon).
- The header: column names with units in brackets; the delimiter is a tab, ``;`` or ``,``
  (the first of these found in the header). Known names (case-insensitive, ``_`` = space) are
  in :data:`COLUMNS`; ``segment`` is 0/1 or approach/retract (extend/retract).
- A file with no header (numbers from the first non-``#`` line) is a plain two-column
  ``separation, force`` file whose units the caller gives (``x_unit``, ``y_unit``).
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import InputError, UnitError
from ..units import parse_quantity, parse_unit

# metadata key -> (SI unit for parse_quantity, CurveMetadata field); None unit = text
META_KEYS = {
    "spring_constant": ("N/m", "spring_constant"),
    "sensitivity": ("m/V", "sensitivity"),
    "tip_radius": ("m", "tip_radius"),
    "half_angle": ("rad", "half_angle"),
    "medium": (None, "medium"),
    "ionic_strength": ("M", "ionic_strength"),
    "debye_length": ("m", "debye_length"),
}
_META_ALIASES = {"k": "spring_constant", "spring constant": "spring_constant",
                 "deflection sensitivity": "sensitivity", "invols": "sensitivity",
                 "tip radius": "tip_radius", "half angle": "half_angle",
                 "ionic strength": "ionic_strength", "debye length": "debye_length"}

# column name -> role; the role's admissible dimension is checked from the unit
COLUMNS = {
    "height": "height", "piezo height": "height", "height (piezo)": "height",
    "height (measured)": "height", "measured height": "height", "z": "height",
    "tip position": "tip_position", "tip-sample separation": "separation",
    "separation": "separation", "distance": "separation",
    "force": "force", "deflection": "deflection", "time": "time", "segment": "segment",
}
_ROLE_UNIT = {"height": "m", "tip_position": "m", "separation": "m", "force": "N",
              "time": "s", "segment": ""}
_SEGMENT_WORDS = {"0": 0, "1": 1, "approach": 0, "extend": 0, "retract": 1}
_HEADER_COL = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[([^\]]*)\])?\s*$")


_PAREN_UNIT = re.compile(r"^\s*(.*?)\s*\(([^()]*)\)\s*$")


def split_name_unit(tok: str) -> tuple[str, str]:
    """``'force [nN]'`` -> ``('force', 'nN')``; ``'Force (nN)'`` also, when the parenthesis
    holds a unit (``'height (piezo)'`` stays a name)."""
    m = _HEADER_COL.match(tok)
    name = (m.group(1) if m else tok).strip().lower().replace("_", " ")
    unit = (m.group(2) or "").strip() if m else ""
    if not unit and name not in COLUMNS:
        pm = _PAREN_UNIT.match(name)
        if pm:
            try:
                parse_unit(tok.strip()[tok.strip().rindex("(") + 1:-1].strip())
                name = pm.group(1).strip()
                unit = tok.strip()[tok.strip().rindex("(") + 1:-1].strip()
            except (UnitError, ValueError):
                pass
    return name, unit


def parse_meta_value(key: str, text: str, *, path: str = "") -> tuple[str, object]:
    """``('spring_constant', '0.05 N/m')`` -> ``('spring_constant', 0.05)`` (SI)."""
    k = key.strip().lower()
    k = _META_ALIASES.get(k, k.replace(" ", "_"))
    if k not in META_KEYS:
        return k, text.strip()
    unit, _ = META_KEYS[k]
    if unit is None:
        return k, text.strip()
    if k == "sensitivity":
        return k, parse_sensitivity(text, where=f"{path}: metadata {key}")
    try:
        return k, parse_quantity(text.strip(), unit, name=k)
    except UnitError as err:
        raise InputError(f"{path}: metadata {key}: {err}") from None


def parse_sensitivity(text, *, where: str = "sensitivity") -> float:
    """Deflection sensitivity in m/V, or m/A for current signals (NT-MDT); SI float."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text)
    try:
        return parse_quantity(str(text).strip(), "m/V", name="sensitivity")
    except UnitError:
        try:
            return parse_quantity(str(text).strip(), "m/A", name="sensitivity")
        except UnitError:
            raise InputError(f"{where}: cannot read {text!r} as a sensitivity "
                             "(e.g. 60nm/V, or 61nm/nA for a current signal)") from None


def sensitivity_signal_unit(text) -> str:
    """The signal a sensitivity text converts: "A" for a current (61nm/nA), else "V"."""
    try:
        parse_quantity(str(text).strip(), "m/A", name="sensitivity")
        return "A"
    except UnitError:
        return "V"


def _delimiter(line: str) -> str | None:
    for d in ("\t", ";", ","):
        if d in line:
            return d
    return None


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def split_sections(lines: list[str]) -> tuple[list[str], str | None, list[tuple[int, str]]]:
    """-> (``#`` metadata lines, header line or None, [(line number, data line)])."""
    meta, header, data = [], None, []
    for i, raw in enumerate(lines, start=1):
        line = raw.strip().lstrip("\ufeff")
        if not line:
            continue
        if header is None and not data and line.startswith("#"):
            meta.append(line[1:].strip())
            continue
        if header is None and not data:
            toks = re.split(r"[\t;,]|\s+", line) if _delimiter(line) is None else \
                line.split(_delimiter(line))
            if not all(_is_number(t.strip()) for t in toks if t.strip()):
                header = line
                continue
        if line.startswith("#"):
            continue
        data.append((i, line))
    return meta, header, data


def parse_header(header: str, *, path: str = "") -> tuple[str, list[tuple[str, str, float, tuple]]]:
    """-> (delimiter, [(role, unit text, factor to SI, dimension)]) for a header line."""
    delim = _delimiter(header) or ","
    cols = []
    for tok in header.split(delim):
        name, unit = split_name_unit(tok)
        role = COLUMNS.get(name)
        if role is None:
            cols.append(("ignored:" + name, unit, 1.0, ()))
            continue
        try:
            factor, dim = parse_unit(unit)
        except UnitError as err:
            raise InputError(f"{path}: column {name!r}: {err}") from None
        if role == "deflection":
            if dim not in (parse_unit("m")[1], parse_unit("V")[1], parse_unit("A")[1]):
                raise InputError(f"{path}: column 'deflection' has unit {unit!r}; "
                                 "expected a length (nm), a voltage (V) or a current (nA)")
        else:
            want = _ROLE_UNIT[role]
            if role != "segment" and not unit:
                raise InputError(f"{path}: column {name!r} has no unit; write e.g. "
                                 f"'{name} [n{want}]'")
            if dim != parse_unit(want)[1]:
                raise InputError(f"{path}: column {name!r} has unit {unit!r}, which is not "
                                 f"a unit of {want!r}")
        cols.append((role, unit, factor, dim))
    roles = [c[0] for c in cols if not c[0].startswith("ignored:")]
    dup = {r for r in roles if roles.count(r) > 1}
    if dup:
        raise InputError(f"{path}: column {sorted(dup)[0]!r} appears twice in the header")
    return delim, cols


def _parse_fast(data, delim, ncol, segment_col):
    """Vectorised parse of a clean table; ``None`` when anything needs the careful path."""
    try:
        rows = [line.split(delim) if delim else line.split() for _, line in data]
        arr = np.array(rows, dtype=float)
    except ValueError:  # ragged, non-numeric, or segment words
        return None
    if arr.ndim != 2 or arr.shape[1] != ncol or not np.all(np.isfinite(arr)):
        return None
    if segment_col is not None and not np.all(np.isin(arr[:, segment_col], (0.0, 1.0))):
        return None
    return arr


def parse_rows(data: list[tuple[int, str]], delim: str | None, ncol: int, *,
               segment_col: int | None = None, path: str = "") -> np.ndarray:
    """Rows -> float array (n, ncol); one-line errors naming the line for bad rows."""
    if not data:
        raise InputError(f"{path}: no data rows")
    fast = _parse_fast(data, delim, ncol, segment_col)
    if fast is not None:
        return fast
    out = np.empty((len(data), ncol))
    for r, (lineno, line) in enumerate(data):
        toks = [t.strip() for t in (line.split(delim) if delim else line.split())]
        if len(toks) != ncol:
            what = " (truncated file?)" if r == len(data) - 1 else ""
            raise InputError(f"{path}: line {lineno} has {len(toks)} fields, expected "
                             f"{ncol}{what}")
        for c, t in enumerate(toks):
            if c == segment_col:
                seg = _SEGMENT_WORDS.get(t.lower())
                if seg is None and _is_number(t) and float(t) in (0.0, 1.0):
                    seg = int(float(t))
                if seg is None:
                    raise InputError(f"{path}: line {lineno}: segment must be 0/1 or "
                                     f"approach/retract, got {t!r}")
                out[r, c] = seg
                continue
            try:
                v = float(t)
            except ValueError:
                raise InputError(f"{path}: line {lineno}: {t!r} is not a number") from None
            if not math.isfinite(v):
                raise InputError(f"{path}: line {lineno}: non-finite value {t!r}")
            out[r, c] = v
    return out
