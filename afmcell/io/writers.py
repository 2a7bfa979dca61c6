"""Writers: afmcell's own curve table (docs/curves.md), read back by :mod:`afmcell.io.readers`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import MetadataError
from .curve import Curve

_META_OUT = (("spring_constant", "N/m", 1.0), ("sensitivity", "nm/V", 1e9),
             ("tip_radius", "nm", 1e9), ("half_angle", "deg", 180.0 / math.pi),
             ("ionic_strength", "mM", 1e3), ("debye_length", "nm", 1e9))


def _header_lines(curve: Curve, *, raw: bool, note: str | None) -> list[str]:
    md = curve.metadata
    lines = ["# afmcell curve 1" + (", raw - piezo height and deflection signal" if raw else "")]
    if note:
        # free text: colons become dashes so that no line is mistaken for a "key: value"
        lines += [f"# {' '.join(t.replace(':', ' -').split())}"
                  for t in note.splitlines() if t.strip()]
    for key, unit, factor in _META_OUT:
        value = getattr(md, key)
        if key == "sensitivity" and md.deflection_signal_unit == "A":
            unit, factor = "nm/nA", 1.0          # a current signal (NT-MDT): m/A
        if value is not None:
            lines.append(f"# {key}: {value * factor:.10g} {unit}")
    if md.medium:
        lines.append(f"# medium: {md.medium}")
    return lines


def write_curve_csv(path, curve: Curve, *, raw: bool = False, note: str | None = None,
                    delimiter: str | None = None) -> Path:
    """Write ``curve`` as afmcell's own CSV (``.tsv``: tab-separated) and return the path.

    ``raw=False``: ``height [nm], tip position [nm], force [nN], segment[, time [s]]``.
    ``raw=True``: as an instrument records it, ``height [nm], deflection [V], segment[, time]``
    (``deflection [nA]`` and the sensitivity in nm/nA when ``metadata.deflection_signal_unit``
    is "A") with the spring constant and sensitivity in the header (both required), so that
    reading it back runs the whole conversion deflection [V] -> [m] -> force [N] and tip
    position.
    ``note``: free comment lines (no colon-keyed metadata is made of them).
    """
    path = Path(path)
    md = curve.metadata
    delim = delimiter or ("\t" if path.suffix.lower() == ".tsv" else ",")
    cols, names = [], []
    cols.append(curve.height * 1e9)
    names.append("height [nm]")
    if raw:
        if md.spring_constant is None:
            raise MetadataError("spring constant (for a raw file)", "--spring-constant")
        if md.sensitivity is None:
            raise MetadataError("sensitivity (for a raw file)", "--sensitivity")
        defl = curve.deflection if curve.deflection is not None else \
            curve.force / md.spring_constant
        if md.deflection_signal_unit == "A":     # the signal as recorded: a current
            cols.append(defl / md.sensitivity * 1e9)
            names.append("deflection [nA]")
        else:
            cols.append(defl / md.sensitivity)
            names.append("deflection [V]")
    else:
        cols += [curve.tip_position * 1e9, curve.force * 1e9]
        names += ["tip position [nm]", "force [nN]"]
    cols.append(curve.segment.astype(float))
    names.append("segment")
    if curve.time is not None:
        cols.append(curve.time)
        names.append("time [s]")
    lines = _header_lines(curve, raw=raw, note=note)
    lines.append(delim.join(names))
    table = np.column_stack(cols)
    fmt = ["%.12g"] * table.shape[1]
    fmt[names.index("segment")] = "%d"
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")
        np.savetxt(fh, table, fmt=fmt, delimiter=delim)
    return path
