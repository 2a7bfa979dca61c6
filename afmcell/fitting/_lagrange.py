"""Tensor-product Lagrange stencils of a surrogate's axes (:mod:`afmcell.fitting.surrogate`):
node indices and weights of points on one axis, for arrays and, on the fit's hot path, for
one point in plain floats."""

from __future__ import annotations

import bisect
import math

import numpy as np


def _stencil(t, axis: "Axis", order: int):
    """Node indices ``(m, order+1)`` and Lagrange weights of transformed points ``t``."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    s = order + 1
    n = axis.n
    if axis.uniform:
        xi = (t - axis.t_lo) / axis.h
        i0 = np.minimum(np.maximum(np.floor(xi).astype(np.int64) - axis.shift(order), 0), n - s)
        f = xi - i0
        if order == 1:
            w = np.stack([1.0 - f, f], axis=1)
        else:                                    # 4-point Lagrange on nodes 0, 1, 2, 3
            f1, f2, f3 = f - 1.0, f - 2.0, f - 3.0
            w = np.stack([-f1 * f2 * f3 / 6.0, f * f2 * f3 / 2.0, -f * f1 * f3 / 2.0,
                          f * f1 * f2 / 6.0], axis=1)
        return i0[:, None] + np.arange(s)[None, :], w
    nodes = axis._cached("_nodes_arr", axis.nodes_t)         # read only
    # the cell (at most n - 2) less the shift, within [0, n - s] (shift <= s - 2)
    i0 = np.searchsorted(nodes, t, side="right")
    i0 -= 1 + axis.shift(order)
    np.minimum(np.maximum(i0, 0, out=i0), n - s, out=i0)
    idx = i0[:, None] + np.arange(s)[None, :]
    d = t[:, None] - nodes[idx]                                 # (q, s): t - x_m
    num = np.empty_like(d)
    if s == 2:
        num[:, 0], num[:, 1] = d[:, 1], d[:, 0]
    else:                                                       # prod over m != j of d_m
        d0, d1, d2, d3 = d.T
        a, b = d0 * d1, d2 * d3
        np.multiply(d1, b, out=num[:, 0]), np.multiply(d0, b, out=num[:, 1])
        np.multiply(a, d3, out=num[:, 2]), np.multiply(a, d2, out=num[:, 3])
    num /= axis._denominators(s)[i0]
    return idx, num


def _stencil_scalar(t: float, axis: "Axis", order: int):
    """:func:`_stencil` for one point in plain floats (the per-curve hot path)."""
    s = order + 1
    n = axis.n
    if axis.uniform:
        xi = (t - axis.t_lo) / axis.h
        i0 = min(max(math.floor(xi) - axis.shift(order), 0), n - s)
        f = xi - i0
        if order == 1:
            return i0, np.array([1.0 - f, f])
        f1, f2, f3 = f - 1.0, f - 2.0, f - 3.0
        return i0, np.array([-f1 * f2 * f3 / 6.0, f * f2 * f3 / 2.0, -f * f1 * f3 / 2.0,
                             f * f1 * f2 / 6.0])
    nodes = axis._nodes_list()
    cell = min(bisect.bisect_right(nodes, t) - 1, n - 2)
    i0 = min(max(cell - axis.shift(order), 0), n - s)
    x = nodes[i0:i0 + s]
    w = []
    for j in range(s):
        p = 1.0
        for m in range(s):
            if m != j:
                p *= (t - x[m]) / (x[j] - x[m])
        w.append(p)
    return i0, np.array(w)
