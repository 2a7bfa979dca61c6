"""Model comparison on Stage II (docs/inversion.md): the classic Alexander–de Gennes brush
(:mod:`afmcell.physics.brush`, Butt et al. 1999) and the apparent Hertz modulus fitted to the
same Stage II points as the gel model, with AIC/BIC (known-noise forms ``chi2 + 2k`` and
``chi2 + k ln n``), so that results can be compared with earlier literature."""

from __future__ import annotations

import math
from typing import Callable

import lmfit
import numpy as np

from ..errors import ParameterError
from ..params import PARAMS
from ..physics import brush


def compare_stage2(d, f, noise, best, *, gel_model, double_layer=None, other=None,
                   n_gel_stage2: int = 2, hertz: Callable | None = None,
                   stage2_end: float | None = None) -> dict:
    """Brush (Alexander–de Gennes) and Hertz fits on the Stage II points, AIC/BIC vs the gel."""
    other = dict(other or {})
    end = stage2_end if stage2_end is not None else best["t_c"]
    sel = (d > 0) & (d <= end)
    out = {}
    n = int(sel.sum())
    if n < 5:
        return {"comparison": {"stage": "II", "valid": False,
                               "notes": f"only {n} Stage II points: no model comparison"}}
    ds, fs = d[sel], f[sel]
    dl = np.asarray(double_layer(ds), dtype=float) if double_layer else np.zeros_like(ds)
    chi_gel = float(np.sum(((fs - gel_model(ds) - dl) / noise) ** 2))
    table = {"gel": (chi_gel, n_gel_stage2)}
    R_t = float(other.get("R_t", PARAMS["R_t"].default))
    T = float(other.get("T", PARAMS["T"].default))
    # brush: parameters L0 (>= deepest Stage II point) and log10 Gamma
    pb = lmfit.Parameters()
    dmax = float(ds.max())
    pb.add("L0", value=max(1.2 * dmax, best["t_c"]), min=dmax * 1.0001, max=20 * dmax)
    pb.add("lg_Gamma", value=15.0, min=10.0, max=19.0)

    def rb(p):
        m = brush.adg_force_indentation(ds, R_t, p["L0"].value, 10 ** p["lg_Gamma"].value, T=T)
        return (fs - m - dl) / noise
    fits = []
    for lg in (13.0, 15.0, 17.0):
        pb["lg_Gamma"].set(value=lg)
        fits.append(lmfit.minimize(rb, pb, method="least_squares", max_nfev=400))
    rbest = min(fits, key=lambda r: r.chisqr)
    L0 = float(rbest.params["L0"].value)
    table["brush"] = (float(rbest.chisqr), 2)
    out["brush"] = {"model": "alexander_de_gennes",
                    "equation": "F = 50 kT R_t L0 Gamma^1.5 exp(-2 pi (L0 - d)/L0) (Butt 1999)",
                    "L0": L0, "L0_unit": "m", "Gamma": 10 ** float(rbest.params["lg_Gamma"].value),
                    "Gamma_unit": "m^-2", "chisqr": float(rbest.chisqr),
                    "validity": brush.adg_validity_report(L0 - ds, L0),
                    "valid": bool(brush.adg_validity_report(L0 - ds, L0)["valid"])}
    if hertz is not None:
        g = np.asarray(hertz(ds, 1.0), dtype=float)
        w = 1.0 / noise ** 2
        E = float(np.sum(w * g * (fs - dl)) / np.sum(w * g * g))
        if not np.allclose(hertz(ds, 2.0), 2 * g, rtol=1e-9, atol=0):
            raise ParameterError("the Hertz callable must be linear in the modulus")
        chi_h = float(np.sum(((fs - dl - E * g) / noise) ** 2))
        table["hertz"] = (chi_h, 1)
        out["hertz"] = {"model": "hertz_apparent", "E_app": E, "E_app_unit": "Pa",
                        "E_app_stderr": float(1.0 / math.sqrt(np.sum(w * g * g))),
                        "chisqr": chi_h, "valid": True}
    else:
        out["hertz"] = {"model": "hertz_apparent", "valid": False,
                        "notes": "not computed: no Hertz callable given"}
    aic = {m: c + 2 * k for m, (c, k) in table.items()}
    bic = {m: c + k * math.log(n) for m, (c, k) in table.items()}
    pref = min(aic, key=aic.get)
    out["comparison"] = {"stage": "II", "n_points": n, "depth_range": [float(ds.min()), dmax],
                         "chisqr": {m: c for m, (c, _) in table.items()},
                         "n_params": {m: k for m, (_, k) in table.items()},
                         "aic": aic, "bic": bic, "preferred_aic": pref,
                         "delta_aic": {m: a - aic[pref] for m, a in aic.items()},
                         "valid": True,
                         "notes": f"on the {n} Stage II points; gel counts its Stage II "
                                  f"parameters ({n_gel_stage2})"}
    for m in out:
        if m in table and "aic" not in out[m]:
            out[m]["aic"], out[m]["bic"] = aic[m], bic[m]
    return out
