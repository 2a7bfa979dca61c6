"""Parameter recovery on synthetic curves with known truth (issue 6, acceptance 1-2).

:func:`run_recovery` fits every ``*.csv`` of a folder tree that has a ``*.truth.json`` beside
it (``afmcell generate``; ``--forward fe --box`` for FE-made curves over the box), and
compares each reported parameter with the truth of the generator:

- ``fitted``: relative error, and whether the 68 % interval (value +- stderr) covers the truth;
- ``not_determinable``: counted as flagged (never scored as an error: the tool said so);
- the summary per parameter: counts, median and worst |relative error| of the fitted ones, the
  coverage of their 68 % intervals, and the issue's targets (median error ``t_c`` < 5 %,
  ``N`` < 20 %, ``p`` and ``E_e`` < 10 %, coverage 60-76 %) as pass / fail.

The cell radius is given to the fit from the truth (``use_radius``), as a user gives it per curve
from the image (batch manifest). Nothing here changes a fit: it reads the results.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..errors import AfmcellError, InputError
from .settings import FitSettings

#: the issue's targets: median |relative error| of the fitted values
TARGETS = {"t_c": 0.05, "N": 0.20, "p": 0.10, "E_e": 0.10}
COVERAGE = (0.60, 0.76)
NAMES = ("sigma_c", "t_c", "N", "p", "E_e")


def _truth_values(truth: dict) -> dict:
    cm = truth.get("contact_model", {})
    out = {"sigma_c": truth["parameters"]["sigma_c"]["value"]}
    for n in ("t_c", "N", "p", "E_e", "R"):
        if n in cm:
            out[n] = float(cm[n])
    return out


def fit_one(path: Path, *, use_radius: bool = True, settings: FitSettings | None = None,
            fix_truth: tuple = ()) -> dict:
    """One curve: truth, the fitted parameters, and their errors (a dict, JSON-ready).
    ``fix_truth``: names fixed at their true values (``--fix`` as a user who knows them
    would), e.g. ``("E_e",)`` to score ``p`` where it is identifiable."""
    from .pipeline import fit_file
    from .synth import load_truth
    path = Path(path)
    tv = _truth_values(load_truth(path))
    st = settings or FitSettings()
    if use_radius and "R" in tv:
        st = st.with_(cell_radius=tv["R"])
    if fix_truth:
        missing = [n for n in fix_truth if n not in tv]
        if missing:
            raise InputError(f"{path.name}: no true value of {', '.join(missing)} to fix")
        st = st.with_(fix={**(st.fix or {}), **{n: tv[n] for n in fix_truth}})
    row = {"file": path.name, "truth": tv, "params": {}}
    t0 = time.perf_counter()
    try:
        res = next(iter(fit_file(path, st)))
    except AfmcellError as err:
        row["error"] = str(err)
        return row
    row["time_s"] = time.perf_counter() - t0
    for n in NAMES:
        p = res.parameters.get(n)
        if p is None:
            continue
        d = {"status": p.status, "value": p.value, "stderr": p.stderr}
        if p.status == "fitted" and n in tv and tv[n]:
            err = (p.value - tv[n]) / abs(tv[n])
            d["rel_error"] = err
            if p.stderr is not None and math.isfinite(p.stderr):
                d["covered"] = bool(abs(p.value - tv[n]) <= p.stderr)
                d["z"] = (p.value - tv[n]) / p.stderr if p.stderr > 0 else None
        elif p.reason:
            d["reason"] = p.reason
        row["params"][n] = d
    stages = {s.name: s.present for s in res.stages}
    row["stages"] = stages
    gel = res.models.get("gel")
    if gel:
        # what the verdicts were made from, for every parameter (also the withheld ones):
        # a determinability threshold can then be studied on the rows without refitting
        ident = gel.get("identifiability", {})
        row["gel"] = {"best": {n: gel.get("best", {}).get(n) for n in NAMES},
                      "relative_stderr": {n: v.get("relative_stderr") for n, v in ident.items()},
                      "flags": {n: v.get("flags") for n, v in ident.items()},
                      "corr_p_E_e": res.correlations.get("p|E_e"),
                      "profiles": gel.get("profiles", {}), "redchi": gel.get("redchi"),
                      "p_model_error": gel.get("p_model_error")}
    return row


def summarise(rows: list) -> dict:
    """Per parameter: counts by status, median / worst |error|, 68 % coverage, targets."""
    out = {"n_curves": len(rows), "n_errors": sum("error" in r for r in rows), "params": {}}
    for n in NAMES:
        fitted = [r["params"][n] for r in rows if n in r.get("params", {})
                  and r["params"][n]["status"] == "fitted" and "rel_error" in r["params"][n]]
        flagged = sum(1 for r in rows if r.get("params", {}).get(n, {}).get("status")
                      == "not_determinable")
        errs = np.abs([f["rel_error"] for f in fitted])
        cov = [f["covered"] for f in fitted if "covered" in f]
        s = {"n_fitted": len(fitted), "n_not_determinable": flagged,
             "median_abs_error": float(np.median(errs)) if errs.size else None,
             "worst_abs_error": float(np.max(errs)) if errs.size else None,
             "coverage_68": float(np.mean(cov)) if cov else None, "n_coverage": len(cov)}
        if n in TARGETS and errs.size:
            s["target_median"] = TARGETS[n]
            s["median_ok"] = bool(s["median_abs_error"] < TARGETS[n])
            s["coverage_ok"] = bool(COVERAGE[0] <= s["coverage_68"] <= COVERAGE[1]) \
                if cov else None
        out["params"][n] = s
    times = [r["time_s"] for r in rows if "time_s" in r]
    out["median_time_s"] = float(np.median(times)) if times else None
    return out


def run_recovery(folder, *, use_radius: bool = True, settings: FitSettings | None = None,
                 progress=None, fix_truth: tuple = ()) -> dict:
    """Fit every curve with a truth file under ``folder``; rows and their summary
    (``fix_truth``: :func:`fit_one`)."""
    paths = sorted(p for p in Path(folder).rglob("*.csv")
                   if (p.parent / (p.stem + ".truth.json")).exists())
    if not paths:
        raise InputError(f"{folder}: no curves with a .truth.json beside them")
    rows = []
    for p in paths:
        rows.append(fit_one(p, use_radius=use_radius, settings=settings,
                            fix_truth=tuple(fix_truth)))
        if progress:
            progress(rows[-1])
    return {"folder": str(folder), "use_radius": use_radius,
            "fix_truth": list(fix_truth), "rows": rows,
            "summary": summarise(rows)}


def format_summary(summary: dict) -> str:
    lines = [f"{summary['n_curves']} curves ({summary['n_errors']} failed to fit); median "
             f"time per curve {summary['median_time_s'] or float('nan'):.3g} s",
             f"{'param':8s} {'fitted':>6s} {'n.d.':>5s} {'median|err|':>11s} {'worst':>8s} "
             f"{'cover68':>7s}  targets"]
    for n, s in summary["params"].items():
        med = "-" if s["median_abs_error"] is None else f"{100 * s['median_abs_error']:.3g} %"
        wst = "-" if s["worst_abs_error"] is None else f"{100 * s['worst_abs_error']:.3g} %"
        cov = "-" if s["coverage_68"] is None else f"{100 * s['coverage_68']:.0f} %"
        tgt = ""
        if "target_median" in s:
            tgt = (f"median < {100 * s['target_median']:.0f} %: "
                   f"{'ok' if s['median_ok'] else 'MISSED'}; coverage 60-76 %: "
                   f"{'-' if s['coverage_ok'] is None else ('ok' if s['coverage_ok'] else 'MISSED')}")
        lines.append(f"{n:8s} {s['n_fitted']:6d} {s['n_not_determinable']:5d} {med:>11s} "
                     f"{wst:>8s} {cov:>7s}  {tgt}")
    return "\n".join(lines)
