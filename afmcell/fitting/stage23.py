"""The Stage II/III fit: ``t_c``, ``N``, ``p``, ``E_e`` from the contact part of a curve.

The forward model is any callable ``model(params: dict, depth) -> force`` (SI): the FE
surrogate (:func:`surrogate_model`), or, for tests, a closed form. The fit:

- least squares (lmfit, ``least_squares``) in box coordinates ``q in [0, 1]`` (uniform in
  ``log10`` for ``N``, ``p``, ``E_e``; linear for ``t_c``), residuals weighted by the noise
  measured on the baseline (:func:`noise_from_baseline`);
- the double-layer force (Stage I, fitted before) superimposed through a callable of depth;
- several starts (the box centre or ``initial``, then seeded uniform draws);
- any parameter fixed (``fix={"E_e": 115e6}``) or restricted to a prior range
  (``priors={"p": (50e3, 150e3)}``, a uniform prior: the bounds are narrowed);
- the covariance from the Jacobian at the optimum (regularised, :mod:`identify`), scaled by
  the reduced chi-square when that exceeds 1.5 (the noise was underestimated or the model
  misses something; a warning says so); optional profile-likelihood intervals;
- identifiability verdicts (:mod:`identify`): ``not_determinable`` with a reason and the
  option that fixes it; the determined combination of ``p`` and ``E_e`` and the Stage III
  stiffness ``k`` (slope of the fitted curve beyond ``t_c``) with its error;
- model comparison on Stage II (depth below ``t_c``): the Alexander–de Gennes brush
  (:mod:`afmcell.physics.brush`), AIC/BIC against the gel model (known-noise forms
  ``chi2 + 2k`` and ``chi2 + k ln n``), and the apparent Hertz modulus if a callable for it
  is given (``hertz(depth, E) -> force``, e.g. from ``afmcell.physics.contact``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping

import lmfit
import numpy as np

from ..errors import ConvergenceError, InputError, ParameterError
from ..params import PARAMS
from . import _dl_free, identify
from .model_compare import compare_stage2
from .profile import profile_interval
from .valley import (E_E_MODEL_REL_ERROR, VALLEY_RESTART_DROP, e_e_error, p_model_error,
                     t_c_e_e_error, t_c_error)
from .box import DEFAULT_BOX, NAMES, _Coord, _coords, at_bound  # noqa: F401 (re-exported)
from .results import CurveData, ParamResult

BAD_RESIDUAL = 1e6
#: Stage II stands above the noise when the model's force there peaks above this many noise
#: rms; below it N is not determined, nor t_c without a resolved contact
STAGE2_SNR_MIN = 3.0


def noise_from_baseline(x, force) -> float:
    """Noise [N] of the baseline: robust std (1.4826 MAD) of the residual of a straight line
    (so that a tilted baseline does not count as noise)."""
    x = np.asarray(x, dtype=float)
    f = np.asarray(force, dtype=float)
    if x.size < 10 or not np.all(np.isfinite(f)):
        raise InputError("the baseline needs at least 10 finite points to measure the noise")
    r = f - np.polyval(np.polyfit(x, f, 1), x)
    sigma = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    if not sigma > 0:
        raise InputError("the baseline noise is zero (quantised or synthetic data?); "
                         "give the noise explicitly")
    return sigma


def surrogate_model(sur, base: Mapping | None = None) -> Callable:
    """Wrap a :class:`~afmcell.fitting.surrogate.Surrogate` as ``model(params, depth)``."""
    base = dict(base or {})

    def model(params, depth):
        return sur.force({**sur.base_params, **base, **params}, depth)
    return model


@dataclass
class Stage23Result:
    parameters: dict                   # name -> ParamResult
    best: dict                         # name -> value at the optimum (physical)
    correlations: dict                 # "a|b" -> r (in the fitted coordinates)
    models: dict
    verdicts: dict
    curves: dict = field(default_factory=dict)
    warnings: tuple = ()

    def fit_parts(self) -> dict:
        """Keyword arguments for :class:`~afmcell.fitting.results.FitResult`."""
        return {"parameters": dict(self.parameters), "correlations": dict(self.correlations),
                "models": dict(self.models), "curves": dict(self.curves),
                "warnings": tuple(self.warnings)}


#: the arguments of :func:`fit_stage23` a restart from a better point does not repeat
_NOT_REPEATED = ("depth", "force", "model", "noise", "initial", "starts", "_restart")
#: the fit's coordinates that are not cell parameters: the contact shift, the free double
#: layer's amplitude and its residual baseline (not profiled, not given verdicts)
NUISANCE = ("dx", "A_dl", *_dl_free.BASELINE)


def fit_stage23(depth, force, model: Callable, *, noise: float, box: Mapping | None = None,
                fix: Mapping | None = None, priors: Mapping | None = None,
                initial: Mapping | None = None, starts: int = 4, seed: int | None = 0,
                double_layer: Callable | None = None, double_layer_level: float = 0.0,
                other_params: Mapping | None = None,
                profile=False, compare: bool = True, hertz: Callable | None = None,
                corr_threshold: float = 0.95, rel_stderr_max: float = 0.5,
                max_nfev: int = 400, model_name: str = "gel",
                model_rel_error: float = 0.0, contact: Mapping | None = None,
                onset: float | None = None, noise_scale=None,
                double_layer_free: Mapping | None = None,
                systematic: Mapping | None = None, _restart: bool = True) -> Stage23Result:
    """Fit Stages II/III; see the module docstring. ``depth`` [m] from first contact with the
    capsule surface, ``force`` [N] (baseline removed), ``noise`` [N] per point; ``profile``:
    ``True`` (every free parameter) or an iterable of names to profile; ``model_rel_error``:
    the forward model's relative error (e.g. a surrogate's measured error against the FE),
    added to the noise in quadrature so that it is not read as information; ``contact``: the
    uncertainty of the depth origin, fitted as a shift ``dx`` of it (the model is evaluated at
    ``depth + dx``): ``{"sigma": s}`` a Gaussian prior of width ``s`` [m] (a contact resolved by
    the Stage I fit or the force, with its standard error), ``{"lo": a, "hi": b}`` a uniform
    range (a contact taken at the onset of measurable force: the tip may have touched the
    soft capsule up to ``b`` earlier). Its covariance with ``t_c`` is in ``t_c``'s error.
    ``onset``: the observed Stage II -> III depth (the segmentation's), a start value: the
    first start puts ``t_c`` there, the others near it (or, with a uniform contact range, on
    the valley ``dx = t_c - onset``): the onset is a sharp feature that a start far from it
    does not find. ``noise_scale``: a per-point factor (>= 1) on ``noise``: the separation
    carries the deflection's noise, so where the force rises at a slope ``s`` its noise is
    ``noise (1 + s/k)`` for a cantilever of stiffness ``k`` (errors in both variables).
    ``double_layer_level``: the double layer's force at contact [N] within ``double_layer``
    (constant after the contact): a ``systematic`` nuisance ``double_layer_scale`` (1 as
    fitted) scales it, so that the Stage I fit's error on it is carried by the others.
    ``double_layer_free``: ``{"decay": lambda_D, "max": A_max}``: the double-layer force as a
    free term, ``A exp(-h/lambda_D)`` at the separation ``h = -(depth + dx)`` before the fitted
    contact and ``A`` after it (the paper's superposition), with its amplitude ``A`` (the force
    at contact) fitted in ``[0, A_max]``: for a curve whose Stage I was not segmented because
    its tail merges with Stage II (a long Debye length and a stiff capsule), where a double
    layer left out would be read as capsule; with ``"prior": (mean, sigma)`` also a Gaussian
    prior on ``A`` (a short Debye length's force at contact under an unresolved Stage I, whose
    size only Eq. 20 with an assumed ``sigma_c`` tells). Its amplitude and error are in
    ``models[model_name]["double_layer_joint"]``. ``systematic``: ``{name: sigma}``, model
    parameters with a known systematic error ``sigma``: relative scales (1 as fitted, e.g.
    the capsule table's ``capsule_scale``, cell_model.CAPSULE_SCALE_ERROR) and, named
    ``*_tilt``, relative slopes (0 as fitted, ``capsule_tilt``): each is marginalised as a
    nuisance with a Gaussian prior of width ``sigma`` (the Jacobian augmented by its column
    and prior row), so the errors of the others carry it; the optimum is not moved.
    Where ``E_e``'s walk along the ``p``-``E_e`` valley finds a chi-square lower than the
    fit's by more than ``VALLEY_RESTART_DROP`` (in units of the error scale), the fit is
    restarted once from that point and the better of the two is returned (a warning and
    ``models[model_name]["restarted_from_valley"]`` say so)."""
    # the settings a restart repeats (every argument but the data, the start and the restart)
    again = {k: v for k, v in locals().items() if k not in _NOT_REPEATED}
    model_given = model
    d = np.asarray(depth, dtype=float)
    f = np.asarray(force, dtype=float)
    if d.shape != f.shape or d.size < 8:
        raise InputError("Stage II/III fit needs at least 8 (depth, force) points of equal length")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
        raise InputError("Stage II/III data contain NaN or inf")
    if not (noise and noise > 0 and math.isfinite(noise)):
        raise ParameterError(f"noise must be positive, got {noise!r}")
    coords, fixed = _coords(box, fix, priors)
    if not coords:
        raise ParameterError("every parameter is fixed: nothing to fit")
    sig_c, model = None, _shifted(model) if contact else model
    if contact:
        if "sigma" in contact:
            sig_c = float(contact["sigma"])
            if not (sig_c > 0 and math.isfinite(sig_c)):
                raise ParameterError(f"contact sigma must be positive, got {sig_c!r}")
            coords["dx"] = _Coord("dx", -6.0 * sig_c, 6.0 * sig_c, "lin")
        else:
            lo, hi = float(contact["lo"]), float(contact["hi"])
            if not lo < hi:
                raise ParameterError("contact range needs lo < hi")
            coords["dx"] = _Coord("dx", lo, hi, "lin")
    lam_free, a_prior = None, None
    if double_layer_free:
        lam_free, a_max, a_prior, base = _dl_free.parse(double_layer_free)
        coords["A_dl"] = _Coord("A_dl", 0.0, a_max, "lin")
        for n, b in zip(_dl_free.BASELINE, base or ()):
            coords[n] = _Coord(n, -b, b, "lin")
    model, dl_free = _dl_free.with_free_double_layer(model, lam_free)

    def total(params, depth):                  # the cell model plus the free double layer
        out = np.asarray(model(params, depth), dtype=float)
        return out + dl_free(params, depth) if dl_free else out
    other = dict(other_params or {})
    dl = np.asarray(double_layer(d), dtype=float) if double_layer else np.zeros_like(d)
    noise_pt = noise if noise_scale is None else noise * np.asarray(noise_scale, dtype=float)
    if np.shape(noise_pt) not in ((), d.shape) or not np.all(np.asarray(noise_pt) >= noise):
        raise ParameterError("noise_scale must be >= 1 and have one value per point")
    free = list(coords)
    warnings = []

    def physical(qvals: Mapping) -> dict:
        out = dict(other)
        out.update(fixed)
        out.update({n: coords[n].x(qvals[n]) for n in free})
        return out

    def variance(m):       # per point: the noise, and the forward model's own (measured)
        return noise_pt ** 2 + (model_rel_error * m) ** 2     # relative error in quadrature

    def resid_q(qvals, extra: Mapping | None = None) -> np.ndarray:
        try:
            with np.errstate(all="ignore"):
                lvl = 0.0
                if extra and "double_layer_scale" in extra:   # a nuisance of the dl term
                    lvl = double_layer_level * (float(extra["double_layer_scale"]) - 1.0)
                    extra = {k: v for k, v in extra.items() if k != "double_layer_scale"}
                prm = physical(qvals) if not extra else {**physical(qvals), **extra}
                m = np.asarray(total(prm, d), dtype=float) + dl + lvl
        except (ParameterError, ConvergenceError):      # outside the table, a failed run
            return np.full(d.size + (sig_c is not None) + (a_prior is not None), BAD_RESIDUAL)
        sig = np.sqrt(variance(m)) if model_rel_error else noise_pt
        r = (f - m) / sig
        if sig_c is not None:                          # the contact's Gaussian prior
            r = np.append(r, coords["dx"].x(qvals["dx"]) / sig_c)
        if a_prior is not None:                        # the double layer's Gaussian prior
            r = np.append(r, (coords["A_dl"].x(qvals["A_dl"]) - a_prior[0]) / a_prior[1])
        return np.where(np.isfinite(r), r, BAD_RESIDUAL)

    def userfcn(params):
        return resid_q({n: params[n].value for n in free})

    rng = np.random.default_rng(seed)
    runs = []
    for i in range(max(1, int(starts))):
        params = lmfit.Parameters()
        q = {}
        for n in free:
            if n in _dl_free.BASELINE or (i == 0 and n in ("dx", "A_dl")):
                # the contact as estimated, no double layer, no residual baseline (the last
                # in every start)
                q[n] = coords[n].q(initial.get(n, 0.0) if initial else 0.0)
            elif i == 0 and n == "t_c" and onset is not None and not (initial and n in initial):
                q[n] = coords[n].q(float(np.clip(onset, coords[n].lo, coords[n].hi)))
            elif i == 0:
                q[n] = coords[n].q(initial[n]) if initial and n in initial else 0.5
            else:
                q[n] = rng.uniform(0.02, 0.98)
        if i > 0 and onset is not None and "t_c" in q and "dx" in q and sig_c is None:
            # a start on the valley where the model's Stage III begins at the observed onset:
            # t_c anywhere (stratified: start i in the i-th of the starts - 1 equal parts of
            # the box, so that a thin capsule and a thick one are both tried), the contact
            # moved by t_c - onset
            q["t_c"] = (i - 1 + q["t_c"]) / (max(1, int(starts)) - 1)
            c = coords["dx"]
            q["dx"] = c.q(float(np.clip(coords["t_c"].x(q["t_c"]) - onset, c.lo, c.hi)))
        elif i > 0 and onset is not None and "t_c" in q:
            q["t_c"] = coords["t_c"].q(float(np.clip(onset * (1 + 0.03 * rng.standard_normal()),
                                                     coords["t_c"].lo, coords["t_c"].hi)))
        for n in free:
            params.add(n, value=float(np.clip(q[n], 0.0, 1.0)), min=0.0, max=1.0)
        mini = lmfit.Minimizer(userfcn, params, nan_policy="raise", calc_covar=False)
        # x_scale "jac": each coordinate scaled by its Jacobian column's norm, so that the
        # trust region is round in the curvature's units along the p-E_e valley (session 10:
        # 0.72x the fit's time on the CaCl2 samples, fewer starts stopped at max_nfev)
        res = mini.minimize(method="least_squares", max_nfev=max_nfev, x_scale="jac")
        runs.append((float(res.chisqr), mini, res))
    runs.sort(key=lambda r: r[0])
    chi2, mini, res = runs[0]
    qbest = {n: float(res.params[n].value) for n in free}
    best = physical(qbest)
    n_pts, k = d.size, len(free)
    dof = max(n_pts - k, 1)
    redchi = chi2 / dof
    if np.any(resid_q(qbest) == BAD_RESIDUAL):
        warnings.append("the forward model returned non-finite forces at the optimum")
    # covariance in the transformed coordinates t (log10 or linear), from the Jacobian in q
    qv = np.array([qbest[n] for n in free])
    def resid_z(z):                                # the residuals of a vector in q
        return resid_q(dict(zip(free, z)))
    J = identify.jacobian(resid_z, qv, rel_step=1e-5, lower=np.zeros(k), upper=np.ones(k))
    span = np.array([coords[n].span for n in free])
    cov_q, sys_out = identify.marginal_covariance(J, resid_q, qv, free, systematic)
    scale = 1.0
    if redchi > 1.5:
        scale = redchi
        warnings.append(f"reduced chi-square {redchi:.3g} > 1.5: errors scaled by it "
                        "(noise underestimated, or the model misses part of the curve)")
    cov_t = cov_q * np.outer(span, span) * scale
    t_best = np.array([coords[n].t(best[n]) for n in free])
    se_t = np.sqrt(np.diag(cov_t))
    corr = identify.correlation_matrix(cov_t)
    correlations = {f"{a}|{b}": float(corr[i, j]) for i, a in enumerate(free)
                    for j, b in enumerate(free) if j > i}
    logs = [n for n in free if coords[n].scale == "log"]
    # profile likelihoods (in q, reported physically)
    profiles, prof_out = {}, {}
    to_profile = ([n for n in free if n not in NUISANCE] if profile is True
                  else [n for n in (profile or ()) if n in free and n not in NUISANCE])
    if to_profile:
        for n in to_profile:
            pi = profile_interval(mini, n, result=res, threshold=scale, max_steps=12,
                                  method="least_squares", fit_kws={"max_nfev": max_nfev})
            # identify reads the interval in physical units (its reasons quote the limits)
            profiles[n] = replace(pi, best=best[n], lower=coords[n].x(pi.lower),
                                  upper=coords[n].x(pi.upper), grid=(), dchi2=())
            prof_out[n] = {"lower": coords[n].x(pi.lower), "upper": coords[n].x(pi.upper),
                           "lower_open": pi.lower_open, "upper_open": pi.upper_open,
                           "status": pi.status, "n_refits": pi.n_refits,
                           "unit": PARAMS[n].unit}
            if pi.improved:
                warnings.append(f"the profile of {n} found a better optimum than the fit")
    if "E_e" in free:      # E_e along a curved p-E_e valley; the surrogate's own error on it
        ie = free.index("E_e")
        entry, se_t[ie], warn, lower_q = e_e_error(
            resid_z, qv, J, ie, free.index("p") if "p" in free else None, corr, se_t[ie],
            best["E_e"], coords["E_e"].x, threshold=scale, chi2=chi2,
            profiled="E_e" in profiles, surrogate=bool(model_rel_error))
        if entry:
            prof_out["E_e"] = entry
            if _restart and lower_q is not None and \
                    entry["chi2_drop"] > VALLEY_RESTART_DROP * scale:
                start = {n: coords[n].x(q) for n, q in zip(free, lower_q)}
                other_fit = fit_stage23(depth, force, model_given, noise=noise, initial=start,
                                        starts=1, _restart=False, **again)
                chi2_new = float(other_fit.models[model_name]["chisqr"])
                if chi2_new < chi2 - 1e-6 * max(1.0, chi2):
                    other_fit.models[model_name]["restarted_from_valley"] = {
                        "chisqr_before": chi2, "chisqr_after": chi2_new,
                        "chi2_drop_seen": entry["chi2_drop"]}
                    return replace(other_fit, warnings=other_fit.warnings + (
                        f"the fit missed the p-E_e valley's minimum (its profile found "
                        f"chi-square {entry['chi2_drop']:.3g} lower): restarted there, "
                        f"chi-square {chi2:.6g} -> {chi2_new:.6g}",))
        warnings.extend(warn)
    snr2 = _stage2_snr(model, best, d, noise)
    if "t_c" in free and "dx" in free and sig_c is None and "t_c" not in profiles:
        it = free.index("t_c")       # t_c on the valley with an unmeasured contact
        entry, se_t[it], warn = t_c_error(
            resid_z, qv, J, it, free.index("dx"), corr, se_t[it], coords["t_c"].x,
            threshold=scale, chi2=chi2, snr=snr2, snr_min=STAGE2_SNR_MIN)
        if entry:
            prof_out["t_c"] = entry
        warnings.extend(warn)
    if "t_c" in free and "E_e" in free and "t_c" not in prof_out and "t_c" not in profiles:
        it = free.index("t_c")       # t_c on the p-E_e valley: its profile there
        naive = math.sqrt(max(identify.covariance_from_jacobian(J)[it, it], 0.0) * scale) \
            * coords["t_c"].span
        entry, se_t[it], warn = t_c_e_e_error(
            resid_z, qv, J, it, free.index("E_e"), corr, se_t[it], naive, coords["t_c"].x,
            threshold=scale, chi2=chi2)
        if entry:
            prof_out["t_c"] = entry
        warnings.extend(warn)
    p_entry = None                         # the Stage III model error, carried to p
    if "p" in free and model_rel_error and coords["p"].scale == "log":
        i_p = free.index("p")
        # p carries the model error as its own term (p_model_error): with E_e fixed its
        # statistical part is the noise's alone (the sandwich), not the weights', which hold
        # the same model error per point. With E_e free the weights' (conservative) error is
        # kept: there p sits on the curved p-E_e valley (|r| 0.97-0.99 where it is reported)
        fac = 1.0
        if "E_e" not in free:
            with np.errstate(all="ignore"):
                m_best = np.asarray(total(best, d), dtype=float) + dl
            share = np.ones(J.shape[0])
            share[:d.size] = noise_pt ** 2 / variance(m_best)
            fac = float(identify.noise_only_variance_factors(J, share)[i_p])
        se_t[i_p], p_entry = p_model_error(resid_q, qbest, best, se_t[i_p] * math.sqrt(fac))
        if p_entry is not None:
            p_entry["noise_only_variance_factor"] = fac
    # determined combinations
    combos, combo_out = {}, {}
    if "p" in free and "E_e" in free:
        ip, ie = free.index("p"), free.index("E_e")
        sub = cov_t[np.ix_([ip, ie], [ip, ie])]
        cb = identify.best_combination(["p", "E_e"], t_best[[ip, ie]], sub, log=True)
        combo_out["p|E_e"] = cb
        combos[frozenset({"p", "E_e"})] = (f"{cb['expression']} = {cb['value']:.4g} "
                                            f"(+-{100 * cb['relative_stderr']:.2g} %)")
    k3 = identify.stage3_stiffness(model, physical, qbest, free, d, cov_q * scale)
    if k3 is not None:
        combo_out["stage3_stiffness"] = k3
        for key in list(combos):
            combos[key] += (f", Stage III stiffness k = {k3['value']:.4g} "
                            f"+- {k3['stderr']:.2g} N/m")
    phys_i = [i for i, n in enumerate(free) if n not in NUISANCE]
    verdicts = identify.assess([free[i] for i in phys_i], list(t_best[phys_i]),
                               list(se_t[phys_i]), cov_t[np.ix_(phys_i, phys_i)], log=logs,
                               corr_threshold=corr_threshold, rel_stderr_max=rel_stderr_max,
                               profiles=profiles, combos=combos)
    if snr2 is not None and snr2 < STAGE2_SNR_MIN:
        within = (f"the Stage II force peaks at {snr2:.2g}x the noise (below "
                  f"{STAGE2_SNR_MIN:g}x): within the noise")
        if "N" in verdicts and verdicts["N"].determinable:
            verdicts["N"] = replace(verdicts["N"], determinable=False,
                                    flags=verdicts["N"].flags + ("stage2_within_noise",),
                                    reason=(
                f"{within}, so the capsule's chain density is not determined; fix it with "
                f"{identify.fix_hint('N')}"))
        if "dx" in free and sig_c is None and "t_c" in verdicts:
            i_t, i_x = free.index("t_c"), free.index("dx")
            g = np.zeros(len(free))
            g[i_t], g[i_x] = 1.0, -1.0
            se_on = float(np.sqrt(max(g @ cov_t @ g, 0.0)))
            combo_out["stage3_onset"] = {"value": best["t_c"] - best["dx"], "stderr": se_on,
                                         "unit": "m", "expression": "t_c - dx"}
            verdicts["t_c"] = replace(verdicts["t_c"], determinable=False,
                                      flags=verdicts["t_c"].flags + ("contact_unresolved",),
                                      reason=(
                f"the contact is not resolved by a measurement (no Stage I fit) and "
                f"{within}: nothing shows where the capsule begins, so t_c trades off against "
                f"the contact; the data determine where Stage III begins, "
                f"{1e9 * (best['t_c'] - best['dx']):.4g} +- {1e9 * se_on:.2g} nm after the "
                "estimated contact; fix t_c with --fix t_c=VALUE (e.g. from imaging)"))
    if "dx" in free and "t_c" in verdicts and not verdicts["t_c"].determinable and \
            "trades off" not in (verdicts["t_c"].reason or ""):
        r_dx = correlations.get("t_c|dx")
        if r_dx is not None and abs(r_dx) > corr_threshold:
            v = verdicts["t_c"]
            verdicts["t_c"] = replace(v, reason=(
                f"t_c and the contact point trade off (correlation {r_dx:+.3f}): the contact is "
                "not resolved and the Stage II force does not fix where the capsule begins, so "
                "the data determine only where Stage III begins; " + (v.reason or "")))
    parameters = {}
    for n in NAMES:
        unit = PARAMS[n].unit
        if n in fixed:
            parameters[n] = ParamResult(n, fixed[n], unit, "fixed", None, None, model_name)
            continue
        i = free.index(n)
        se = best[n] * identify.LN10 * se_t[i] if coords[n].scale == "log" else se_t[i]
        parameters[n] = identify.to_param_result(n, best[n], se, unit, verdicts[n],
                                                 model=model_name)
    gel = {"model": model_name, "equation": "forward model (FE surrogate) + double layer",
           "valid": bool(res.success), "chisqr": chi2, "redchi": redchi, "n_points": n_pts,
           "n_free": k, "aic": chi2 + 2 * k, "bic": chi2 + k * math.log(n_pts),
           "nfev": int(sum(r[2].nfev for r in runs)), "noise": noise, "error_scale": scale,
           "model_rel_error": model_rel_error,
           "E_e_model_rel_error": E_E_MODEL_REL_ERROR if model_rel_error else 0.0,
           "p_model_error": p_entry,
           "systematic": sys_out,
           "stage2_peak_snr": snr2,
           "starts": [{"chisqr": r[0], "q": {n: float(r[2].params[n].value) for n in free}}
                      for r in runs],
           "box": {n: [c.lo, c.hi, c.scale] for n, c in coords.items()},
           "fixed": dict(fixed), "best": {n: best[n] for n in NAMES},
           "combinations": combo_out, "profiles": prof_out,
           "identifiability": {n: v.to_dict() for n, v in verdicts.items()},
           "contact_shift": ({"value": best["dx"], "stderr": float(se_t[free.index("dx")]),
                              "unit": "m", "prior": dict(contact),
                              "note": "depth origin shift fitted with the cell (depth + dx)"}
                             if "dx" in free else None),
           "double_layer_joint": (_dl_free.entry(best, se_t[free.index("A_dl")], lam_free,
                                                 coords["A_dl"], noise, free, se_t,
                                                 at_bound=coords["A_dl"].at_bound(best["A_dl"]))
                                  if "A_dl" in free else None),
           "notes": "stderr and correlations in the fitted coordinates (log10 for "
                    + ", ".join(logs) + "); AIC/BIC in the known-noise form"}
    if snr2 is not None and snr2 < STAGE2_SNR_MIN and "N" in free:
        warnings.append(f"the Stage II force peaks at {snr2:.2g}x the noise: N is poorly "
                        "constrained")
    models = {model_name: gel}
    mfit = np.asarray(total(best, d), dtype=float) + dl
    curves = {"stage23_fit": CurveData(tuple(-d), tuple(mfit), label=f"{model_name} fit")}
    if compare:
        dl_all = double_layer
        if dl_free:                 # the compared models carry the fitted double layer too
            def dl_all(dd):
                return dl_free(best, dd) + (np.asarray(double_layer(dd)) if double_layer
                                            else 0.0)
        models.update(compare_stage2(d, f, noise, best, gel_model=lambda dd: np.asarray(
            model(best, dd), dtype=float), double_layer=dl_all, other=other,
            n_gel_stage2=len([n for n in ("t_c", "N") if n in free]), hertz=hertz))
    return Stage23Result(parameters, best, correlations, models, verdicts, curves, tuple(warnings))


def _shifted(model):
    """``model`` with its depth origin shifted by ``params["dx"]`` (0 if absent)."""
    def shifted(params, depth):
        p = dict(params)
        dx = float(p.pop("dx", 0.0))
        return model(p, np.asarray(depth, dtype=float) + dx)
    return shifted


def _stage2_snr(model, best, d, noise):
    dd = d + float(best.get("dx", 0.0))            # the model's own depth (contact shift)
    sel = (dd > 0) & (dd <= 0.8 * best["t_c"])
    if not sel.any():
        return None
    return float(np.max(np.abs(np.asarray(model(best, d[sel]), dtype=float))) / noise)
