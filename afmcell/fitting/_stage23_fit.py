"""Glue of the fit pipeline to the Stage II/III fit (private; docs/inversion.md).

``run(...)`` decides what the curve can support, builds the forward model
(:class:`~afmcell.fitting.cell_model.CellModel`: the FE envelope table in series with the
analytic gel capsule, a stand-in labelled as such) and runs
:func:`~afmcell.fitting.stage23.fit_stage23` on the indentation part of the curve:

- no Stage II (no contact with a compliant layer) or too few points: ``t_c``, ``N``, ``p``,
  ``E_e`` all ``not_determinable`` with the reason; nothing is fitted;
- no Stage III (no steep linear part): ``p`` and ``E_e`` ``not_determinable`` (the envelope is
  not reached), held at their Table 1 values (or the user's ``--fix``) while ``t_c``, ``N``
  are fitted; the hold is recorded;
- a fit whose reduced chi-square exceeds ``MISFIT_REDCHI`` does not describe the curve (a cell
  or gel that is no coated bacterium): every parameter ``not_determinable``, the statistics
  kept under ``models.gel``; a parameter at the bound of the box (or ``p R/(E_e t_e)`` at the
  envelope table's limit) is ``not_determinable``, and ``p``/``E_e`` block each other there;
- ``p`` and ``E_e`` count as separated only when both are fitted, ``|r| <= SEPARATION_CORR``
  and the reduced chi-square is at most ``REDCHI_OK``; otherwise both are
  ``not_determinable`` with the determined combination and the Stage III stiffness with its
  error, and ``--fix E_e=115MPa`` / ``--fix p=80kPa``;
- the table's measured error (``MODEL_REL_ERROR``) is added to the noise in quadrature.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import AfmcellError
from ..params import PARAMS, medium as get_medium
from ..physics import double_layer as dl_physics
from .cell_model import CAPSULE_SCALE_ERROR, CAPSULE_TILT_ERROR, CellModel
from .results import CurveData, ParamResult
from . import _validity
from ._validity import K_II_VALID, S_VALID  # noqa: F401 (re-exported)
from ._verdicts import (MODEL, REDCHI_OK, SEPARATION_CORR, _all_nd, _bounds, _nd,  # noqa: F401
                        _separability, _strain_validity, _wall_validity, _with_stiffness)
from .box import DEFAULT_BOX, NAMES, _coords
from .stage23 import fit_stage23

MIN_POINTS = 20
#: the FE's capsule film (fe/scenes.py DEFAULT_FILM): the model's Stage III begins at t_c - h_f,
#: so a start at the observed onset puts t_c this much deeper
FILM_GUESS = 4e-9
#: the cell model's measured error against full FE runs (docs/inversion_history.md: the two
#: tables in series against 90 full FE runs: Stage III median 0.5-1.4 %, about 10 % in its
#: first nm),
#: added to the noise in quadrature: a surrogate error must not be read as Stage III curvature
MODEL_REL_ERROR = 0.04
MISFIT_REDCHI = 25.0      # residual rms above 5x the noise: the model does not describe it
#: the prior error in ``ln p`` and ``ln E_e`` where no Stage III is segmented and both are held at
#: Table 1's values: a factor 10 either way at 2 sigma, about the fit box (5-500 MPa, 1-500 kPa)
#: about Table 1's 115 MPa and 80 kPa; t_c and N carry it (session 12: a soft-envelope cell,
#: E_e 21 MPa, p 250 kPa, had t_c at z 4.8-8.6 in all five noise draws without it); 0 takes the
#: held values as exact
HELD_SIGMA_LN = math.log(10.0) / 2.0
#: starts added to the Stage II/III fit's multi-start where the double layer is fitted jointly
#: (its tail merged with Stage II): a large double layer on a thin capsule and a small one on a
#: thick capsule are two basins, and 3 starts found only the thick one on a dense Milli-Q
#: curve (n25_27 milliq_001, seed 402: t_c 357 nm against 155, chi-square 556 against 459;
#: docs/inversion.md, session 12)
JOINT_DL_EXTRA_STARTS = 1
#: the free double layer of a curve without a Stage I fit (joint_double_layer): the Debye length
#: it needs, and its amplitude's signal-to-error ratio for sigma_c to be reported from it
DL_JOINT_MIN_DECAY = 5e-9
DL_JOINT_MIN_STEPS = 5.0
DL_JOINT_MIN_SNR = 3.0
#: and its residual baseline's range: offset +- this many noise rms, tilt +- as many per um
DL_BASELINE_RANGE = 10.0
#: the double layer under the contact of a curve without a Stage I fit whose Debye length is
#: too short for the joint fit (100 mM CaCl2: 0.55 nm): Eq. 20's force at contact goes on under
#: the contact (the paper's superposition), below the resolvable level (Stage I absent: under
#: ``resolvable`` x noise) but not zero. Left out, 1.2-1.4 pN in the FE-made CaCl2 curves
#: read as a thicker, softer capsule touching earlier: t_c +0.3 to +12 %, N -0.6 to -11 % on
#: noise-free copies of the 13 high-N CaCl2 cells fitted with a 5 pN noise (the same fits of
#: the FE runs without it: within 0.6 %). A tail that short spans no sampling step before the
#: contact, so the data bound it only by the step it makes there, which a soft capsule's first
#: nanometres mimic (a free amplitude took 6-30 pN and t_c 7-20 % thin with small errors on
#: noisy FE-made CaCl2 curves). So it is a nuisance with a Gaussian prior: Eq. 20 at contact
#: with Table 1's sigma_c (theory.md §5: "below 2 pN even at contact"), times
#: (1 +- DL_UNDER_CONTACT_REL) (docs/inversion.md, session 11)
DL_UNDER_CONTACT = "double_layer_under_contact"
DL_UNDER_CONTACT_REL = 1.0


def _bath(settings, curve):
    name = settings.medium or curve.metadata.medium
    if name:
        try:
            med = get_medium(name)
            return med.c0, f"medium {med.name}"
        except AfmcellError:
            pass
    return PARAMS["c0"].default, "default c0 (Table 1 Milli-Q, v_w c0 = 1e-6): bath unknown"


def contact_prior(method: str, stderr: float | None) -> dict:
    """The depth origin's uncertainty for the fit: a Gaussian of the contact's standard
    error where the contact was resolved by a measurement (the Stage I fit), else a uniform
    range from the onset of measurable force back to the box's thickest capsule (the tip
    may have touched a soft capsule that early without a measurable force). A model-based
    contact counts as unresolved here: it is a fit of the same capsule model, which the
    Stage II/III fit repeats with the contact free (and with N free)."""
    if method not in ("force-threshold", "model") and stderr is not None and stderr > 0:
        return {"sigma": float(max(stderr, 0.05e-9))}
    # the onset of force lies after the contact; a model-based contact on either side of it
    lo = -0.5 * float(DEFAULT_BOX["t_c"][1]) if method == "model" else 0.0
    return {"lo": lo, "hi": float(DEFAULT_BOX["t_c"][1])}


def joint_double_layer(fit1, prior, decay, step) -> bool:
    """Whether the Stage II/III fit carries the double layer as a free term: Stage I was not
    fitted, the contact is not measured (its tail may then merge with Stage II: a long Debye
    length and a stiff capsule, docs/inversion.md) and the Debye length spans at least
    ``DL_JOINT_MIN_STEPS`` sampling steps and ``DL_JOINT_MIN_DECAY`` (a shorter tail cannot be
    told from the capsule's first nanometres, and it carries no force worth a parameter)."""
    if fit1.status == "fitted" or prior is None or "hi" not in prior or not decay:
        return False
    return decay >= max(DL_JOINT_MIN_DECAY, DL_JOINT_MIN_STEPS * (step or 0.0))


def reference_force_at_contact(settings, debye_length, R_t, half_angle) -> float:
    """The double layer's force at contact [N] with Table 1's ``sigma_c`` (the settings'
    model, tip charge and permittivity): what an unresolved Stage I is compared with, and the
    prior of :data:`DL_UNDER_CONTACT`."""
    return float(dl_physics.force(settings.model, 0.0, PARAMS["sigma_c"].default, debye_length,
                                  sigma_t=settings.sigma_t, R_t=R_t, eps_r=settings.eps_r,
                                  half_angle=half_angle))


def under_contact_double_layer(fit1, prior, decay) -> bool:
    """Whether the Stage II/III fit carries the double layer's force at contact as a nuisance
    (:data:`DL_UNDER_CONTACT`): Stage I was not fitted, the contact is not measured and the
    Debye length is known and shorter than ``DL_JOINT_MIN_DECAY`` (a high ionic strength; a
    longer one is :func:`joint_double_layer`'s or, sampled too coarsely for it, left out)."""
    return (fit1.status != "fitted" and prior is not None and "hi" in prior and bool(decay)
            and decay < DL_JOINT_MIN_DECAY)


def run(*, curve, settings, stages, xr, F, noise, R_t, half_angle, fit1, contact=None,
        debye_length=None, sampling_step=None):
    """Returns ``(parameters, models, curves, correlations, warnings)`` for the FitResult.

    ``contact``: ``(method, stderr)`` of the contact point (:func:`contact_prior`);
    ``debye_length``, ``sampling_step`` [m]: for the free double layer
    (:func:`joint_double_layer`)."""
    st = settings
    empty = ({}, {}, {}, [])
    if not st.stage23:
        return (_all_nd("the Stage II/III fit is switched off (stage23 = false)"), *empty)
    s2 = next((s for s in stages if s.name == "II"), None)
    s3 = next((s for s in stages if s.name == "III"), None)
    if s2 is None or not s2.present:
        why = (s2.reason if s2 is not None and s2.reason else "no contact detected")
        return (_all_nd(f"no Stage II ({why}): no capsule or envelope response to fit"),
                *empty)
    sel = xr < 0
    if sel.sum() < MIN_POINTS:
        return (_all_nd(f"only {int(sel.sum())} points after contact (need {MIN_POINTS})"),
                *empty)
    prior = contact_prior(*contact) if contact else None
    if prior is not None and "hi" in prior:
        # the contact may lie up to prior["hi"] before the onset of force: those points are
        # fitted too (depth < 0 there: no force unless the fitted contact moves out)
        sel = xr < prior["hi"]
    d, f = -xr[sel], F[sel]
    fix = dict(st.fix or {})
    priors = dict(st.priors or {})
    held = {}
    warnings = []
    no3 = s3 is None or not s3.present
    if no3:
        for n in ("p", "E_e"):
            if n not in fix:
                fix[n] = held[n] = PARAMS[n].default
                priors.pop(n, None)
    _coords(None, st.fix, st.priors)        # the user's values outside the box: an input error
    c0, c0_src = _bath(st, curve)
    R = st.cell_radius or PARAMS["R"].default
    R_src = "settings (cell_radius)" if st.cell_radius else "Table 1 default (350 nm)"
    try:
        model = CellModel(c0=c0, R_t=R_t, half_angle=half_angle)
    except AfmcellError as err:
        return (_all_nd(f"the Stage II/III model is unavailable: {err}"), *empty)
    env_rt = float(model.envelope.base_params.get("R_t", R_t))
    if abs(R_t / env_rt - 1) > 0.05:
        warnings.append(f"the envelope table is for a {env_rt * 1e9:.3g} nm tip; this curve's "
                        f"tip is {R_t * 1e9:.3g} nm: Stage III forces carry that difference")
    F_dl0 = fit1.force_at_contact if fit1.status == "fitted" and fit1.force_at_contact \
        else 0.0
    # the residual baseline the Stage I fit found (offset and tilt in the separation) goes on
    # under the contact: its level at the contact and its tilt, continued over the depth
    base1 = fit1.baseline if fit1.status == "fitted" else {}
    b0, b1 = float(base1.get("at_contact") or 0.0), float(base1.get("tilt") or 0.0)
    dl = (lambda dd: F_dl0 + b0 - b1 * np.asarray(dd, dtype=float)) \
        if (F_dl0 or b0 or b1) else None
    nu_c = float(st.poisson)

    scale = _stage3_noise_scale(d, f, noise, None if no3 else s3.start)
    dl_free = None
    # the free double layer's amplitude (the force at contact) is at most the force where
    # Stage III begins
    upto = d <= -float(s3.start) if not no3 and s3.start is not None else np.ones_like(d, bool)
    a_max = 1.2 * max(float(np.max(f[upto])), 3.0 * noise)
    if joint_double_layer(fit1, prior, debye_length, sampling_step):
        # with the residual baseline the preprocessing left under the tail (its window ends
        # where the force leaves the noise, inside a long tail: a few pN of offset and tilt,
        # which a fit without it reads as a smaller double layer; session 11)
        dl_free = {"decay": float(debye_length), "max": a_max,
                   "baseline": (DL_BASELINE_RANGE * noise, DL_BASELINE_RANGE * noise / 1e-6)}
        # the onset of force may then be the double layer's: the contact may lie as far
        # after it as the tail of the largest double layer stands above the noise
        prior = dict(prior, lo=min(prior["lo"], -float(debye_length)
                                   * math.log(max(dl_free["max"] / noise, math.e))))
    elif under_contact_double_layer(fit1, prior, debye_length):
        a0 = reference_force_at_contact(st, float(debye_length), R_t, half_angle)
        if 0 < a0 < a_max:
            dl_free = {"decay": float(debye_length), "max": a_max,
                       "prior": (a0, DL_UNDER_CONTACT_REL * a0)}
    nuisance_dl = bool(dl_free and "prior" in dl_free)     # the double layer under the contact

    def hertz(dd, E):
        return 4.0 / 3.0 * E / (1 - nu_c ** 2) * math.sqrt(R_t) * np.asarray(dd) ** 1.5
    systematic = {"capsule_scale": CAPSULE_SCALE_ERROR, "capsule_tilt": CAPSULE_TILT_ERROR}
    if F_dl0 and fit1.sigma_c_stderr_fit and fit1.sigma_c:
        # the Stage I fit's own error on the force at contact (F0 ~ sigma_c at a given contact;
        # the contact's error is the fit's dx prior), carried by t_c and N: left out, Milli-Q's
        # N errors were 1.24x too small (pull std over 39 high-N curves, session 11)
        systematic["double_layer_scale"] = float(fit1.sigma_c_stderr_fit / abs(fit1.sigma_c))
    if HELD_SIGMA_LN:
        # no Stage III: p and E_e held at Table 1's values, their uncertainty carried by t_c
        # and N (the envelope's share of Stage II and the capsule's thinning depend on them)
        systematic.update({n: {"sigma_ln": HELD_SIGMA_LN, "at": v} for n, v in held.items()})
    kw23 = dict(noise=noise, fix=fix, priors=priors or None, profile=bool(st.stage23_profile),
                seed=st.seed if st.seed is not None else 0, double_layer=dl,
                double_layer_level=F_dl0, other_params={"R": R}, hertz=hertz,
                model_rel_error=MODEL_REL_ERROR, systematic=systematic,
                contact=prior, noise_scale=scale,
                onset=(-float(s3.start) + FILM_GUESS) if not no3 and s3.start is not None
                and s3.start < 0 else None)
    try:
        if nuisance_dl:
            # the search without the nuisance, then the nuisance freed from its optimum: a
            # continuation, so that a term the data barely tell does not reroute the search
            res = fit_stage23(d, f, model, starts=st.stage23_starts, **kw23)
            if res.parameters["t_c"].status == "fitted":
                start = {**res.best, "A_dl": dl_free["prior"][0]}
                res = fit_stage23(d, f, model, starts=1, initial=start, double_layer_free=dl_free,
                                  **kw23)
            else:    # t_c not told by Stage II: neither is a pN under the contact; not fitted
                res.models["gel"][DL_UNDER_CONTACT] = {"fitted": False, "reason": (
                    "t_c is not determined by Stage II (" + str(res.parameters["t_c"].reason)
                    + "): the double layer's pN under the contact is not fitted either")}
        else:
            # the joint double layer trades with a thick capsule: one start more (session 12)
            res = fit_stage23(d, f, model, starts=st.stage23_starts + (
                JOINT_DL_EXTRA_STARTS if dl_free else 0), double_layer_free=dl_free, **kw23)
    except AfmcellError as err:
        return (_all_nd(f"the Stage II/III fit failed: {err}"), *empty)
    if st.refine == "fe" and res.parameters["t_c"].value is not None:
        res = _refine(res, d, f, model, noise=noise, fix=fix, priors=priors or None,
                      model_rel_error=MODEL_REL_ERROR,
                      double_layer=dl, other_params={"R": R},
                      contact=prior, noise_scale=scale, max_nfev=int(st.refine_max_nfev),
                      warnings=warnings, double_layer_free=dl_free)
    elif st.refine == "fe":
        warnings.append("--refine fe not run: t_c is not determined by the surrogate fit, so "
                        "there is no optimum to polish (fix t_c to refine the others)")
    gel = res.models["gel"]
    if nuisance_dl and gel.get("double_layer_joint"):
        # a nuisance, not Stage I: sigma_c and the contact are not read from it
        gel[DL_UNDER_CONTACT] = dict(gel.pop("double_layer_joint"), fitted=True, note=(
            "the double layer's force at contact (Eq. 20 at h = 0, the paper's superposition) "
            "under the contact, where Stage I is not resolved: a nuisance with a Gaussian "
            "prior, Eq. 20 at contact with Table 1's sigma_c +- "
            f"{100 * DL_UNDER_CONTACT_REL:.0f} %; its error is carried by t_c, N and the "
            "contact"), prior_mean=dl_free["prior"][0], prior_sigma=dl_free["prior"][1])
    gel.update(model.describe(), cell_radius=R, cell_radius_source=R_src, c0_source=c0_src,
               double_layer_after_contact=F_dl0, held_at_table1=held,
               stage1_baseline_after_contact={"at_contact": b0, "tilt": b1})
    params = {n: replace(p, model=MODEL) for n, p in res.parameters.items()}
    for n, v in held.items():
        params[n] = _nd(n, f"no Stage III (the steep linear part where the tip presses the "
                           f"envelope): {n} is not determined; the Stage II fit held it at "
                           f"Table 1's {v:g} {PARAMS[n].unit}")
    redchi = gel["redchi"]
    if redchi > MISFIT_REDCHI:
        why = (f"the coated-cell model does not describe this curve (reduced chi-square "
               f"{redchi:.3g} > {MISFIT_REDCHI:g}): not a capsule-on-envelope response")
        params = {n: (p if p.status == "fixed" else _nd(n, why)) for n, p in params.items()}
        warnings.append(why)
    else:
        measured = prior is not None and ("sigma" in prior or joint_dl_resolved(gel))
        params = _bounds(params, res.best, priors, fix, model, contact_measured=measured)
        params = _separability(params, res, redchi, warnings)
        params = _with_stiffness(params, res)
        params = _wall_validity(params, model, res.best, gel, warnings, res.correlations)
        params = _strain_validity(params, model, res.best, gel, warnings)
    n_box = gel["box"].get("N")
    if params["N"].status == "fitted" and n_box and "N" not in priors:
        # docs/highn_coupling.md: a capsule denser than the box can be mimicked by a thicker,
        # softer one inside it, with a good fit and small errors (4 of 15 FE-made cells)
        warnings.append(f"N is fitted within the model's box ({n_box[0]:.3g}-{n_box[1]:.3g} "
                        "m^-3): a denser capsule can be mimicked by a thicker, softer one "
                        "inside it with a good fit (docs/highn_coupling.md); check t_c "
                        "against imaging where N is in the box's upper decade")
    depth_env = float(np.max(model.envelope_depth(res.best, d + float(res.best.get("dx", 0.0)))))
    gel["envelope_depth_reached"] = depth_env
    if depth_env > model.envelope_depth_max:
        warnings.append(f"the fitted envelope indentation {depth_env * 1e9:.3g} nm exceeds "
                        f"the FE table's {model.envelope_depth_max * 1e9:.3g} nm: continued "
                        "linearly beyond it")
    curves = {k: CurveData(v.x, v.y, v.x_unit, v.y_unit, v.label) for k, v in res.curves.items()}
    return params, res.models, curves, dict(res.correlations), warnings + list(res.warnings)


def joint_dl_resolved(gel: dict) -> bool:
    """Whether the Stage II/III fit's free double layer stands ``DL_JOINT_MIN_SNR`` standard
    errors above zero and at contact ``DL_JOINT_MIN_SNR`` noise rms above zero (as Stage I
    counts as present), off the bound of its range, with the model describing the curve
    (``chi2_red <= REDCHI_OK``: a free amplitude must not absorb a misfit of the cell model)
    and the fitted cell inside the validated model (:func:`_validity.outside`): then its end
    marks the contact."""
    j = gel.get("double_layer_joint")
    if not j or _validity.outside(gel):
        return False
    a, se = j["force_at_contact"], j["stderr"]
    return bool(se > 0 and math.isfinite(se) and a >= DL_JOINT_MIN_SNR * max(se, j["noise"])
                and not j["at_bound"] and gel.get("redchi", math.inf) <= REDCHI_OK)


def joint_sigma_c(gel: dict, *, model: str, R_t, half_angle, sigma_t, eps_r,
                  absent_reason: str | None):
    """``sigma_c`` from the free double layer of the Stage II/III fit (``gel`` its models
    entry), or ``None`` where it ran without one. Reported ``fitted`` only where
    :func:`joint_dl_resolved`; otherwise ``not_determinable`` with Stage I's reason and why
    the joint fit does not determine it."""
    j = gel.get("double_layer_joint")
    if not j:
        return None
    a, se, lam = j["force_at_contact"], j["stderr"], j["decay_length"]
    label = ("joint double layer of the Stage II/III fit (Stage I not segmented: its tail "
             "merges with Stage II), " + model)
    kw = dict(sigma_t=sigma_t, R_t=R_t, eps_r=eps_r, half_angle=half_angle)
    ok = joint_dl_resolved(gel)
    if ok:
        try:
            s = dl_physics.sigma_for_contact_force(model, a, lam, **kw)
            ds = abs(dl_physics.sigma_for_contact_force(model, a + se, lam, **kw) - s)
        except ValueError as err:
            ok, why = False, str(err)
    else:
        why = (f"its amplitude at contact {a * 1e12:.3g} +- {se * 1e12:.2g} pN is not "
               f"{DL_JOINT_MIN_SNR:g} standard errors and {DL_JOINT_MIN_SNR:g} x the noise "
               f"({j['noise'] * 1e12:.3g} pN) above zero"
               + (" (at the bound of its range)" if j["at_bound"] else ""))
        if gel.get("redchi", math.inf) > REDCHI_OK:
            why = (f"the cell model misses the curve (chi2_red = {gel.get('redchi'):.3g} > "
                   f"{REDCHI_OK:g}), so a free amplitude may absorb the misfit")
        elif (beyond := _validity.outside(gel)):
            why = (f"{beyond}: outside the cell model's validated range, so its amplitude is "
                   "not read")
    if ok:
        return ParamResult("sigma_c", s, "C/m^2", "fitted", ds, model=label)
    reason = (f"{absent_reason or 'no Stage I'}; the Stage II/III fit with the double layer free "
              f"does not determine it either: {why}")
    return ParamResult("sigma_c", None, "C/m^2", "not_determinable", reason=reason, model=label)


def _stage3_noise_scale(d, f, noise, s3_start, window: int = 21):
    """Per-point noise factor (>= 1): the local scatter of the data over the baseline noise.
    The separation carries the deflection's noise, so where the force rises at a slope ``s``
    its noise is ``noise (1 + s/k)`` (``k`` the cantilever: 4-8x in a steep Stage III).
    Measured, without a spring constant (a separation-force file has none), as the rms of the
    residuals about a running quadratic (Savitzky-Golay, ``window`` points, its own residual
    deficit corrected) averaged over the same window; Stage III, when found, gets one factor
    (the robust rms of its points about a quadratic)."""
    from scipy.signal import savgol_filter
    n = d.size
    if n < 2 * window:
        return None
    order = np.argsort(d)
    fs = f[order]
    r = fs - savgol_filter(fs, window, 2)
    r2 = np.convolve(r * r, np.ones(window) / window, mode="same") / (1.0 - 3.0 / window)
    local = np.empty(n)
    local[order] = np.sqrt(r2) / noise
    scale = np.maximum(1.0, local)
    if s3_start is not None:
        sel = d > -float(s3_start)
        if sel.sum() >= 10:
            x = d[sel]
            rr = f[sel] - np.polyval(np.polyfit(x - x.mean(), f[sel], 2), x - x.mean())
            sd = 1.4826 * float(np.median(np.abs(rr - np.median(rr))))
            scale = np.where(sel, max(1.0, sd / noise), scale)
    return scale


def fe_cell_model(model: CellModel, **fe_kw):
    """The full FE model with the same parameters as ``model`` (``--refine fe``): the sphere
    scene at the cell model's bath, tip and envelope constants (coarse mesh, 20 steps)."""
    from .surrogate_cell import fe_forward
    kw = dict(mesh="coarse", steps=20, wall_limit=600.0, **fe_kw)
    base = {k: v for k, v in model.base.items() if k in ("t_e", "nu", "chi", "z0", "C0",
                                                         "c0", "R_t", "half_angle")}

    memo = {}

    def forward(params, depth):
        """One FE run per (parameters, depths): the fit asks again for the curve at its
        optimum; a memo spares those repeats (each is a full FE run)."""
        depth = np.asarray(depth, dtype=float)
        key = (tuple(sorted((k, float(v)) for k, v in params.items())), depth.tobytes())
        if key not in memo:
            memo[key] = fe_forward({**base, **params}, depth, **kw)
        return memo[key]
    return forward


def _refine(res, d, f, model, *, warnings, max_nfev, forward=None, **kw):
    """Polish ``res`` with the full FE (refine.refine_stage23); ``models["refine"]`` holds the
    change of every parameter; the reported parameters stay the surrogate fit's."""
    from .refine import refine_stage23
    fwd = forward or fe_cell_model(model)
    try:
        ref = refine_stage23(d, f, res, fwd, max_nfev=max_nfev, surrogate=model, **kw)
    except AfmcellError as err:
        warnings.append(f"--refine fe failed: {err}")
        return res
    res.models["refine"] = dict(ref.models["refine"], forward="full FE (sphere scene, coarse "
                                "mesh, 20 steps)", refined_best={n: ref.best[n] for n in NAMES})
    return res
