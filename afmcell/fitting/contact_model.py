"""Model-based contact (I -> II) for curves whose contact the force alone does not resolve.

A soft capsule is touched well before it pushes back measurably (docs/segmentation.md): in
100 mM CaCl2, with ``E_c`` about 390 Pa under a 20 nm tip, the force stays below the noise for
the first ~100 nm of compression. The *shape* of the rise up to the envelope is, however,
fixed by the capsule physics once the capsule material is known. This module fits that shape:

    F(x) = offset + model(t_c, k_e).force(x_c - x)

on the Stage II data and the start of Stage III, with the contact separation ``x_c``, the
capsule thickness ``t_c``, the envelope stiffness ``k_e`` and a force offset free, weighted by
the baseline noise. ``model`` is any Stage II/III contact model with the interface of
:class:`afmcell.physics.forward.ContactModel` (``force(indentation)``), produced by a
*family* (:class:`CapsuleFamily` here: the forward model's Winkler gel capsule with ``E_c`` and
``lambda0`` from :mod:`afmcell.physics.gel` for the bath; an FE surrogate later: any object
with ``make(t_c=, k_e=)``, ``describe()`` and ``name``).

**Assumption, stated wherever the result is used**: the contact is carried by the capsule
model. Its material (``E_c``, ``lambda0`` from the bath ``c0`` and Table 1's ``N``) is *fixed*;
a wrong ``E_c`` moves the contact. :func:`fit_model_contact` therefore also reports how far the
contact moves when ``E_c`` is scaled by 0.8 and 1.25 (``sensitivity``), beside the statistical
uncertainty, which is the profile-likelihood half-width of ``x_c`` (``Delta chi^2 = 1``,
scaled by ``sqrt(chi^2_red)`` when that exceeds 1). The contact counts as resolved only when
that profile closes on both sides and its half-width is below ``max_stderr``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import AfmcellError, ParameterError
from ..physics.forward import SeriesCapsuleEnvelope
from .profile import crossing

EPS_REF = 0.4   # strain at which the gel model's E_c = |sigma_c|/eps_c is taken (as synth does)


@dataclass(frozen=True)
class CapsuleFamily:
    """Winkler gel capsule + envelope spring with the material fixed; ``t_c``, ``k_e`` free."""

    E_c: float                 # Pa
    lambda0: float             # free-swelling stretch
    R_t: float                 # m
    half_angle: float          # rad
    source: str = ""
    n_grid: int = 1000         # force table size (1000: < 0.03 pN from the 4000 of synth)
    name: str = "capsule-winkler"
    free: tuple = ("t_c", "k_e")

    def make(self, *, t_c: float, k_e: float) -> SeriesCapsuleEnvelope:
        return SeriesCapsuleEnvelope(t_c=t_c, E_c=self.E_c, lambda0=self.lambda0, k_e=k_e,
                                     R_t=self.R_t, half_angle=self.half_angle,
                                     E_c_source=self.source, n_grid=self.n_grid)

    def scaled(self, factor: float) -> "CapsuleFamily":
        """The same family with ``E_c`` scaled (the sensitivity check)."""
        return replace(self, E_c=self.E_c * factor)

    @property
    def eps_max(self) -> float:
        return 1.0 - 1.0 / self.lambda0

    def describe(self) -> dict:
        return {"family": self.name, "E_c": self.E_c, "lambda0": self.lambda0,
                "R_t": self.R_t, "half_angle": self.half_angle, "source": self.source,
                "equation": "Winkler bed, sigma = E_c eps/(1-eps/eps_max)^3, envelope spring "
                            "in series (afmcell.physics.forward, analytic stand-in for the FE "
                            "model)", "free": list(self.free)}


def capsule_family(c0: float, *, R_t: float, half_angle: float, gel=None,
                   medium: str = "") -> CapsuleFamily:
    """The capsule family for a bath of ion concentration ``c0`` [m^-3] (theory.md §2).

    ``lambda0`` from free swelling (Eq. 24), ``E_c = |sigma_c|/eps_c`` at ``eps_c = 0.4`` from
    the uniaxial compression (Eqs. 21-27), both with the gel parameters ``gel`` (Table 1: ``N``,
    ``chi``, ``z0``, ``C0``)."""
    from ..physics import gel as g
    gp = gel or g.GelParams()
    try:
        l0 = float(np.ravel(g.free_swelling(c0, gp).lambda0)[0])
        E_c = float(np.ravel(g.compress(EPS_REF, c0, gp).E_c)[0])
    except AfmcellError as err:
        raise ParameterError(f"capsule model for c0 = {c0:.4g} m^-3: {err}") from None
    src = (f"gel model (theory.md §2.2-2.3) for {medium or 'the bath'}: c0 = {c0:.4g} m^-3 "
           f"(v_w c0 = {c0 * gp.v_w:.3g}), N = {gp.N:.3g} m^-3; E_c = |sigma_c|/eps_c at "
           f"eps_c = {EPS_REF:g}")
    return CapsuleFamily(E_c=E_c, lambda0=l0, R_t=R_t, half_angle=half_angle, source=src)


@dataclass(frozen=True)
class ModelContact:
    """Result of :func:`fit_model_contact` (separations in the input's coordinate, metres)."""

    status: str                          # "fitted" | "not_determinable" | "failed"
    reason: str | None = None
    x_c: float | None = None             # contact separation
    x_c_stderr: float | None = None      # profile-likelihood half-width (the reported one)
    x_c_interval: tuple | None = None    # (lo, hi) at Delta chi^2 = 1 (None side: open)
    x_c_stderr_cov: float | None = None  # from the covariance, for comparison
    t_c: float | None = None
    t_c_stderr: float | None = None
    k_e: float | None = None
    k_e_stderr: float | None = None
    offset: float | None = None
    redchi: float | None = None
    n_points: int = 0
    window: tuple | None = None
    profile: tuple = ()                  # ((x_c, Delta chi^2), ...)
    sensitivity: dict = field(default_factory=dict)   # E_c factor -> contact shift [m]
    family: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)      # errors-in-variables factor 1/k
    runs_z: float | None = None          # runs test of the residual signs (misfit < -4)
    precise: bool = True                 # stderr below max_stderr (2-sigma inside +-10 nm)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("status", "reason", "x_c", "x_c_stderr",
                                          "x_c_interval", "x_c_stderr_cov", "t_c",
                                          "t_c_stderr", "k_e", "k_e_stderr", "offset",
                                          "redchi", "runs_z", "n_points", "window",
                                          "precise")}
        d["sensitivity_E_c"] = {f"{k:g}": v for k, v in self.sensitivity.items()}
        d["family"] = dict(self.family)
        d["weights"] = dict(self.weights)
        d["profile"] = [list(p) for p in self.profile]
        return d


class _Problem:
    """Weighted residuals of the model on the fit window; parameters q = (x_c/s, ln t_c,
    ln k_e, offset/noise) with s = 10 nm. ``sig`` is the per-point noise (see
    :func:`_effective_noise`)."""

    S = 10e-9

    def __init__(self, family, x, F, noise, sig=None):
        self.family, self.x, self.F, self.noise = family, x, F, noise
        self.sig = np.full_like(x, noise) if sig is None else sig

    def force(self, x_c, t_c, k_e, offset=0.0, x=None):
        x = self.x if x is None else x
        return offset + self.family.make(t_c=t_c, k_e=k_e).force(x_c - x)

    def slope(self, x_c, t_c, k_e, h=0.5e-9):
        """The model's ``-dF/dx`` [N/m] at the window's points."""
        return (self.force(x_c, t_c, k_e, x=self.x - h)
                - self.force(x_c, t_c, k_e, x=self.x + h)) / (2 * h)

    def unpack(self, q):
        return q[0] * self.S, math.exp(q[1]), math.exp(q[2]), q[3] * self.noise

    def res(self, q):
        x_c, t_c, k_e, off = self.unpack(q)
        return (self.force(x_c, t_c, k_e, off) - self.F) / self.sig

    def chi2_at(self, x_c, t_c, k_e):
        """chi^2 with the offset solved linearly (weighted mean of the residual)."""
        r = self.F - self.force(x_c, t_c, k_e)
        w = 1.0 / self.sig ** 2
        off = float(np.sum(w * r) / np.sum(w))
        return float(np.sum(w * (r - off) ** 2)), off


def _effective_noise(prob, q, spring_constant):
    """Per-point noise of the force *and* the separation (errors in both variables).

    The separation is ``height + deflection`` and the deflection carries the force noise
    ``n``: ``x_meas = x + n/k``, so the residual is ``n (1 + s/k)`` with ``s = -dF/dx`` the
    local slope and ``k`` the cantilever spring constant. With ``k`` unknown, ``beta = 1/k``
    is estimated from the residuals of the current fit (moment ``mean(r^2) = mean((1 +
    beta s)^2)`` over the steep points). Returns ``(sig, beta, source)``."""
    x_c, t_c, k_e, off = prob.unpack(q)
    s = np.clip(prob.slope(x_c, t_c, k_e), 0.0, None)
    if spring_constant and spring_constant > 0:
        beta, src = 1.0 / spring_constant, "spring constant"
    else:
        r = (prob.force(x_c, t_c, k_e, off) - prob.F) / prob.noise
        steep = s > 0.5 * s.max()
        if steep.sum() < 10:
            beta, src = 0.0, "none (too few steep points to estimate)"
        else:
            from scipy.optimize import brentq
            target = float(np.mean(r[steep] ** 2))
            g = lambda b: float(np.mean((1 + b * s[steep]) ** 2)) - target  # noqa: E731
            beta = brentq(g, 0.0, 1e4) if g(0.0) < 0 < g(1e4) else 0.0
            src = "estimated from the residuals"
    return prob.noise * (1.0 + beta * s), beta, src


def _start(prob: _Problem, x3, F3, k_e0, t_grid):
    """Scan ``t_c``; for each, ``x_c`` puts the model force ``F3`` at ``x3`` (the measured
    force at the Stage III onset). Returns the best ``(x_c, t_c, offset)``."""
    best = (math.inf, None, None, None)
    for t_c in t_grid:
        try:
            m = prob.family.make(t_c=t_c, k_e=k_e0)
        except ParameterError:          # outside the family's (table's) range
            continue
        dd = np.linspace(0.0, 3.0 * t_c + 5.0 * F3 / k_e0, 3000)
        ff = m.force(dd)
        if ff[-1] <= F3:
            continue
        d_ref = float(np.interp(F3, ff, dd))
        x_c = x3 + d_ref
        c2, off = prob.chi2_at(x_c, t_c, k_e0)
        if c2 < best[0]:
            best = (c2, x_c, t_c, off)
    if best[1] is None:
        raise ParameterError("model contact: no capsule thickness reproduces the force at "
                             "the Stage III onset")
    return best[1:]


def _lsq(prob, q0, fixed_xc=None):
    from scipy.optimize import least_squares
    if fixed_xc is None:
        r = least_squares(prob.res, q0, x_scale="jac", method="lm", max_nfev=400)
        return r
    q0 = np.asarray(q0, float)

    def res(p):
        return prob.res(np.concatenate([[fixed_xc / prob.S], p]))
    return least_squares(res, q0[1:], x_scale="jac", method="lm", max_nfev=200)


def _profile(prob, q_best, chi_min, step, max_steps=40, target=4.0, reach=None, level=1.0):
    """Profile chi^2 in x_c on both sides of the optimum until Delta chi^2 > target.

    Without ``reach``: ``max_steps`` steps of ``step``, each refit started from the last.
    With ``reach`` [m] the walk adapts its step: each one aims at half the ``level`` width the
    profile shows so far (``sqrt(Delta chi^2)`` grows linearly near the optimum, so the width
    is ``w = dist sqrt(level / Delta chi^2)``), at least ``step``, at most twice the last,
    up to ``reach`` from the optimum; each refit starts from the last two refits' values
    extrapolated to the new ``x_c`` (a predictor, so a longer step stays in the valley the
    profile follows), and a refit that fails after a longer step is retried from the last
    point with half the step. A refit that fails at ``step`` ends that side open."""
    x0 = q_best[0] * prob.S
    pts = [(x0, 0.0)]
    for sign in (-1.0, 1.0):
        path = [(0.0, np.asarray(q_best[1:], float))]     # (dist, refit values) so far
        dist, h = 0.0, step
        for _ in range(max_steps):
            if reach is not None and dist >= reach * (1 - 1e-9):
                break
            last = dist
            dist = dist + h if reach is None else min(dist + h, reach)
            xc = x0 + sign * dist
            q0 = path[-1][1]
            if reach is not None and len(path) > 1:
                (d1, q1), (d2, q2) = path[-2], path[-1]
                q0 = q2 + (q2 - q1) * (dist - d2) / (d2 - d1)
            try:
                r = _lsq(prob, np.concatenate([[xc / prob.S], q0]), fixed_xc=xc)
                ok = bool(np.all(np.isfinite(r.fun)))
            except (AfmcellError, ValueError, ArithmeticError):
                ok = False
            if not ok and reach is not None and h > step:
                dist, h = last, max(step, 0.5 * h)      # too long a step: retry shorter
                continue
            if not ok:
                break       # the refit leaves the family's range: this side ends open
            dchi = max(float(np.sum(r.fun ** 2)) - chi_min, 0.0)
            pts.append((xc, dchi))
            path.append((dist, np.asarray(r.x, float)))
            if dchi > target:
                break
            if reach is not None:
                w = dist * math.sqrt(level / dchi) if dchi > 0 else math.inf
                h = min(max(step, 0.5 * w), 2.0 * h)
    pts.sort()
    return pts


def _crossing(pts, side, level):
    """Where the profile ``pts`` ((x_c, Delta chi^2), sorted) crosses ``level`` on one side of
    its minimum (None: never): :func:`afmcell.fitting.profile.crossing`."""
    return crossing([p[0] for p in pts], [p[1] for p in pts], side, level)


def _fit_window(family, xw, Fw, noise, x3, k3, spring_constant):
    """Start scan, fit, two reweighting passes. Returns ``(problem, least_squares result,
    weights info)``; raises afmcell/ValueError errors on failure."""
    prob = _Problem(family, xw, Fw, noise)
    near = np.abs(xw - x3) < 3e-9
    F3 = float(np.median(Fw[near])) if near.any() else float(np.interp(-x3, -xw, Fw))
    k_e0 = 1.1 * float(k3)
    x_c0, t_c0, off0 = _start(prob, x3, F3, k_e0, np.geomspace(20e-9, 3e-6, 41))
    q0 = np.array([x_c0 / prob.S, math.log(t_c0), math.log(k_e0), off0 / noise])
    r = _lsq(prob, q0)
    for _ in range(2):      # reweight: noise of force and separation (errors in variables)
        sig, beta, src = _effective_noise(prob, r.x, spring_constant)
        prob = _Problem(family, xw, Fw, noise, sig)
        r = _lsq(prob, r.x)
    return prob, r, {"beta": beta, "source": src}


def runs_z(residuals) -> float:
    """Wald-Wolfowitz runs test of the residual signs (in window order): ``z`` of the number of
    runs; strongly negative = long same-sign stretches, i.e. a systematic misfit."""
    r = np.asarray(residuals, float)
    sg = r[r != 0] > 0
    n1, n2 = int(sg.sum()), int((~sg).sum())
    n = n1 + n2
    if n1 == 0 or n2 == 0 or n < 3:
        return -math.inf
    runs = 1 + int(np.count_nonzero(sg[1:] != sg[:-1]))
    mu = 2.0 * n1 * n2 / n + 1.0
    var = (mu - 1.0) * (mu - 2.0) / (n - 1.0)
    return (runs - mu) / math.sqrt(var) if var > 0 else 0.0


def fit_model_contact(x, F, noise, *, family, x3: float, k3: float, x_on: float,
                      x_top: float | None = None, above: float = 300e-9,
                      max_stderr: float = 5e-9, profile_step: float = 2e-9,
                      sensitivity: bool = True, spring_constant: float | None = None,
                      max_redchi: float = 1.5, min_runs_z: float = -4.0) -> ModelContact:
    """Fit the contact of a Stage II/III model (module docstring) to the approach ``(x, F)``.

    ``x3`` is the Stage II -> III onset, ``k3`` the measured Stage III slope, ``x_on`` the
    force-threshold contact (onset of measurable force). The window runs from ``x_top`` (if
    given) or ``x_on + above`` (moved out once if the fitted contact lands within 50 nm of it)
    to the deepest point. ``spring_constant`` [N/m] sets the errors-in-variables weights
    (estimated from the residuals when ``None``). Never raises for a poor fit: the status says
    what happened."""
    x = np.asarray(x, float)
    F = np.asarray(F, float)
    noise = float(noise)
    if not (k3 and k3 > 0):
        return ModelContact("not_determinable", reason="no Stage III slope for a "
                            "model-based contact")
    top = x_top if x_top is not None else x_on + above
    for attempt in range(2):
        sel = x <= top
        xw, Fw = x[sel], F[sel]
        if xw.size < 20:
            return ModelContact("not_determinable", reason="too few points for a "
                                "model-based contact")
        try:
            prob, r, weights = _fit_window(family, xw, Fw, noise, x3, k3, spring_constant)
        except (AfmcellError, ValueError, ArithmeticError) as err:
            return ModelContact("failed", reason=f"model contact fit failed: {err}")
        x_c = prob.unpack(r.x)[0]
        if x_top is None and attempt == 0 and x_c > top - 50e-9 and x.max() > top:
            top = x_c + above
            continue
        break
    if not r.success:
        return ModelContact("failed", reason=f"model contact fit did not converge: "
                            f"{r.message}")
    n, m = xw.size, 4
    chi_min = float(np.sum(r.fun ** 2))
    redchi = chi_min / max(n - m, 1)
    rz = runs_z(r.fun)
    scale = math.sqrt(max(redchi, 1.0))
    x_c, t_c, k_e, off = prob.unpack(r.x)
    try:        # covariance (in q), then to physical parameters
        cov = np.linalg.inv(r.jac.T @ r.jac) * scale ** 2
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        s_xc_cov, s_t, s_k = sd[0] * prob.S, sd[1] * t_c, sd[2] * k_e
    except np.linalg.LinAlgError:
        s_xc_cov = s_t = s_k = None
    # profile likelihood in x_c (Delta chi^2 = scale^2 for one sigma)
    lvl = scale ** 2
    # the walk starts at a quarter of the covariance's error (at least profile_step, at most
    # 10 of them) and then adapts its step to the width the profile shows (_profile), over
    # the same reach (40 profile_steps a side); the crossing is interpolated in
    # sqrt(Delta chi^2), exact for a quadratic profile. (Fixed steps of the first size took
    # 20-57 refits on the CaCl2 curves, whose profile is ~3x wider than the covariance's.)
    step = profile_step
    if s_xc_cov is not None and math.isfinite(s_xc_cov):
        step = min(max(profile_step, 0.25 * float(s_xc_cov)), 10.0 * profile_step)
    reach = 40 * profile_step
    pts = _profile(prob, r.x, chi_min, step, max_steps=40, target=4.0 * lvl, reach=reach,
                   level=lvl)
    lo, hi = _crossing(pts, -1, lvl), _crossing(pts, 1, lvl)
    base = dict(x_c=x_c, x_c_interval=(lo, hi), x_c_stderr_cov=s_xc_cov, t_c=t_c,
                t_c_stderr=s_t, k_e=k_e, k_e_stderr=s_k, offset=off, redchi=redchi,
                n_points=int(n), window=(float(xw.max()), float(xw.min())),
                profile=tuple((float(a), float(b)) for a, b in pts),
                family=family.describe(), weights=weights, runs_z=rz)
    if lo is None or hi is None:
        open_side = "deeper" if lo is None else "farther"
        return ModelContact("not_determinable", reason=(
            f"flat likelihood profile of the contact: chi^2 does not rise by {lvl:.3g} on the "
            f"{open_side} side within {reach * 1e9:.3g} nm"), **base)
    err = 0.5 * (hi - lo)
    base["x_c_stderr"] = err
    sens = {}
    if sensitivity:
        for fac in (0.8, 1.25):
            try:
                p2 = _Problem(family.scaled(fac), xw, Fw, noise, prob.sig)
                sens[fac] = float(p2.unpack(_lsq(p2, r.x).x)[0] - x_c)
            except (AfmcellError, ValueError, ArithmeticError):
                sens[fac] = None
    base["sensitivity"] = sens
    # the runs test only where the residuals are of the order of the stated noise (a misfit
    # far below the noise, e.g. of noise-free data, is harmless)
    if redchi > max_redchi or (rz < min_runs_z and redchi >= 0.25):
        return ModelContact("not_determinable", reason=(
            f"the contact model does not describe the data (chi^2_red = {redchi:.3g}, limit "
            f"{max_redchi:g}; residual runs z = {rz:.3g}, limit {min_runs_z:g})"), **base)
    note = None
    if not err < max_stderr:
        # still the best estimate the data give (the onset of force is biased deep): it is
        # reported with its stderr, but not claimed as resolved
        base["precise"] = False
        note = (f"model contact uncertainty {err * 1e9:.3g} nm exceeds "
                f"{max_stderr * 1e9:.3g} nm: reported, not claimed as resolved")
    if x_c < x_on - max(2 * err, 2e-9):
        return ModelContact("not_determinable", reason=(
            f"model contact {x_c * 1e9:.4g} nm lies deeper than the onset of measurable force "
            f"{x_on * 1e9:.4g} nm: model and data disagree"), **base)
    return ModelContact("fitted", reason=note, **base)
