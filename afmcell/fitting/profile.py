"""Profile-likelihood intervals for any lmfit fit (``Minimizer`` result or ``ModelResult``).

For one parameter ``theta`` the profile is ``chi2_p(theta) = min over the others of chi2``;
with residuals weighted by the noise (``chi2`` in units of the noise variance) the 68 %
interval is where ``chi2_p - chi2_min <= 1`` (``threshold``; 3.84 for 95 %). The profile is
walked outwards from the optimum in growing steps (the first one the standard error, if
known) with every other free parameter re-fitted, warm-started from the previous point,
and the crossing is solved with Brent's method. A side that reaches the parameter's bound
below the threshold is *open*: the interval is one-sided there (``lower_open`` /
``upper_open``); open on both sides the profile is *flat* and the parameter is not
determined by the data (:mod:`afmcell.fitting.identify` turns this into a status).

Interpretation assumes weighted residuals; with unweighted residuals pass
``scale_by_redchi=True`` (the threshold is then multiplied by the reduced chi-square, as
lmfit's covariance scaling does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import lmfit

from ..errors import ParameterError


@dataclass(frozen=True)
class ProfileInterval:
    name: str
    best: float
    lower: float
    upper: float
    lower_open: bool
    upper_open: bool
    threshold: float
    grid: tuple = ()
    dchi2: tuple = ()
    n_refits: int = 0
    improved: bool = False          # a lower chi2 was found on the profile: the fit was not optimal
    notes: tuple = field(default_factory=tuple)

    @property
    def flat(self) -> bool:
        return self.lower_open and self.upper_open

    @property
    def status(self) -> str:
        if self.flat:
            return "flat"
        if self.lower_open or self.upper_open:
            return "one_sided"
        return "ok"

    @property
    def half_width(self) -> float | None:
        if self.lower_open or self.upper_open:
            return None
        return 0.5 * (self.upper - self.lower)

    def to_dict(self) -> dict:
        return {"name": self.name, "best": self.best, "lower": self.lower, "upper": self.upper,
                "lower_open": self.lower_open, "upper_open": self.upper_open,
                "status": self.status, "threshold": self.threshold, "n_refits": self.n_refits,
                "improved": self.improved, "grid": list(self.grid), "dchi2": list(self.dchi2),
                "notes": list(self.notes)}


class _Profiler:
    def __init__(self, fit, result, name, method, fit_kws):
        self.fit = fit
        self.result = result if result is not None else fit
        self.name = name
        self.method = method or getattr(self.result, "method", None) or "leastsq"
        self.fit_kws = dict(fit_kws or {})
        params = self.result.params
        if name not in params:
            raise ParameterError(f"no parameter {name!r} in the fit; have {', '.join(params)}")
        if not params[name].vary:
            raise ParameterError(f"parameter {name!r} is fixed in the fit; nothing to profile")
        self.chi2_min = float(self.result.chisqr)
        self.others = [p for p, v in params.items() if v.vary and p != name and not v.expr]
        self.warm = params.copy()
        self.n = 0
        self.cache = {}

    def chi2(self, value: float) -> float:
        key = float(value)
        if key in self.cache:
            return self.cache[key]
        params = self.warm.copy()
        params[self.name].set(value=key, vary=False)
        if self.others:
            mini = lmfit.Minimizer(self.fit.userfcn, params, fcn_args=self.fit.userargs,
                                   fcn_kws=self.fit.userkws, nan_policy="propagate",
                                   calc_covar=False)
            res = mini.minimize(method=self.method, **self.fit_kws)
            c2 = float(res.chisqr)
            if np.isfinite(c2):
                self.warm = res.params.copy()
        else:
            r = np.asarray(self.fit.userfcn(params, *self.fit.userargs, **self.fit.userkws))
            c2 = float(np.sum(r * r))
        self.n += 1
        c2 = c2 if np.isfinite(c2) else math.inf
        self.cache[key] = c2
        return c2


def profile_interval(fit, name: str, *, result=None, threshold: float = 1.0,
                     scale_by_redchi: bool = False, step: float | None = None,
                     max_steps: int = 16, growth: float = 1.6, rtol: float = 1e-3,
                     method: str | None = None, fit_kws: dict | None = None) -> ProfileInterval:
    """Profile-likelihood interval of ``name``.

    ``fit`` is the ``lmfit.Minimizer`` that produced ``result`` (a ``MinimizerResult``), or a
    ``ModelResult`` (which is its own minimizer; leave ``result`` out). ``method`` defaults to
    the fit's. ``step`` is the first step (default: the standard error, else 5 % of the value
    or of the bound range).
    """
    prof = _Profiler(fit, result, name, method, fit_kws)
    res = prof.result
    par = res.params[name]
    best = float(par.value)
    thr = float(threshold) * (float(res.redchi) if scale_by_redchi else 1.0)
    lo_b = float(par.min) if np.isfinite(par.min) else -math.inf
    hi_b = float(par.max) if np.isfinite(par.max) else math.inf
    if step is None:
        if par.stderr is not None and np.isfinite(par.stderr) and par.stderr > 0:
            step = float(par.stderr)
        elif np.isfinite(lo_b) and np.isfinite(hi_b):
            step = 0.05 * (hi_b - lo_b)
        else:
            step = 0.05 * abs(best) if best != 0 else 0.05
    step = max(step, 1e-12 * max(1.0, abs(best)))
    grid, d2 = [best], [0.0]
    notes = []
    min_seen = prof.chi2_min

    def dchi(v):
        nonlocal min_seen
        c = prof.chi2(v)
        min_seen = min(min_seen, c)
        return c - prof.chi2_min

    ends, opens = [], []
    for sign, bound in ((-1.0, lo_b), (+1.0, hi_b)):
        prev, prev_d = best, 0.0
        h = step
        end, is_open = None, False
        for _ in range(max_steps):
            v = prev + sign * h
            at_bound = (sign < 0 and v <= bound) or (sign > 0 and v >= bound)
            if at_bound:
                v = bound
            dv = dchi(v)
            grid.append(v)
            d2.append(dv)
            if dv >= thr:
                end = _crossing(dchi, prev, prev_d, v, dv, thr, rtol * max(step, 1e-300))
                break
            if at_bound:
                end, is_open = bound, True
                break
            prev, prev_d = v, dv
            h *= growth
        if end is None:                      # ran out of steps below the threshold
            end, is_open = prev, True
            notes.append(f"{'lower' if sign < 0 else 'upper'} side: threshold not reached in "
                         f"{max_steps} steps (to {prev:g})")
        ends.append(end)
        opens.append(is_open)
    order = np.argsort(grid)
    improved = min_seen < prof.chi2_min - 1e-6 * max(1.0, abs(prof.chi2_min)) - 1e-3 * thr
    if improved:
        notes.append(f"the profile found chi2 {min_seen:.6g} below the fit's {prof.chi2_min:.6g}")
    return ProfileInterval(name, best, float(ends[0]), float(ends[1]), opens[0], opens[1], thr,
                           tuple(float(grid[i]) for i in order), tuple(float(d2[i]) for i in order),
                           prof.n, bool(improved), tuple(notes))


def _crossing(f, a, fa, b, fb, thr, xtol):
    """Solve ``f(x) = thr`` between ``a`` (below) and ``b`` (above) by Brent's method."""
    from scipy.optimize import brentq
    if not np.isfinite(fb):
        return b
    try:
        return float(brentq(lambda x: f(x) - thr, a, b, xtol=xtol, maxiter=40))
    except (ValueError, RuntimeError):
        # not a clean bracket (noisy re-fits): linear interpolation between the two points
        return float(a + (thr - fa) / (fb - fa) * (b - a)) if fb != fa else float(b)


def profile_all(fit, names=None, *, result=None, **kw) -> dict:
    """:func:`profile_interval` for each free parameter (or ``names``)."""
    res = result if result is not None else fit
    names = names or [n for n, p in res.params.items() if p.vary and not p.expr]
    return {n: profile_interval(fit, n, result=result, **kw) for n in names}


def crossing(xs, dchi2, side, level):
    """Where a profile ``(xs, dchi2)`` (sorted in ``xs``) first crosses ``level`` on one side
    (``side`` -1 or +1) of its lowest point, interpolated linearly in ``sqrt(Delta chi^2)``,
    which is linear in ``x`` (exact) for a quadratic profile; ``None`` if it never does."""
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(dchi2, dtype=float)
    i0 = int(np.argmin(ys))
    prev = i0
    for i in (range(i0, -1, -1) if side < 0 else range(i0, xs.size)):
        if ys[i] >= level:
            a, b = math.sqrt(max(ys[prev], 0.0)), math.sqrt(max(ys[i], 0.0))
            f = (math.sqrt(level) - a) / (b - a) if b != a else 0.0
            return float(xs[prev] + f * (xs[i] - xs[prev]))
        prev = i
    return None
