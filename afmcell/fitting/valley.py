"""The Stage II/III fit's errors along curved valleys of chi-square.

:func:`valley_interval` walks one coordinate's profile along a curved valley (every other
coordinate re-fitted with a loose tolerance, warm-started along the valley), far cheaper
than :func:`afmcell.fitting.profile.profile_interval`. The fit's error helpers build on it:
:func:`e_e_error` (``E_e`` along the ``p``-``E_e`` valley, and the surrogate's model error on
it), :func:`t_c_error` (``t_c`` along the contact valley where the contact is not measured),
and :func:`p_model_error` (the Stage III model error carried to ``p``). Split from
:mod:`afmcell.fitting.profile` in session 15.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .identify import LN10, covariance_from_jacobian, extra_derivative
from .profile import crossing

#: |r(p, E_e)| above which the Stage II/III fit reports ``E_e``'s error from
#: :func:`valley_interval` instead of the Jacobian's linear marginal (docs/inversion.md)
VALLEY_CORR = 0.99
#: |r(t_c, E_e)| above which, with ``E_e`` free, the Stage II/III fit reports ``t_c``'s error
#: from its profile along the valley (:func:`t_c_e_e_error`): with 0.8, 15 % of the 900 study
#: fits, box 1's ``t_c`` covers 71 / 71 / 82 % (77 / 79 / 89 % with the Jacobian's error), and
#: the high-``N`` box's 70 / 72 / 72 % (75 / 74 / 73 %) (docs/inversion.md, session 15)
T_C_E_E_CORR = 0.8
#: the drop in chi-square (in units of the error scale) below the fit's optimum, seen by the
#: E_e valley walk, above which the Stage II/III fit is restarted from the walk's lowest point:
#: 0.25, a minimum half a standard error away along the valley (0.1 in sessions 8-11; with the
#: Stage III correction, session 12, 3 of the 20 CaCl2 sample curves were restarted for drops of
#: 0.11-0.18, moving chi-square by 0.11-0.30 at 0.3-0.4 s each, the worst fit 0.82 -> 1.02 s)
VALLEY_RESTART_DROP = 0.25
#: the FE surrogate's own relative error on a fitted E_e, added to its error in quadrature
#: by the Stage II/III fit when its forward model has an error (``model_rel_error`` > 0): on
#: 330 FE-made curves E_e's errors had a floor of ~8 % at any stated error, and 5 % brought
#: both boxes' 68 % coverage into 60-76 % (docs/inversion_history.md, session 7). With the cell
#: model's Stage III correction (cell_model.STAGE3_DELAY, session 12) E_e's median error is
#: 5.2 / 6.2 % and its valley interval alone covers 75 / 72 %; the same calibration gives 2.5 %
#: (75 / 75 %; docs/inversion.md, session 12)
E_E_MODEL_REL_ERROR = 0.025
#: the forward model's own error in ``p``: fitted with ``E_e`` fixed at the truth, the rms
#: relative error of the reported ``p`` over the 76 stored full FE runs (tests/data
#: fe_box_runs*.npz, 10 pN, 2 noise seeds) was 10.8 % (mean +9.5 %, session 9); with the cell
#: model's Stage III correction (cell_model.STAGE3_DELAY, session 12) 2.8-3.3 % over the 29-30
#: reported (mean -1.0 %). ``p`` carries the larger of this and the ``E_e`` error carried to it
#: (:func:`p_model_error`); on the 330 pipeline curves with ``E_e`` fixed that covered 84 / 88 %
#: of the two boxes (session 12); with the statistical part the noise's alone (the sandwich,
#: ``identify.noise_only_variance_factors``, session 15) 75 / 74 % (docs/inversion.md)
P_MODEL_REL_ERROR = 0.04


@dataclass(frozen=True)
class ValleyInterval:
    """A profile interval of one coordinate along a curved valley (:func:`valley_interval`),
    in the fit's own coordinates ``q``."""

    best: float
    lower: float
    upper: float
    lower_open: bool
    upper_open: bool
    threshold: float
    grid: tuple = ()
    dchi2: tuple = ()                 # relative to the lowest chi-square seen
    n_evals: int = 0
    improved: bool = False            # a lower chi-square than the fit's was found
    chi2_drop: float = 0.0            # by how much it is below the fit's
    q_min: tuple = ()                 # where it was seen: every coordinate (others re-fitted)

    @property
    def closed(self) -> bool:
        return not (self.lower_open or self.upper_open)

    @property
    def half_width(self) -> float | None:
        return 0.5 * (self.upper - self.lower) if self.closed else None


def valley_interval(resid, q_best, J, target: int, *, threshold: float = 1.0,
                    lower=0.0, upper=1.0, step: float | None = None, growth: float = 1.6,
                    max_steps: int = 7, max_bisect: int = 5, ftol: float = 1e-4,
                    first: float = 0.3, diff_step: float = 1e-5,
                    chi2_min: float | None = None) -> ValleyInterval:
    """Profile of coordinate ``target`` of a least-squares fit along a curved valley, cheaply.

    ``resid(q) -> weighted residuals`` (a vector of the fit's coordinates ``q``), ``q_best``
    the optimum, ``J`` the residuals' Jacobian there (the first step: ``first`` of
    ``target``'s Jacobian error, unless ``step`` is given). At each profiled value every
    other coordinate is re-fitted (``scipy.optimize.least_squares``, trust-region, with the
    relative tolerance ``ftol`` on chi-square: 1e-4, ~0.02 at chi-square 200, gives the
    intervals of 1e-5 and 1e-6 on an FE curve where 1e-3 stopped a re-fit 1.3 above its
    minimum and halved that side), warm-started from the previous point
    extrapolated along the valley (secant: the valley's curvature is followed, not its
    tangent at the optimum; the first step of a side, with one point only, goes along that
    tangent, the others' least-squares response to ``target`` in ``J``). Walked outwards in steps growing by ``growth`` until
    ``Delta chi^2 >= threshold`` (at most ``max_steps`` a side); a step that lands above
    4 ``threshold`` is bisected (at most ``max_bisect`` re-fits) until it does not, as a
    profile that bends (a partner at its bound: a wall) would be misread; the crossings are
    interpolated linearly in ``sqrt(Delta chi^2)`` (exact for a quadratic profile) with
    ``Delta`` from the lowest chi-square seen (the fit's, or lower where the walk found a
    better point: ``improved``). A side that reaches the bound (or ``max_steps``) below the
    threshold is open. ``lower``/``upper``: bounds of every coordinate.

    Cheaper than :func:`profile_interval` (lmfit re-fits with its default tolerances) by the
    tolerance, the warm start along the valley and the interpolated crossing (no root
    search): 5-10 re-fits of 15-40 residual evaluations each.
    """
    from scipy.optimize import least_squares
    q0 = np.asarray(q_best, dtype=float)
    k = q0.size
    lo = np.broadcast_to(np.asarray(lower, dtype=float), (k,)).copy()
    hi = np.broadcast_to(np.asarray(upper, dtype=float), (k,)).copy()
    others = [i for i in range(k) if i != target]
    n_ev = 0

    def resid_at(v, u):
        nonlocal n_ev
        n_ev += 1
        z = q0.copy()
        z[others] = u
        z[target] = v
        return np.asarray(resid(z), dtype=float)
    r_fit = resid_at(q0[target], q0[others])
    c_fit = float(r_fit @ r_fit)
    c0 = min(float(chi2_min), c_fit) if chi2_min is not None else c_fit
    if step is None:
        step = first * math.sqrt(max(covariance_from_jacobian(J)[target, target], 0.0))
    span_t = hi[target] - lo[target]
    step = float(np.clip(step, 1e-6 * span_t, 0.25 * span_t))
    # least_squares needs a start strictly inside its bounds
    eps = 1e-9 * (hi[others] - lo[others])

    def refit(v, u):
        u = np.clip(u, lo[others] + eps, hi[others] - eps)
        if not others:
            r = resid_at(v, u)
            return u, float(r @ r)
        sol = least_squares(lambda uu: resid_at(v, uu), u, bounds=(lo[others], hi[others]),
                            method="trf", ftol=ftol, xtol=1e-8, diff_step=diff_step)
        return sol.x, float(2.0 * sol.cost)

    # the valley's tangent at the optimum: the others' least-squares response to the target
    tangent = np.zeros(len(others))
    Jm = np.asarray(J, dtype=float)
    if others and Jm.ndim == 2 and Jm.shape[1] == k:
        sol = np.linalg.lstsq(Jm[:, others], -Jm[:, target], rcond=None)[0]
        tangent = np.where(np.isfinite(sol), sol, 0.0)
    pts = [(float(q0[target]), c_fit, q0[others].copy())]
    for sign in (-1.0, 1.0):
        bound = lo[target] if sign < 0 else hi[target]
        prev_v, prev_u, prev2 = float(q0[target]), q0[others].copy(), None
        h = step
        for _ in range(max_steps):
            v = prev_v + sign * h
            at_bound = (sign < 0 and v <= bound) or (sign > 0 and v >= bound)
            v = float(bound) if at_bound else float(v)
            start = prev_u.copy()
            if prev2 is not None:             # secant prediction along the valley
                start += (prev_u - prev2[1]) * (v - prev_v) / (prev_v - prev2[0])
            else:                             # the first step: along the tangent
                start += tangent * (v - prev_v)
            u, cv = refit(v, start)
            pts.append((v, cv, u))
            if cv - c0 >= threshold:
                # far above: the profile bends (e.g. a partner reached its bound and a wall
                # begins): bisect towards the crossing, interpolation would misplace it
                a_v, a_u = prev_v, prev_u
                for _ in range(max_bisect):
                    if cv - c0 <= 4.0 * threshold:
                        break
                    m = 0.5 * (a_v + v)
                    um, cm = refit(m, a_u + (u - a_u) * 0.5)
                    pts.append((m, cm, um))
                    if cm - c0 >= threshold:
                        v, u, cv = m, um, cm
                    else:
                        a_v, a_u = m, um
                break
            if at_bound:
                break
            prev2, prev_v, prev_u = (prev_v, prev_u), v, u
            h *= growth
    pts.sort(key=lambda t: t[0])
    grid = np.array([t[0] for t in pts])
    chis = np.array([t[1] for t in pts])
    i_min = int(np.argmin(chis))
    c_ref = float(chis[i_min])
    dch = np.maximum(chis - c_ref, 0.0)

    # the crossings, from the lowest point outwards
    lower_v, upper_v = crossing(grid, dch, -1, threshold), crossing(grid, dch, 1, threshold)
    lo_open, up_open = lower_v is None, upper_v is None
    lower_v = float(grid[0]) if lo_open else lower_v
    upper_v = float(grid[-1]) if up_open else upper_v
    improved = c_ref < c_fit - 1e-6 * max(1.0, abs(c_fit)) - 1e-3 * threshold
    z_min = q0.copy()
    z_min[target], z_min[others] = pts[i_min][0], pts[i_min][2]
    return ValleyInterval(float(q0[target]), lower_v, upper_v, lo_open, up_open,
                          float(threshold), tuple(map(float, grid)), tuple(map(float, dch)),
                          n_ev, bool(improved), float(c_fit - c_ref), tuple(map(float, z_min)))


def valley_error(resid, q, J, i, best, x_of_q, *, threshold, chi2, jacobian_stderr, unit,
                 report_min=False):
    """:func:`valley_interval` on coordinate ``i`` of the fit's ``q`` as an error:
    ``(interval, profile entry, half)``. ``half`` [``unit``] is the interval's half-width about
    ``best`` (the value, ``x_of_q`` the coordinate's physical value), or, below a better point
    found by the walk, the larger distance from ``best`` to an end, so that it contains the
    interval; None where a side is open. ``report_min``: the entry also gives that point
    (``at_min``) and its drop in chi-square."""
    cpu0 = time.process_time()
    vi = valley_interval(resid, q, J, i, threshold=threshold, chi2_min=chi2)
    lo, hi = x_of_q(vi.lower), x_of_q(vi.upper)
    entry = {"method": "valley", "lower": lo, "upper": hi, "lower_open": vi.lower_open,
             "upper_open": vi.upper_open, "n_evals": vi.n_evals,
             "jacobian_stderr": jacobian_stderr, "improved": vi.improved}
    if report_min:
        entry.update(at_min=x_of_q(vi.q_min[i]), chi2_drop=vi.chi2_drop)
    entry.update(cpu_s=time.process_time() - cpu0, unit=unit)
    half = None
    if vi.closed:
        half = max(hi - best, best - lo) if vi.improved else 0.5 * (hi - lo)
    return vi, entry, half


def e_e_error(resid, q, J, i_e, i_p, corr, se_log, best, x_of_q, *, threshold, chi2,
              profiled=False, surrogate=False):
    """``E_e``'s error in the Stage II/III fit (docs/inversion_history.md, session 7), in the fit's
    log10 coordinate: ``(profile entry or None, se_log, warnings, lower point)``, the last
    the walk's lowest point (every coordinate, in ``q``) where it found one below the fit's,
    else None.

    Where ``|r(p, E_e)| > VALLEY_CORR`` and ``E_e`` is not profiled anyway, its interval is
    :func:`valley_interval`'s (``resid``, ``q``, ``J`` in the fit's ``q`` coordinates, ``i_e``
    / ``i_p`` their indices, ``x_of_q`` the physical ``E_e`` of a ``q``), and ``se_log`` the
    interval's half-width in Pa as a relative error (below a better point found by the walk:
    the larger distance from the value to an end, so that it contains the interval); the
    Jacobian's error is kept in the entry. With a forward model that has an error
    (``surrogate``), :data:`E_E_MODEL_REL_ERROR` is added in quadrature."""
    entry, warnings, lower_q = None, [], None
    if i_p is not None and not profiled and abs(corr[i_p, i_e]) > VALLEY_CORR:
        vi, entry, half = valley_error(resid, q, J, i_e, best, x_of_q, threshold=threshold,
                                       chi2=chi2, jacobian_stderr=best * LN10 * se_log,
                                       unit="Pa", report_min=True)
        if half is not None:
            se_log = half / (best * LN10)
        if vi.improved:
            warnings.append("the profile of E_e found a better optimum than the fit")
            lower_q = vi.q_min
    if surrogate and E_E_MODEL_REL_ERROR:
        se_log = math.hypot(se_log, E_E_MODEL_REL_ERROR / LN10)
    return entry, float(se_log), warnings, lower_q


def t_c_error(resid, q, J, i_t, i_x, corr, se, x_of_q, *, threshold, chi2, snr, snr_min):
    """``t_c``'s error (m) where the contact is not measured: ``(profile entry or None, se,
    warnings)``.

    A contact taken as a uniform range leaves ``t_c`` on a valley with the contact shift
    (``|r(t_c, dx)| > VALLEY_CORR``): the capsule's Stage II shape sets where along it the fit
    sits, and where that shape stands only a few noise rms high, the profile is skewed. On 45
    high-``N`` CaCl2 curves fitted with ``E_e`` known the Jacobian's error covered 71 % with a
    pull standard deviation of 1.39 (58 % and 1.42 on a second noise draw); one curve's profile
    was [224, 257] nm about 250 nm where the Jacobian said +-9 nm and the truth was 279 nm
    (docs/inversion_history.md, session 14). So there, and where Stage II stands above the noise
    (``snr >= snr_min``: else ``t_c`` is not determined anyway), the error is the half-width of
    :func:`valley_interval` on ``t_c`` (index ``i_t``, ``i_x`` the shift's; ``x_of_q`` its
    value in m), never below the Jacobian's ``se``; below a better point found by the walk, the
    larger distance from the value to an end."""
    if not (abs(corr[i_t, i_x]) > VALLEY_CORR and snr is not None and snr >= snr_min):
        return None, float(se), []
    entry, half, warnings = _t_c_walk(resid, q, J, i_t, se, x_of_q, threshold, chi2)
    if half is not None:
        se = max(float(se), float(half))
    return entry, float(se), warnings


def _t_c_walk(resid, q, J, i_t, se, x_of_q, threshold, chi2):
    """:func:`valley_error` on ``t_c`` (m): ``(entry, half, warnings)``, for
    :func:`t_c_error` and :func:`t_c_e_e_error`, which combine ``half`` with ``se`` each
    their own way."""
    vi, entry, half = valley_error(resid, q, J, i_t, x_of_q(q[i_t]), x_of_q,
                                   threshold=threshold, chi2=chi2, jacobian_stderr=float(se),
                                   unit="m")
    warnings = ["the profile of t_c found a better optimum than the fit"] if vi.improved else []
    return entry, half, warnings


def t_c_e_e_error(resid, q, J, i_t, i_e, corr, se, se_naive, x_of_q, *, threshold, chi2):
    """``t_c``'s error (m) where ``E_e`` is free and ``|r(t_c, E_e)| > T_C_E_E_CORR``:
    ``(profile entry or None, se, warnings)``.

    There ``t_c`` shares the curved ``p``-``E_e`` valley, and the Jacobian's linear marginal
    overstates its error: on the 330 FE-made curves and 240 held-out ones box 1's ``t_c``
    covered 77 / 79 / 89 % (pull standard deviation 0.92 / 0.81 / 0.76), and where ``|r|`` was
    above 0.93 its profile was 2-4 times narrower than the Jacobian said (docs/inversion.md,
    session 15). The profile's half-width (:func:`valley_interval` on index ``i_t``; ``i_e``
    is ``E_e``'s) replaces the Jacobian's part ``se_naive`` of the error ``se`` (both in m);
    what the marginalised nuisances add to it (``se^2 - se_naive^2``) is kept. An open side
    keeps ``se``; below a better point found by the walk, the larger distance from the value
    to an end."""
    if not abs(corr[i_t, i_e]) > T_C_E_E_CORR:
        return None, float(se), []
    entry, half, warnings = _t_c_walk(resid, q, J, i_t, se, x_of_q, threshold, chi2)
    if half is not None:
        se = math.sqrt(half ** 2 + max(float(se) ** 2 - float(se_naive) ** 2, 0.0))
    return entry, float(se), warnings


def p_model_error(resid, q: Mapping, best: Mapping, se_log: float, *, h: float = 1e-3):
    """``p``'s error (log10 coordinate) with the forward model's Stage III error carried to it:
    ``(se_log, entry)``. ``se_log`` is its statistical part (with ``E_e`` fixed the noise's
    alone: the fit's weights already hold a model error, which this adds once).

    That error is stated as :data:`E_E_MODEL_REL_ERROR` of ``E_e`` (the 330-curve calibration,
    :func:`e_e_error`). The change of ``ln p`` that reproduces a change of ``ln E_e`` in the fit's
    weighted residuals best (least squares) is ``ratio`` times it, ``ratio = (g_E . g_p) /
    (g_p . g_p)`` with ``g`` the residuals' central differences in ``ln E_e`` and ``ln p``
    (``resid(q, extra)`` evaluates them with ``extra`` physical values; ``E_e`` may be fixed).
    So ``p`` carries ``|ratio| E_E_MODEL_REL_ERROR`` in quadrature, or
    :data:`P_MODEL_REL_ERROR` (``p``'s model error measured directly) where that is larger: at a
    small turgor strain, where Stage III hardly depends on ``p``, a few % of model error in
    the slope is tens of % of ``p`` (docs/inversion_history.md, session 9). Also with ``E_e``
    fixed: carried with :data:`P_MODEL_REL_ERROR` alone, 2-3 of 60 fits of the stored runs
    had ``p`` 27-34 % off at z > 3, stiff envelopes at a small strain (session 12)."""
    g_e, g_p = (extra_derivative(resid, q, n, best[n], h, log=True) for n in ("E_e", "p"))
    gg = float(g_p @ g_p)
    if not gg > 0 or not np.all(np.isfinite(g_e)) or not np.all(np.isfinite(g_p)):
        return float(se_log), None
    ratio = float(g_e @ g_p) / gg
    extra = max(abs(ratio) * E_E_MODEL_REL_ERROR, P_MODEL_REL_ERROR) / LN10
    return float(math.hypot(se_log, extra)), {
        "ratio_dlnp_dlnE_e": ratio, "model_stderr_log10": extra,
        "p_model_rel_error": P_MODEL_REL_ERROR,
        "note": "the Stage III model error in p: the larger of E_e_model_rel_error carried to "
                "p and p_model_rel_error"}
