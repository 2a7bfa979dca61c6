"""Figure panels for reports, drawn on given matplotlib Axes (object API only).

Forces in nN, distances in nm, every axis labelled with its unit. Panels draw only what the
result holds; callers skip a panel when its data is absent (no empty panels).
"""

from __future__ import annotations

import matplotlib
import numpy as np

from .display import DISTANCE, FORCE, display_unit

STAGE_COLOURS = {"I": "#8ecae6", "II": "#ffb703", "III": "#fb8500"}
_HORIZONTAL = ({"orientation": "horizontal"} if matplotlib.__version_info__ >= (3, 10)
               else {"vert": False})
DATA_NAMES = ("data", "approach", "measured", "curve", "force")


def _arr(seq) -> np.ndarray:
    return np.asarray([np.nan if v is None else v for v in seq], float)


def split_curves(result: dict) -> tuple[tuple | None, list, list]:
    """``(data, fits, residuals)`` of a result's curves: data is ``(name, x, y)`` or None."""
    curves = result.get("curves", {})
    data = None
    for n in list(DATA_NAMES) + list(curves):
        c = curves.get(n)
        if c is None or n.lower().startswith(("fit", "model")) or "resid" in n.lower():
            continue
        if c.get("y_unit", "N") == "N" and c.get("x_unit", "m") == "m":
            data = (n, _arr(c["x"]), _arr(c["y"]))
            break
    fits, resid = [], []
    for n, c in curves.items():
        if data is not None and n == data[0]:
            continue
        if c.get("x_unit", "m") != "m":
            continue
        target = resid if "resid" in n.lower() else fits
        if c.get("y_unit", "N") == "N":
            target.append((c.get("label") or n, _arr(c["x"]), _arr(c["y"])))
    return data, fits, resid


def curve_panel(ax, result: dict, data, fits) -> None:
    """The measured curve, each fit overlaid, present stages shaded."""
    xs, fs = DISTANCE[0], FORCE[0]
    if data is not None:
        ax.plot(data[1] / xs, data[2] / fs, ".", ms=2, color="0.35", label="measured")
    for i, (label, x, y) in enumerate(fits):
        ax.plot(x / xs, y / fs, "-", lw=1.6, color=f"C{i}", label=label)
    for s in result.get("stages", []):
        if s.get("present") and s.get("start") is not None and s.get("end") is not None:
            lo, hi = sorted((s["start"] / xs, s["end"] / xs))
            ax.axvspan(lo, hi, color=STAGE_COLOURS.get(s["name"], "0.8"), alpha=0.25, lw=0,
                       label=f"Stage {s['name']}")
    ax.set_xlabel(f"tip–sample separation [{DISTANCE[1]}]")
    ax.set_ylabel(f"force [{FORCE[1]}]")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.legend(fontsize=7, loc="best")


def residual_series(data, fits) -> list:
    """``data − fit`` on each fit's own separation range (display only)."""
    if data is None:
        return []
    x, y = data[1], data[2]
    out = []
    for label, fx, fy in fits:
        ok = np.isfinite(fx) & np.isfinite(fy)
        if ok.sum() < 2:
            continue
        order = np.argsort(fx[ok])
        gx, gy = fx[ok][order], fy[ok][order]
        inside = (x >= gx[0]) & (x <= gx[-1])
        if inside.sum() < 2:
            continue
        out.append((label, x[inside], y[inside] - np.interp(x[inside], gx, gy)))
    return out


def residual_panel(ax, series) -> None:
    for i, (label, x, r) in enumerate(series):
        ax.plot(x / DISTANCE[0], r / FORCE[0], ".", ms=2, color=f"C{i}", label=label)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel(f"tip–sample separation [{DISTANCE[1]}]")
    ax.set_ylabel(f"residual [{FORCE[1]}]")


def population_panel(ax, pop: dict, label: str, colour: str = "C0") -> None:
    """Population-averaged force curve with its ±1 SD band (paper Fig. 4 style)."""
    x, m, sd = pop["x"] / DISTANCE[0], pop["mean"] / FORCE[0], pop["sd"] / FORCE[0]
    ok = np.isfinite(sd)
    ax.fill_between(x[ok], (m - sd)[ok], (m + sd)[ok], color=colour, alpha=0.25, lw=0,
                    label=f"{label} ± 1 SD")
    ax.plot(x, m, "-", color=colour, lw=1.5, label=f"{label} mean (n ≤ {int(pop['n'].max())})")
    ax.set_xlabel(f"tip–sample separation [{DISTANCE[1]}]")
    ax.set_ylabel(f"force [{FORCE[1]}]")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.legend(fontsize=7)


def histogram_panel(ax, values: np.ndarray, name: str, unit: str) -> None:
    """Histogram of one parameter with a box plot above it (median, IQR, whiskers)."""
    scale, label = display_unit(unit, float(np.median(values)))
    v = values / scale
    bins = max(5, min(30, int(np.sqrt(v.size)) + 1))
    lo, hi = float(np.min(v)), float(np.max(v))
    # one value (or all equal): numpy's default range, v +- 0.5, vanishes in float at 1e24
    span = max(hi - lo, 2e-3 * max(abs(lo), abs(hi))) or 1.0
    mid = 0.5 * (lo + hi)
    ax.hist(v, bins=bins, range=None if hi - lo >= span else (mid - span / 2, mid + span / 2),
            color="C0", alpha=0.75)
    top = ax.get_ylim()[1]
    ax.boxplot(v, positions=[top * 1.12], widths=top * 0.12, manage_ticks=False,
               showfliers=True, flierprops={"markersize": 2}, **_HORIZONTAL)
    ax.set_ylim(0, top * 1.25)
    ax.set_xlabel(f"{name} [{label}]" if label else name)
    ax.set_ylabel("curves")
    ax.set_title(f"{name}: n = {v.size}", fontsize=9)


def boxplot_panel(ax, groups: dict, name: str, unit: str) -> None:
    """One box per condition for one parameter."""
    allv = np.concatenate([g for g in groups.values()])
    scale, label = display_unit(unit, float(np.median(allv)))
    ax.boxplot([g / scale for g in groups.values()], showfliers=True,
               flierprops={"markersize": 2})
    ax.set_xticks(range(1, len(groups) + 1), [f"{c}\n(n={len(g)})" for c, g in groups.items()],
                  fontsize=7)
    ax.set_ylabel(f"{name} [{label}]" if label else name)
