"""``--refine fe`` (issue 6): a surrogate optimum of :func:`~afmcell.fitting.stage23.fit_stage23`
polished with the full forward model, and the difference reported."""
from __future__ import annotations

from typing import Callable

import numpy as np

from .box import DEFAULT_BOX, NAMES, at_bound
from .stage23 import NUISANCE, Stage23Result, fit_stage23


def refine_stage23(depth, force, first: Stage23Result, forward: Callable, *, noise: float,
                   max_nfev: int = 60, surrogate: Callable | None = None,
                   **kw) -> Stage23Result:
    """``--refine fe``: polish a surrogate optimum with the full forward model.

    One start at ``first``'s optimum, the same box, fixes and priors (pass them in ``kw``),
    ``forward`` (e.g. ``surrogate_cell.fe_forward``) as the model and a small evaluation budget.
    Only what ``first`` determined is polished: a parameter it did not determine (status not
    ``fitted``, or at a bound of the box) is held at its surrogate optimum, so the budget goes
    to the parameters the data carry. ``models["refine"]`` reports, for every parameter, the
    surrogate's and the refined optimum (relative change, and in units of the surrogate's
    standard error where it has one), which were held, whether the budget ran out, and, with
    ``surrogate`` (the fit's model), the difference of the two models at the surrogate's
    optimum (the first full evaluation): the surrogate's own error on this curve.
    """
    init = {n: v for n, v in first.best.items() if n in NAMES or n in NUISANCE}
    box = {**DEFAULT_BOX, **(kw.get("box") or {})}
    box.update({n: (lo, hi, box[n][2]) for n, (lo, hi) in (kw.get("priors") or {}).items()})
    fix = dict(kw.get("fix") or {})
    held = {}
    for n in NAMES:
        if n in fix:
            continue
        par = first.parameters.get(n)
        lo, hi, scale = box[n]
        v = float(first.best[n])
        if par is None or par.status != "fitted" or at_bound(v, lo, hi, scale):
            held[n] = min(max(v, lo), hi)
    calls = []

    def recording(params, d):
        out = forward(params, d)
        if not calls:
            calls.append((dict(params), np.array(d, dtype=float), np.array(out, dtype=float)))
        return out
    kw = dict(kw, starts=1, initial=init, max_nfev=max_nfev, fix={**fix, **held})
    kw.setdefault("compare", False)
    res = fit_stage23(depth, force, recording, noise=noise, model_name="gel_refined", **kw)
    delta = {}
    for n in NAMES:
        a, b = first.best.get(n), res.best.get(n)
        if a is None or b is None:
            continue
        se = first.parameters[n].stderr if n in first.parameters else None
        delta[n] = {"surrogate": float(a), "refined": float(b),
                    "relative_change": float((b - a) / a) if a else None,
                    "in_stderr": float((b - a) / se) if se else None,
                    "held": n in held or n in fix,
                    "status": res.parameters[n].status if n in res.parameters else None}
    nfev = int(res.models["gel_refined"]["nfev"])
    out = {"delta": delta, "held": sorted(held), "nfev": nfev,
           "budget_exhausted": nfev >= max_nfev,
           "chisqr_surrogate": first.models.get("gel", {}).get("chisqr"),
           "chisqr_refined": res.models["gel_refined"]["chisqr"]}
    if surrogate is not None and calls:
        p0, d0, f_fe = calls[0]
        f_s = np.asarray(surrogate(p0, d0), dtype=float)
        sel = np.abs(f_fe) > noise            # where the force is resolvable
        if sel.any():
            r = np.abs(f_s[sel] - f_fe[sel]) / np.abs(f_fe[sel])
            out["surrogate_vs_full_at_optimum"] = {
                "median_rel": float(np.median(r)), "max_rel": float(np.max(r)),
                "n_points": int(sel.sum()), "where": "points with |F| > noise"}
    res.models["refine"] = out
    return res
