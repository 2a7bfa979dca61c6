"""Segmentation of a processed approach curve into Stages I, II and III (docs/segmentation.md).

Input: tip–sample separation ``x`` [m] (positive before contact, any reference), force ``F``
[N] (baseline removed, positive repulsive) and the baseline noise ``noise_rms`` [N].

Boundaries (all in the input's separation coordinate, metres):

- **Stage III** (envelope): the deep end where the local slope ``k = -dF/dx`` is nearly constant.
  Its start (II -> III) is where, walking outward from the deepest point, the local slope falls
  to half of the Stage III slope, i.e. where capsule and envelope are equally compliant (two
  springs in series). Absent when the slope is still rising at the deepest point (the tip never
  reaches the envelope).
- **Contact** (I -> II): if a long-range repulsion rises *before* a plateau (the force grows
  exponentially, then nearly stops growing where the tip touches the soft capsule), a piecewise
  fit ``A exp(-(x - x_c)/lambda)`` for ``x >= x_c`` and ``A + b (x_c - x) + c (x_c - x)^2`` for
  ``x < x_c`` gives ``x_c`` with its standard error. Otherwise (no Stage I) contact is taken as
  the onset of force above the noise, and flagged as an upper bound on the separation: a soft
  capsule may be touched well before it pushes back measurably.
- **Stage I start**: where the fitted exponential equals ``threshold`` (2) times the noise.
  Stage I is present only if the repulsion at contact is at least ``resolvable`` (3) times the
  noise and its decay length is longer than twice the sampling step.

Each boundary carries a standard error (from the fit covariance, propagated; or from the local
slope noise for II -> III, with the sampling step as a floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, NoContactError


@dataclass(frozen=True)
class Boundary:
    value: float | None        # separation [m]
    stderr: float | None
    method: str = ""


@dataclass(frozen=True)
class StageSpan:
    name: str                  # "I", "II", "III"
    present: bool
    start: Boundary | None = None
    end: Boundary | None = None
    reason: str | None = None


@dataclass(frozen=True)
class Segmentation:
    stages: tuple              # of StageSpan (I, II, III)
    contact: Boundary          # I -> II, separation [m]
    contact_resolved: bool     # False: contact is the onset of measurable force (upper bound)
    stage1_fit: dict = field(default_factory=dict)   # A, lambda, x_c and their stderr
    stage3_slope: float | None = None                # N/m, line through the deeper half
    stage3_slope_stderr: float | None = None         # N/m
    step: float = 0.0                                # sampling step [m]
    notes: tuple = ()

    def stage(self, name):
        return next(s for s in self.stages if s.name == name)


@dataclass(frozen=True)
class SegmentOptions:
    threshold: float = 2.0         # Stage I start: force = threshold * noise
    resolvable: float = 3.0        # Stage I present if force at contact >= resolvable * noise
    slope_window: float = 12e-9    # m, local-slope (Savitzky-Golay) window
    stage1_window: float = 40e-9   # m, wider slope window to find the Stage I plateau
    onset_sigma: float = 4.0       # force onset: smoothed force above onset_sigma * its noise
    stage3_flatness: float = 0.3   # max relative slope change across the deepest Stage III part
    stage3_min_length: float = 20e-9   # m, shortest Stage III accepted ...
    stage3_min_length_steep: float = 6e-9   # m ... unless it is a steep step (below)
    stage3_steep_ratio: float = 10.0   # step: final slope >= this x the slope one window before
    stage3_short_window: float = 40e-9  # m, deep part re-examined on the raw points (below)
    stage3_min_points: int = 12        # raw points a short steep Stage III must hold
    stage3_min_rise: float = 20.0      # ... and its force rise, in units of the noise
    debye_length: float | None = None  # m: if given, lambda is fixed in the contact fit
    plateau_drop: float = 0.4      # Stage I: slope after contact below this fraction of before
    post_contact_linear: bool = False  # fit a linear post-contact term (else quadratic only)


def _uniform(x, F, noise):
    """Sort by separation (descending, approach order) and average onto a uniform grid."""
    order = np.argsort(-x, kind="stable")
    x, F = x[order], F[order]
    dx = np.abs(np.diff(x))
    dx = dx[dx > 0]
    if dx.size < 10:
        raise InputError("curve has too few distinct separation values to segment")
    step = float(np.median(dx))
    n = int(math.floor((x[0] - x[-1]) / step)) + 1
    if n < 20:
        raise InputError("curve spans too short a separation range to segment")
    edges = x[0] + step / 2 - step * np.arange(n + 1)
    idx = np.clip(((x[0] + step / 2 - x) / step).astype(int), 0, n - 1)
    cnt = np.bincount(idx, minlength=n).astype(float)
    sums = np.bincount(idx, weights=F, minlength=n)
    centres = 0.5 * (edges[:-1] + edges[1:])
    ok = cnt > 0
    Fg = np.interp(-centres, -centres[ok], sums[ok] / cnt[ok])
    cnt_f = np.where(ok, cnt, 1.0)
    sg = noise / np.sqrt(cnt_f)
    return centres, Fg, sg, step


def _slope(Fg, step, window_pts):
    from scipy.signal import savgol_filter
    w = max(5, window_pts | 1)
    # k = -dF/dx; grid x decreases with index, so dF/dindex * (1/-step) ... dF/dx = dF/di / (-step)
    return savgol_filter(Fg, w, 2, deriv=1, delta=step)  # = dF/di / step = -dF/dx


def _stage3(xg, Fg, k, step, opts, noise):
    """II -> III boundary by the half-slope criterion; returns (present, x3, err, slope, note)."""
    n = len(xg)
    deep = max(5, int(round(6e-9 / step)))
    k_end = float(np.median(k[-deep:]))
    if not k_end > 0:
        return False, None, None, None, "no rising force at the deepest point"
    below = np.nonzero(k[:-deep] < 0.5 * k_end)[0]
    if below.size == 0:
        return False, None, None, None, "slope never falls to half its deepest value"
    i = int(below[-1])                          # last index (deepest) with slope < k_end/2
    # linear interpolation of the crossing between i and i+1
    k0, k1 = k[i], k[i + 1]
    frac = (0.5 * k_end - k0) / (k1 - k0) if k1 != k0 else 0.0
    x3 = float(xg[i] - frac * step)
    # flatness of the deep part: slope over the deepest 40% vs the 40% before it
    m = n - (i + 1)
    if m < 6:
        return False, None, None, None, "too few points beyond the half-slope point"
    seg = k[i + 1:]
    third = max(2, int(0.4 * m))
    k_deep, k_mid = float(np.median(seg[-third:])), float(np.median(seg[:third]))
    # the half-slope point sits in the transition: the flatness test uses the deepest part only
    lin_x, lin_F = xg[-2 * third:], Fg[-2 * third:]
    A = np.vstack([lin_x, np.ones_like(lin_x), lin_x ** 2]).T
    coef, *_ = np.linalg.lstsq(A, lin_F, rcond=None)
    span = lin_x[0] - lin_x[-1]
    slope_change = abs(2 * coef[2] * span) / max(k_deep, 1e-30)
    length = x3 - xg[-1]
    # a short Stage III counts only as a steep step: the tip meets the envelope through the
    # squeezed capsule (FE: a Stage II of pN, then 0.1-0.5 N/m), the final slope more than
    # stage3_steep_ratio x the slope one slope window before the half-slope point; a
    # stiffening capsule or a smooth indentation (Hertz: slope ~ sqrt(d)) stiffens gradually
    w_pts = max(5, int(round(opts.slope_window / step)) | 1)
    sk = noise * math.sqrt(12.0 / (w_pts ** 3)) / step   # slope noise of a local linear fit
    j = max(0, i - w_pts)                       # one slope window before the half-slope point
    k_before = max(float(k[j]), 2.0 * sk)
    steep = k_end >= opts.stage3_steep_ratio * k_before
    if length < opts.stage3_min_length and not (steep and length >=
                                                 opts.stage3_min_length_steep):
        why = (f"and not a steep step: slope {k_end:.3g} N/m against {k_before:.3g} N/m one "
               f"slope window before it" if length >= opts.stage3_min_length_steep
               else f"< {opts.stage3_min_length_steep * 1e9:.3g} nm")
        return False, None, None, None, (
            f"the near-linear deep part is only {length * 1e9:.3g} nm long (< "
            f"{opts.stage3_min_length * 1e9:.3g} nm, {why}): no resolved envelope response")
    if slope_change > opts.stage3_flatness:
        return False, None, None, None, (
            f"force still curving at the deepest point (slope changes {slope_change:.0%} over "
            f"the last {span * 1e9:.3g} nm): the tip does not reach a linear envelope response")
    # uncertainty: slope noise / slope gradient at the crossing, floored by the step
    dkdx = abs(k1 - k0) / step if k1 != k0 else 0.0
    err = math.hypot(sk / dkdx if dkdx > 0 else w_pts * step, step)
    # the Stage III slope: a straight line through the deeper half of the stage
    half = xg <= 0.5 * (x3 + xg[-1])
    xs, Fs = xg[half], Fg[half]
    sxx = float(np.sum((xs - xs.mean()) ** 2))
    k_lin = -float(np.polyfit(xs, Fs, 1)[0])
    k_err = noise / math.sqrt(sxx) if sxx > 0 else float("nan")
    return True, x3, err, (k_lin, k_err), (f"Stage III slope {k_lin:.4g} +- {k_err:.2g} N/m "
                                           f"(deeper half; local {k_deep:.4g}, near the onset "
                                           f"{k_mid:.4g})")


#: the reasons of :func:`_stage3` that say the deep part is too short for the grid: the raw
#: points are then looked at (:func:`_stage3_short`)
_TOO_SHORT = ("too few points beyond the half-slope point", "the near-linear deep part is only")


def _hinge(x, F, x3):
    """Continuous broken line through (x, F) with its knee at ``x3``: ``a + k (x3 - x)`` for
    ``x <= x3`` (Stage III), ``a - s (x - x3)`` beyond (the end of Stage II); least squares.
    Returns ``(a, k, s, ssr)``."""
    d = x3 - x
    M = np.vstack([np.ones_like(x), np.where(d > 0, d, 0.0), np.where(d < 0, d, 0.0)]).T
    coef, *_ = np.linalg.lstsq(M, F, rcond=None)
    r = M @ coef - F
    return float(coef[0]), float(coef[1]), float(coef[2]), float(r @ r)


def _stage3_short(x, F, noise, opts):
    """A Stage III too short for the uniform grid, looked for on the raw points.

    On a stiff cell the envelope takes the tip to the trigger force within a few nm of
    separation, yet the cantilever records tens of points there (the separation step shrinks
    by ``k_c / (k_c + k_III)``); averaged onto the grid of the median spacing they are a
    handful of cells. Here the deepest ``stage3_short_window`` of raw points is fitted with a
    broken line (:func:`_hinge`, knee scanned over the raw separations, then refined). Stage
    III is accepted if it holds ``stage3_min_points`` raw points, its force rises by
    ``stage3_min_rise`` x the noise, it is a steep step (slope >= ``stage3_steep_ratio`` x the
    slope of the part before the knee, or 10 x twice that slope's error), and it is straight:
    a quadratic through its deepest 80 % changes the slope by at most ``stage3_flatness`` plus
    twice that change's error (from the scatter about the quadratic).
    Returns ``(present, x3, err, (k, k_err), note)`` like :func:`_stage3`.
    """
    order = np.argsort(-x, kind="stable")
    x, F = x[order], F[order]
    sel = x <= x[-1] + opts.stage3_short_window
    xs, Fs = x[sel], F[sel]
    m_min = opts.stage3_min_points
    if xs.size < 2 * m_min:
        return False, None, None, None, "too few raw points in the deep part"
    cand = np.unique(xs[m_min:-m_min])
    if cand.size == 0:
        return False, None, None, None, "too few raw points in the deep part"
    ssr = np.array([_hinge(xs, Fs, c)[3] for c in cand])
    j = int(np.argmin(ssr))
    lo, hi = cand[max(j - 1, 0)], cand[min(j + 1, cand.size - 1)]
    from scipy.optimize import minimize_scalar
    if hi > lo:
        r = minimize_scalar(lambda c: _hinge(xs, Fs, c)[3], bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-13})
        x3 = float(r.x)
    else:
        x3 = float(cand[j])
    _, k, s2, _ = _hinge(xs, Fs, x3)
    in3 = xs <= x3
    n3 = int(in3.sum())
    length = x3 - float(xs[-1])
    rise = k * length
    pre = ~in3
    sxx_pre = float(np.sum((xs[pre] - xs[pre].mean()) ** 2)) if pre.sum() > 2 else 0.0
    s_err = noise / math.sqrt(sxx_pre) if sxx_pre > 0 else math.inf
    k_before = max(abs(s2), 2.0 * s_err)
    if n3 < m_min or not rise >= opts.stage3_min_rise * noise:
        return False, None, None, None, (
            f"short deep part ({length * 1e9:.3g} nm, {n3} raw points, force rise "
            f"{max(rise, 0.0) / noise:.3g} x noise): no resolved envelope response")
    if not k >= opts.stage3_steep_ratio * k_before:
        return False, None, None, None, (
            f"the deep part is only {length * 1e9:.3g} nm long and not a steep step (slope "
            f"{k:.3g} N/m against {k_before:.3g} N/m before it): no resolved envelope response")
    x3s, F3s = xs[in3], Fs[in3]
    # the knee is rounded (two springs in series): the flatness test, as on the grid, uses the
    # deepest 80 % of the stage only
    deep3 = slice(n3 - max(int(0.8 * n3), 6), None)
    xq, Fq = x3s[deep3] - x3, F3s[deep3]
    q, cov = np.polyfit(xq, Fq, 2, cov="unscaled")
    span = float(xq[0] - xq[-1])
    change = abs(2 * q[0] * span) / max(k, 1e-30)
    # the curvature's own noise: the scatter about the parabola (the deflection noise enters
    # the separation too, so it exceeds the force noise by about k / k_c), not less than noise
    res = Fq - np.polyval(q, xq)
    s_r = max(noise, math.sqrt(float(res @ res) / max(xq.size - 3, 1)))
    change_err = 2 * span * s_r * math.sqrt(max(cov[0, 0], 0.0)) / max(k, 1e-30)
    if change - 2 * change_err > opts.stage3_flatness:
        return False, None, None, None, (
            f"force still curving at the deepest point (slope changes {change:.0%} +- "
            f"{change_err:.0%} over the last {span * 1e9:.3g} nm): the tip does not reach a "
            "linear envelope response")
    sxx = float(np.sum((x3s - x3s.mean()) ** 2))
    k_err = s_r / math.sqrt(sxx)
    # the knee's error: where the Stage III line meets the level before it, shifted by the
    # line's intercept error at the knee (noise / sqrt(n3), as for a line's centroid value)
    err = math.hypot(s_r / math.sqrt(n3) / k, length / n3)
    return True, x3, err, (k, k_err), (
        f"Stage III slope {k:.4g} +- {k_err:.2g} N/m (short steep Stage III: {length * 1e9:.3g}"
        f" nm, {n3} raw points, broken-line fit on the raw points)")


def _onset(xg, Fg, sg, opts, stop):
    """Largest x from which the smoothed force stays above onset_sigma x its noise to ``stop``."""
    w = 5
    ker = np.ones(w) / w
    Fs = np.convolve(Fg, ker, mode="same")
    ss = np.sqrt(np.convolve(sg ** 2, ker, mode="same") / w)
    above = Fs > opts.onset_sigma * ss
    above[stop:] = True
    bad = np.nonzero(~above)[0]
    if bad.size == 0:
        return 0
    j = int(bad[-1]) + 1
    return j if j < len(xg) else None


def _piecewise(xg, Fg, sg, x_c0, lam0, lo, hi, linear=False, lam_fixed=False):
    """Fit the exponential-then-plateau model on indices [lo, hi); return params and covariance.

    Parameters ``(A, lambda, x_c, b, c, e0, e1)``; ``b`` (a linear post-contact term) is fitted
    only if ``linear``, else fixed at 0 (the capsule's force starts quadratically in the depth);
    ``e0 + e1 (x - x_mid)/L`` is a residual linear baseline over the window.
    """
    from scipy.optimize import least_squares
    x, F, s = xg[lo:hi], Fg[lo:hi], sg[lo:hi]
    A0 = max(float(np.interp(-x_c0, -x, F)), 1e-15)
    sb = float(np.median(s))
    sc = np.array([A0, lam0, lam0, A0 / lam0, A0 / lam0 ** 2, sb, sb])
    free = np.array([True, not lam_fixed, True, bool(linear), True, True, True])
    xm, L = 0.5 * (x[0] + x[-1]), max(0.5 * (x[0] - x[-1]), 1e-12)

    def model(q):
        p = pfull.copy()
        p[free] = q
        A, lam, xc, b, c, e0, e1 = p * sc
        u = x - xc
        pre = A * np.exp(-np.clip(u, 0, None) / lam)
        d = np.clip(-u, 0, None)
        return pre + b * d + c * d * d + e0 + e1 * (x - xm) / L

    def res(q):
        return (model(q) - F) / s

    pfull = np.array([1.0, 1.0, x_c0 / lam0, 0.0, 0.0, 0.0, 0.0])
    p0 = pfull[free]
    lb = np.array([0.0, 1e-3, (x[-1]) / lam0, 0.0, -np.inf, -np.inf, -np.inf])[free]
    ub = np.array([np.inf, 1e3, (x[0]) / lam0, np.inf, np.inf, np.inf, np.inf])[free]
    p0 = np.clip(p0, lb + 1e-12, ub - 1e-12)
    r = least_squares(res, p0, bounds=(lb, ub), x_scale="jac", max_nfev=2000)
    J = r.jac
    cov = np.full((7, 7), 0.0)
    try:
        cf = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cf = np.full((free.sum(), free.sum()), np.nan)
    cov[np.ix_(free, free)] = cf
    p = pfull.copy()
    p[free] = r.x
    p = p * sc
    cov = cov * np.outer(sc, sc)
    return p, cov, r


def _scan_contact(xg, Fg, sg, lo, hi, lam0, x_guess, halfwidth, linear=False,
                  lam_fixed=False):
    """Profile scan of the piecewise model over (x_c, lambda), linear in (A, b, c)."""
    x, F, s = xg[lo:hi], Fg[lo:hi], sg[lo:hi]
    xcs = x[(x <= x_guess + 2 * halfwidth) & (x >= x_guess - 2 * halfwidth)]
    if xcs.size == 0:
        return x_guess, lam0
    lams = [lam0] if lam_fixed else lam0 * np.geomspace(0.3, 3.0, 15)
    one = np.ones_like(x)
    xs_ = (x - 0.5 * (x[0] + x[-1])) / max(0.5 * (x[0] - x[-1]), 1e-12)
    best = (np.inf, x_guess, lam0)
    for lam in lams:
        for xc in xcs:
            u = x - xc
            d = np.clip(-u, 0, None)
            cols = [np.exp(-np.clip(u, 0, None) / lam), d * d, one, xs_]
            if linear:
                cols.append(d)
            M = np.vstack(cols).T / s[:, None]
            coef, res, *_ = np.linalg.lstsq(M, F / s, rcond=None)
            chi = float(np.sum((M @ coef - F / s) ** 2))
            if chi < best[0] and coef[0] > 0:
                best = (chi, float(xc), float(lam))
    return best[1], best[2]


def _find_stage1(xg, Fg, sg, step, j_on, end_ii, w_pts, opts, noise_rms, window):
    """Look for an exponential rise followed by a plateau; returns (stage1, fit1, note)."""
    n = len(xg)
    stage1, fit1, note = None, {}, None
    w1 = max(5, int(round(window / step)) | 1)
    sk = float(noise_rms) * math.sqrt(12.0 / (w1 ** 3)) / step   # slope noise, wide window
    if end_ii - j_on > 3 * w_pts and w1 < n:
        k1 = _slope(Fg, step, w1)
        ks = k1[j_on:end_ii]
        run = np.maximum.accumulate(ks)
        sig = run > 5 * sk
        cand = np.nonzero(sig & (ks < opts.plateau_drop * run))[0]
        # a plateau, not a noise dip: the slope stays low over the next window
        drop = np.array([j for j in cand
                         if np.median(ks[j:j + w1]) < opts.plateau_drop * run[j]], dtype=int)
        if drop.size:
            # the strongest rise followed by a plateau: first drop after the highest peak
            best = run[drop].max()
            drop = drop[run[drop] >= best]
        if drop.size and j_on + drop[0] < end_ii - w_pts:
            i_drop = j_on + int(drop[0])
            i_peak = j_on + int(np.argmax(ks[:drop[0] + 1]))
            k_peak = float(k1[i_peak])
            F_c0 = float(Fg[i_peak])
            lam0 = max(F_c0 / k_peak, 2 * step)
            lam_fixed = opts.debye_length is not None
            if lam_fixed:
                lam0 = float(opts.debye_length)
            x_guess = float(xg[i_drop])
            lo = max(0, int(np.searchsorted(-xg, -(x_guess + 8 * lam0))))
            lo = min(lo, j_on)
            # end of the plateau: before the capsule force has grown by half the plateau force
            i_pl = min(end_ii - 1, i_drop + w1)
            F_pl = float(np.median(Fg[i_drop:i_pl + 1]))
            Fs1 = np.convolve(Fg, np.ones(5) / 5, mode="same")
            rise = np.nonzero(Fs1[i_drop:end_ii] > 1.5 * F_pl)[0]
            hi = i_drop + (int(rise[0]) if rise.size else end_ii - i_drop)
            hi = max(min(hi, i_drop + int(round(150e-9 / step))), i_drop + 2 * w_pts)
            hi = min(hi, end_ii)
            x_c0, lam0 = _scan_contact(xg, Fg, sg, lo, hi, lam0, x_guess, w1 * step,
                                       opts.post_contact_linear, lam_fixed)
            p, cov, r = _piecewise(xg, Fg, sg, x_c0, lam0, lo, hi, opts.post_contact_linear,
                                   lam_fixed)
            A, lam, xc = p[:3]
            sA, slam, sxc = (math.sqrt(max(cov[i, i], 0.0)) for i in range(3))
            fit1 = {"A": A, "lambda": lam, "x_c": xc, "A_stderr": sA, "lambda_stderr": slam,
                    "x_c_stderr": sxc, "b": p[3], "c": p[4], "window": (xg[lo], xg[hi - 1])}
            ok_amp = A >= opts.resolvable * noise_rms
            ok_lam = lam > 2 * step
            if ok_amp and ok_lam:
                stage1 = (A, lam, xc, cov)
            else:
                why = (f"repulsion at contact {A:.3g} N below {opts.resolvable:g} x noise"
                       if not ok_amp else
                       f"decay length {lam * 1e9:.3g} nm not longer than twice the sampling "
                       f"step {step * 1e9:.3g} nm")
                note = "Stage I candidate rejected: " + why
    return stage1, fit1, note


def segment(separation, force, noise_rms, *, options: SegmentOptions | None = None) -> Segmentation:
    """Find Stages I, II, III on an approach curve (see the module docstring)."""
    opts = options or SegmentOptions()
    x = np.asarray(separation, dtype=float)
    F = np.asarray(force, dtype=float)
    if x.shape != F.shape or x.ndim != 1:
        raise InputError("separation and force must be 1-D arrays of the same length")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(F))):
        raise InputError("separation or force contains NaN or infinite values")
    if not (noise_rms is not None and math.isfinite(noise_rms) and noise_rms > 0):
        raise InputError(f"baseline noise must be a positive number, got {noise_rms!r}")
    xg, Fg, sg, step = _uniform(x, F, float(noise_rms))
    n = len(xg)
    notes = []
    w_pts = max(5, int(round(opts.slope_window / step)) | 1)
    if w_pts >= n:
        raise InputError("curve too short for the slope window")
    k = _slope(Fg, step, w_pts)

    # Stage III
    p3, x3, e3, k3, note3 = _stage3(xg, Fg, k, step, opts, float(noise_rms))
    if not p3 and note3.startswith(_TOO_SHORT):
        short = _stage3_short(x, F, float(noise_rms), opts)
        if short[0]:
            p3, x3, e3, k3, note3 = short
        else:
            note3 = f"{note3}; on the raw points: {short[4]}"
    notes.append(note3)
    i3 = int(np.searchsorted(-xg, -x3)) if p3 else n

    # onset of force above noise (must exist: otherwise no contact)
    j_on = _onset(xg, Fg, sg, opts, stop=n - max(3, w_pts // 2))
    if j_on is None or Fg[-1] < opts.onset_sigma * noise_rms:
        raise NoContactError("no contact: the force never rises above the baseline noise "
                             f"({opts.onset_sigma:g} x {noise_rms:.3g} N)")
    x_on = float(xg[j_on])

    # Stage I: a repulsion that rises, then plateaus, before Stage II stiffens
    stage1 = None
    fit1 = {}
    end_ii = i3 if p3 else n
    stage1, fit1 = None, {}
    for window in (opts.stage1_window, 2 * opts.stage1_window):
        stage1, fit1, note = _find_stage1(xg, Fg, sg, step, j_on, end_ii, w_pts, opts,
                                          float(noise_rms), window)
        if stage1 is not None:
            break
    if stage1 is None and note:
        notes.append(note)

    stages = []
    if stage1 is not None:
        A, lam, xc, cov = stage1
        ratio = A / (opts.threshold * noise_rms)
        x1 = xc + lam * math.log(ratio)
        # gradient of x1 wrt (A, lam, xc)
        g = np.array([lam / A, math.log(ratio), 1.0])
        e1 = math.sqrt(max(float(g @ cov[:3, :3] @ g), 0.0))
        e_c = math.hypot(math.sqrt(max(cov[2, 2], 0.0)), 0.0)
        contact = Boundary(xc, max(e_c, 0.5 * step), "piecewise exponential/plateau fit")
        stages.append(StageSpan("I", True, Boundary(x1, max(e1, 0.5 * step), "fitted exponential = "
                                                    f"{opts.threshold:g} x noise"), contact))
        resolved = True
    else:
        contact = Boundary(x_on, max(w_pts * step / 2, step),
                           "onset of force above noise (upper bound on the contact separation)")
        stages.append(StageSpan("I", False, reason="no long-range repulsion resolved above the "
                                f"noise before contact ({opts.resolvable:g} x {noise_rms:.3g} N)"))
        notes.append("contact taken as the onset of measurable force: a soft capsule may be "
                     "touched earlier without a resolvable force")
        resolved = False
    x_end = Boundary(float(xg[-1]), step / 2, "deepest point")
    if p3:
        b3 = Boundary(x3, e3, "half of the Stage III slope (capsule and envelope equally stiff)")
        if x3 >= contact.value:
            notes.append("Stage III starts before the detected contact: Stage II not resolved")
            stages.append(StageSpan("II", False, reason="no capsule compression resolved "
                                    "between contact and the envelope response"))
        else:
            stages.append(StageSpan("II", True, contact, b3))
        stages.append(StageSpan("III", True, b3, x_end))
    else:
        stages.append(StageSpan("II", True, contact, x_end))
        stages.append(StageSpan("III", False, reason=note3))
    return Segmentation(stages=tuple(stages), contact=contact, contact_resolved=resolved,
                        stage1_fit=fit1, stage3_slope=k3[0] if p3 else None,
                        stage3_slope_stderr=k3[1] if p3 else None, step=step,
                        notes=tuple(notes))
