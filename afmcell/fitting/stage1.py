"""Stage I fit: the double-layer force (Eq. (20) or the theory.md §8 forms) with lmfit.

Parameters: ``sigma_c`` free (fitted as ``s = sigma_c / 1e-4 C/m^2`` so that the fit is well
scaled; Eq. (20) and the blunted cone are linear in it); ``lambda_D`` fixed (from the medium,
ionic strength or given) or free (fitted in nm); ``sigma_t``, ``R_t``, ``eps_r`` and the
half-angle fixed at their Table 1 defaults unless given. Residuals are weighted by the baseline
noise ``noise_rms`` and the covariance is *not* rescaled by the reduced chi-square
(``scale_covar=False``): the standard errors are those of the noise, so that they cover the truth
in about 68 % of repeated fits (tests/test_stage1.py checks this over 300 seeds).

``sigma_c`` is reported ``not_determinable`` (with the reason) when there is no Stage I, when
the Debye length is shorter than twice the sampling step, or when the fitted force at contact
is below ``resolvable`` (3) times the noise.

An uncertainty of the contact point ``x_c`` moves the whole exponential: ``sigma_c`` scales with
``exp(dx_c / lambda_D)``, so ``contact_stderr`` adds ``|sigma_c| contact_stderr / lambda_D`` in
quadrature to the reported standard error (the pure fit error is kept as ``stderr_fit``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import lmfit
import numpy as np

from ..physics import double_layer as dl
from ..params import PARAMS

SIGMA_SCALE = 1e-4      # C/m^2: the fit variable is sigma_c / SIGMA_SCALE
NM = 1e-9
#: powers of the depth ``d`` past the contact in the post-contact term (``contact_free``):
#: the capsule's force under the tip starts as Hertz's sphere, ``d^1.5`` (the tip's spherical
#: cap), and stiffens towards ``d^2`` and beyond (the cone, the gel's strain stiffening). The
#: FE capsules of the recovery boxes have a local exponent 1.3-1.6 over the first 100 nm;
#: a ``d^2`` term alone read their force as a higher plateau: |sigma_c| 1-4 % high, 3-4
#: standard errors at N >= 4e24 (docs/inversion_history.md, "Interval coverage")
POST_CONTACT_POWERS = (1.5, 2.0)


@dataclass(frozen=True)
class Stage1Fit:
    status: str                       # fitted | not_determinable | failed
    model: str
    reason: str | None = None
    sigma_c: float | None = None
    sigma_c_stderr: float | None = None
    sigma_c_stderr_fit: float | None = None
    lambda_D: float | None = None
    lambda_D_stderr: float | None = None
    lambda_free: bool = False
    correlations: dict = field(default_factory=dict)
    chisqr: float | None = None
    redchi: float | None = None
    aic: float | None = None
    bic: float | None = None
    ndata: int = 0
    nfev: int = 0
    force_at_contact: float | None = None
    warnings: tuple = ()
    fixed: dict = field(default_factory=dict)     # sigma_t, R_t, eps_r, half_angle used
    h: tuple = ()                                 # fitted distances [m]
    model_force: tuple = ()                       # double-layer model at h [N]
    baseline: dict = field(default_factory=dict)  # jointly fitted residual baseline
    contact_shift: float = 0.0                    # m, fitted shift of the contact (if free)
    contact_shift_stderr: float | None = None

    def models_entry(self) -> dict:
        """The ``models`` entry of the FitResult JSON."""
        return {"model": self.model, "equation": dl.EQUATIONS.get(self.model, ""),
                "status": self.status, "reason": self.reason,
                "valid": not self.warnings, "notes": list(self.warnings),
                "chisqr": self.chisqr, "redchi": self.redchi, "aic": self.aic, "bic": self.bic,
                "ndata": self.ndata, "nfev": self.nfev, "lambda_free": self.lambda_free,
                "force_at_contact": self.force_at_contact,
                "sigma_c_stderr_fit": self.sigma_c_stderr_fit, "fixed": dict(self.fixed),
                "baseline": dict(self.baseline), "contact_shift": self.contact_shift,
                "contact_shift_stderr": self.contact_shift_stderr}


def _model_force(model, h, s, lam, fixed):
    return dl.force(model, h, s * SIGMA_SCALE, lam, sigma_t=fixed["sigma_t"], R_t=fixed["R_t"],
                    eps_r=fixed["eps_r"], half_angle=fixed["half_angle"])


def fit_stage1(h, force, noise_rms, *, model: str = "eq20", lambda_D: float | None = None,
               lambda_free: bool = False, sigma_t: float | None = None, R_t: float | None = None,
               eps_r: float | None = None, half_angle: float | None = None,
               contact_stderr: float = 0.0, sampling_step: float | None = None,
               resolvable: float = 3.0, absent_reason: str | None = None,
               baseline: str = "none", contact_free: bool = False,
               contact_range: float | None = None) -> Stage1Fit:
    """Fit the double-layer force ``force`` [N] at tip–capsule distance ``h`` [m] (>= 0).

    ``contact_free``: ``h`` may then include points after the contact (``h < 0``, the plateau)
    and the contact is fitted too: ``F = F_dl(max(h - dh, 0)) + sum_k c_k max(dh - h, 0)^a_k``
    (``a_k`` in :data:`POST_CONTACT_POWERS`, 1.5 and 2; + baseline), ``dh`` the shift of the
    contact (within ``+-contact_range``, default ``lambda_D``); ``sigma_c`` then refers to the
    fitted contact, its standard error includes the contact's (their correlation is reported)
    and ``contact_stderr`` is not added.

    ``baseline``: ``"none"`` (the force is baseline-corrected), ``"offset"`` or ``"linear"``
    (a residual offset / offset and tilt in ``h`` fitted jointly, so that its uncertainty enters
    the standard error of ``sigma_c``; use it with a window that reaches well past Stage I).
    """
    if baseline not in ("none", "offset", "linear"):
        raise ValueError(f"baseline must be none, offset or linear, got {baseline!r}")
    if model not in dl.MODELS:
        raise ValueError(f"unknown Stage I model {model!r}; known: {', '.join(dl.MODELS)}")
    fixed = {"sigma_t": PARAMS["sigma_t"].default if sigma_t is None else float(sigma_t),
             "R_t": PARAMS["R_t"].default if R_t is None else float(R_t),
             "eps_r": PARAMS["eps_r"].default if eps_r is None else float(eps_r),
             "half_angle": PARAMS["half_angle"].default if half_angle is None else float(half_angle)}
    lam0 = PARAMS["lambda_D"].default if lambda_D is None else float(lambda_D)
    nd = lambda why: Stage1Fit(status="not_determinable", model=model, reason=why,  # noqa: E731
                               lambda_D=lam0, lambda_free=lambda_free, fixed=fixed)
    if absent_reason:
        return nd(absent_reason)
    h = np.asarray(h, dtype=float)
    F = np.asarray(force, dtype=float)
    if h.size < 8:
        return nd(f"only {h.size} points in Stage I (need at least 8)")
    if sampling_step is None:
        dh = np.abs(np.diff(np.sort(h)))
        sampling_step = float(np.median(dh[dh > 0])) if np.any(dh > 0) else 0.0
    if not lambda_free and lam0 < 2 * sampling_step:
        return nd(f"Debye length {lam0 / NM:.3g} nm is shorter than twice the sampling step "
                  f"({sampling_step / NM:.3g} nm): the double-layer force cannot be resolved")
    sig = float(noise_rms)
    if not (sig > 0 and math.isfinite(sig)):
        return nd("baseline noise unknown")

    # linear start value for s (exact for eq20 and the blunted cone at fixed lambda)
    g = _model_force(model, h, 1.0, lam0, fixed)
    s0 = float(np.dot(g, F) / np.dot(g, g)) if np.dot(g, g) > 0 else -2.0
    if model == "superposition" or not math.isfinite(s0) or s0 == 0:
        s0 = s0 if (math.isfinite(s0) and s0 != 0) else -2.0
    params = lmfit.Parameters()
    params.add("s", value=s0)
    params.add("lam_nm", value=lam0 / NM, vary=bool(lambda_free), min=1e-3, max=1e5)
    # baseline terms in units of the noise; tilt per unit of the (centred, scaled) distance
    h_mid = 0.5 * (float(h.max()) + float(h.min()))
    h_half = max(0.5 * float(h.max() - h.min()), 1e-12)
    params.add("c0", value=0.0, vary=baseline in ("offset", "linear"))
    params.add("c1", value=0.0, vary=baseline == "linear")
    u = (h - h_mid) / h_half
    rng = (contact_range or lam0) / NM
    params.add("dh_nm", value=0.0, vary=bool(contact_free), min=-rng, max=rng)
    d_scale = max(-float(h.min()), lam0) / NM          # post-contact terms per (d/d_scale)^a
    powers = tuple(POST_CONTACT_POWERS)
    for k, _ in enumerate(powers):
        params.add(f"c2_{k}", value=0.0, vary=bool(contact_free))

    def residual(p):
        base = (p["c0"].value + p["c1"].value * u) * sig
        hh = h - p["dh_nm"].value * NM
        out = _model_force(model, np.clip(hh, 0, None), p["s"].value, p["lam_nm"].value * NM,
                           fixed) + base - F
        if contact_free:
            d = np.clip(-hh, 0, None) / (d_scale * NM)
            for k, a in enumerate(powers):
                out = out + p[f"c2_{k}"].value * sig * d ** a
        return out / sig

    try:
        res = lmfit.minimize(residual, params, method="leastsq", scale_covar=False,
                             nan_policy="raise")
    except (ValueError, ArithmeticError) as err:
        return Stage1Fit(status="failed", model=model, reason=f"fit failed: {err}",
                         lambda_D=lam0, lambda_free=lambda_free, fixed=fixed)
    if not res.success:
        return Stage1Fit(status="failed", model=model, reason=f"fit did not converge: "
                         f"{res.message}", lambda_D=lam0, lambda_free=lambda_free, fixed=fixed)
    ps, pl = res.params["s"], res.params["lam_nm"]
    s, lam = float(ps.value), float(pl.value) * NM
    if ps.stderr is None or not math.isfinite(ps.stderr):
        return Stage1Fit(status="failed", model=model, reason="no standard error (singular "
                         "covariance)", lambda_D=lam, lambda_free=lambda_free, fixed=fixed)
    sigma_c = s * SIGMA_SCALE
    e_fit = float(ps.stderr) * SIGMA_SCALE
    e_tot = e_fit if contact_free else math.hypot(e_fit, abs(sigma_c) * contact_stderr / lam)
    pd = res.params["dh_nm"]
    dh = float(pd.value) * NM if contact_free else 0.0
    dh_err = (float(pd.stderr) * NM if (contact_free and pd.stderr is not None) else None)
    if contact_free and (dh_err is None or abs(pd.value) >= 0.999 * rng):
        return Stage1Fit(status="failed", model=model, reason="the contact did not converge "
                         "inside the allowed range", lambda_D=lam, lambda_free=lambda_free,
                         fixed=fixed)
    F0 = float(_model_force(model, 0.0, s, lam, fixed))
    if lambda_free and lam < 2 * sampling_step:
        return nd(f"fitted Debye length {lam / NM:.3g} nm is shorter than twice the sampling "
                  f"step ({sampling_step / NM:.3g} nm)")
    if abs(F0) < resolvable * sig:
        return nd(f"double-layer force at contact {abs(F0) * 1e12:.3g} pN is below "
                  f"{resolvable:g} x the noise ({sig * 1e12:.3g} pN)")
    corr = {}
    for other, key in (("lam_nm", "sigma_c|lambda_D"), ("c0", "sigma_c|baseline_offset"),
                       ("c1", "sigma_c|baseline_tilt"), ("dh_nm", "sigma_c|contact_point")):
        if ps.correl and other in ps.correl:
            corr[key] = float(ps.correl[other])
    h_pos = h[h - dh >= 0] - dh
    warns = dl.validity(model, sigma_c=sigma_c, lambda_D=lam, sigma_t=fixed["sigma_t"],
                        R_t=fixed["R_t"], eps_r=fixed["eps_r"],
                        h_min=float(h_pos.min()) if h_pos.size else 0.0)
    return Stage1Fit(status="fitted", model=model, sigma_c=sigma_c, sigma_c_stderr=e_tot,
                     sigma_c_stderr_fit=e_fit, lambda_D=lam,
                     lambda_D_stderr=(float(pl.stderr) * NM if lambda_free and pl.stderr else None),
                     lambda_free=lambda_free, correlations=corr, chisqr=float(res.chisqr),
                     redchi=float(res.redchi), aic=float(res.aic), bic=float(res.bic),
                     ndata=int(res.ndata), nfev=int(res.nfev), force_at_contact=F0,
                     warnings=tuple(warns), fixed=fixed, h=tuple(h_pos.tolist()),
                     model_force=tuple(_model_force(model, h_pos, s, lam, fixed).tolist()),
                     contact_shift=dh, contact_shift_stderr=dh_err,
                     baseline={"mode": baseline,
                               "offset": float(res.params["c0"].value) * sig,
                               "offset_stderr": _se(res.params["c0"], sig),
                               "tilt": float(res.params["c1"].value) * sig / h_half,
                               "tilt_stderr": _se(res.params["c1"], sig / h_half),
                               # the residual baseline at the (fitted) contact, h - dh = 0
                               "at_contact": float(res.params["c0"].value
                                                   + res.params["c1"].value * (dh - h_mid)
                                                   / h_half) * sig})


def _se(p, scale):
    return None if (not p.vary or p.stderr is None) else float(p.stderr) * scale
