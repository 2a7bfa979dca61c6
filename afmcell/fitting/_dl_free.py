"""The free double layer of the Stage II/III fit (:func:`afmcell.fitting.stage23.fit_stage23`
``double_layer_free``): its settings and the term it adds to the cell model."""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ..errors import ParameterError


def parse(spec: Mapping) -> tuple[float, float, tuple[float, float] | None]:
    """``(decay, A_max, prior)`` [m, N, (N, N) or None] from ``{"decay", "max"[, "prior"]}``,
    checked: a positive decay and range, and a prior ``(mean, sigma)`` with ``sigma > 0`` and
    the mean inside ``[0, A_max]``."""
    lam, a_max = float(spec["decay"]), float(spec["max"])
    if not (lam > 0 and a_max > 0 and math.isfinite(lam * a_max)):
        raise ParameterError("double_layer_free needs a positive decay and max")
    prior = spec.get("prior")
    if prior is None:
        return lam, a_max, None
    prior = tuple(map(float, prior))
    if not (len(prior) == 2 and prior[1] > 0 and 0 <= prior[0] <= a_max):
        raise ParameterError("double_layer_free prior needs (mean, sigma) with sigma > 0 and the "
                             "mean in [0, max]")
    return lam, a_max, prior


def with_free_double_layer(model, decay):
    """``(cell, term)``: the cell model without the free double layer's amplitude ``A_dl``
    (which it does not know), and the free double layer ``A_dl exp(-h/decay)`` at the
    separation ``h = max(-(depth + dx), 0)`` (constant ``A_dl`` after the fitted contact);
    ``(model, None)`` without one."""
    if decay is None:
        return model, None

    def cell(params, depth):
        return model({k: v for k, v in params.items() if k != "A_dl"}, depth)

    def term(params, depth):
        z = np.asarray(depth, dtype=float) + float(params.get("dx", 0.0))
        return float(params["A_dl"]) * np.exp(-np.clip(-z, 0.0, None) / decay)
    return cell, term
