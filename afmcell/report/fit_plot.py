"""PNG of one fitted curve: the approach, the stages shaded, the fitted models overlaid.

Draws only what the :class:`~afmcell.fitting.results.FitResult` carries (its ``curves`` and
``stages``); computes nothing. Distance axis: tip–sample separation in nm (0 = detected
contact, negative = indentation); force axis in nN.
"""

from __future__ import annotations

from pathlib import Path

STAGE_COLOURS = {"I": "#4c9be8", "II": "#f2b134", "III": "#e8574c"}
FIT_STYLES = {"stage1_fit": dict(color="#1f4e9c", lw=2.0),
              "contact_fit": dict(color="#2a9d3a", lw=2.0, ls="--")}


def plot_fit(result, path, *, title: str | None = None, dpi: int = 110) -> Path:
    """Write the figure of ``result`` (a FitResult) to ``path`` (PNG) and return the path."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.2), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    curves = result.curves
    if "approach" in curves:
        c = curves["approach"]
        ax.plot([v * 1e9 for v in c.x], [v * 1e9 for v in c.y], ".", ms=2.0, color="0.45",
                label=c.label or "approach")
    for s in result.stages:
        if not s.present or s.start is None or s.end is None:
            continue
        lo, hi = sorted((s.start * 1e9, s.end * 1e9))
        ax.axvspan(lo, hi, color=STAGE_COLOURS.get(s.name, "0.8"), alpha=0.18, lw=0,
                   label=f"Stage {s.name}")
    for key, c in curves.items():
        if key == "approach":
            continue
        style = FIT_STYLES.get(key, dict(lw=1.5))
        ax.plot([v * 1e9 for v in c.x], [v * 1e9 for v in c.y], label=c.label or key, **style)
    ax.axvline(0.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("tip–sample separation [nm] (0 = detected contact)")
    ax.set_ylabel("force [nN]")
    txt = []
    for name, scale, unit in (("sigma_c", 1.0, "C/m²"), ("t_c", 1e-9, "nm"),
                              ("N", 1.0, "m⁻³"), ("p", 1e3, "kPa"), ("E_e", 1e6, "MPa")):
        sc = result.parameters.get(name)
        if sc is None:
            continue
        if sc.status in ("fitted", "fixed") and sc.value is not None:
            err = f" ± {sc.stderr / scale:.2g}" if sc.stderr is not None else ""
            tag = " (fixed)" if sc.status == "fixed" else ""
            txt.append(f"{name} = {sc.value / scale:.3g}{err} {unit}{tag}")
        else:
            txt.append(f"{name}: {sc.status}")
    if txt:
        ax.text(0.02, 0.96, "\n".join(txt), transform=ax.transAxes, va="top", fontsize=8)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    ax.set_title(title or Path(str(result.input.get("path") or "curve")).name, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    fig.clear()
    return path
