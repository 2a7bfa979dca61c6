"""The free double layer of the Stage II/III fit (:func:`afmcell.fitting.stage23.fit_stage23`
``double_layer_free``): its settings and the term it adds to the cell model."""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ..errors import ParameterError


#: the free residual baseline's coordinates: its level at the fitted contact [N] and its tilt
#: in the separation [N/m]
BASELINE = ("B0_dl", "B1_dl")


def parse(spec: Mapping):
    """``(decay, A_max, prior, baseline)`` [m, N, (N, N) or None, (N, N/m) or None] from
    ``{"decay", "max"[, "prior"][, "baseline"]}``, checked: a positive decay and range, a
    prior ``(mean, sigma)`` with ``sigma > 0`` and the mean inside ``[0, A_max]``, and the
    residual baseline's ranges ``(offset, tilt)`` (each fitted in ``+-`` its value), both
    positive."""
    lam, a_max = float(spec["decay"]), float(spec["max"])
    if not (lam > 0 and a_max > 0 and math.isfinite(lam * a_max)):
        raise ParameterError("double_layer_free needs a positive decay and max")
    prior, base = spec.get("prior"), spec.get("baseline")
    if prior is not None:
        prior = tuple(map(float, prior))
        if not (len(prior) == 2 and prior[1] > 0 and 0 <= prior[0] <= a_max):
            raise ParameterError("double_layer_free prior needs (mean, sigma) with sigma > 0 and "
                                 "the mean in [0, max]")
    if base is not None:
        base = tuple(map(float, base))
        if not (len(base) == 2 and all(b > 0 and math.isfinite(b) for b in base)):
            raise ParameterError("double_layer_free baseline needs positive (offset, tilt) "
                                 "ranges")
    return lam, a_max, prior, base


def with_free_double_layer(model, decay):
    """``(cell, term)``: the cell model without the free double layer's amplitude ``A_dl``
    (which it does not know), and the free double layer ``A_dl exp(-h/decay)`` at the
    separation ``h = max(-(depth + dx), 0)`` (constant ``A_dl`` after the fitted contact),
    plus the residual baseline ``B0_dl + B1_dl h`` (``h = -(depth + dx)``, continued after the
    contact) where those are given; ``(model, None)`` without one."""
    if decay is None:
        return model, None

    def cell(params, depth):
        return model({k: v for k, v in params.items() if k != "A_dl" and k not in BASELINE},
                     depth)

    def term(params, depth):
        z = np.asarray(depth, dtype=float) + float(params.get("dx", 0.0))
        out = float(params["A_dl"]) * np.exp(-np.clip(-z, 0.0, None) / decay)
        if BASELINE[0] in params:        # the residual baseline, on under the contact too
            out = out + float(params[BASELINE[0]]) - float(params[BASELINE[1]]) * z
        return out
    return cell, term


def entry(best, se, decay, coord, noise, free=(), se_t=(), *, at_bound: bool) -> dict:
    """The free double layer's amplitude (the force at the fitted contact) with its error
    (``at_bound``: at an end of its box), and the free residual baseline's level at the
    contact and tilt where it was fitted."""
    a = float(best["A_dl"])
    out = {"force_at_contact": a, "stderr": float(se), "unit": "N", "decay_length": decay,
           "box": [coord.lo, coord.hi], "at_bound": bool(at_bound),
           "noise": noise, "snr": a / noise,
           "equation": "A exp(-h/lambda_D), h = separation before the fitted contact; A after "
                       "it (superposition)"}
    b0, b1 = BASELINE
    if b0 in free:
        out["baseline"] = {"at_contact": float(best[b0]), "at_contact_stderr":
                           float(se_t[free.index(b0)]), "tilt": float(best[b1]),
                           "tilt_stderr": float(se_t[free.index(b1)]), "unit": "N, N/m",
                           "equation": "B0 + B1 h, on under the contact (h < 0)"}
    return out
