"""One curve in, one :class:`~afmcell.fitting.results.FitResult` out: the whole `afmcell fit` job.

``fit_curve(curve, settings)``: preprocess (afmcell.preprocess.run_pipeline), segment into
Stages I/II/III (afmcell.preprocess.segment), re-reference the separation to the detected
contact, fit the double-layer force on Stage I (afmcell.fitting.stage1), a classic contact
model on Stage II (optional), Stages II/III for ``t_c``, ``N``, ``p``, ``E_e`` (the FE envelope
table in series with the analytic gel capsule, afmcell.fitting._stage23_fit), and assemble
the JSON contract.

``fit_file(path, settings, **overrides)``: one FitResult per curve of the file, streamed (a
map file yields one per pixel). ``overrides`` go to the reader (spring constant, sensitivity,
tip radius, half-angle, medium, ...); settings' own ``spring_constant``/``sensitivity``/
``tip_radius``/``half_angle`` are passed to the reader too.

Coordinates: every separation in the result (stages, curves) is measured from the *detected*
contact (I -> II boundary = 0); ``parameters.contact_point`` is that contact in the curve's
tip-position coordinate (``height + deflection``), so a boundary's tip position is
``contact_point + separation``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import AfmcellError, InputError
from ..io.curve import Curve
from ..physics import double_layer as dl
from ..params import PARAMS
from ..preprocess.segment import Segmentation, SegmentOptions, segment
from .results import CurveData, FitResult, ParamResult, StageResult, versions
from .settings import FitSettings
from .stage1 import fit_stage1
from . import _model_contact, _prep, _stage23_fit


def _stage_results(seg: Segmentation, x_c: float) -> tuple:
    out = []
    for s in seg.stages:
        if s.present:
            out.append(StageResult(name=s.name, present=True, start=s.start.value - x_c,
                                   end=s.end.value - x_c, start_stderr=s.start.stderr,
                                   end_stderr=s.end.stderr))
        else:
            out.append(StageResult(name=s.name, present=False, reason=s.reason))
    return tuple(out)


def _shift_stages(stages, dx, e_c):
    """Re-reference the stages to a contact moved by ``dx``; the contact's error is ``e_c``."""
    out = []
    for s in stages:
        if s.present:       # the I -> II boundary is the (refined) contact itself: 0
            s = StageResult(name=s.name, present=True,
                            start=0.0 if s.name == "II" else s.start - dx,
                            end=0.0 if s.name == "I" else s.end - dx,
                            start_stderr=e_c if s.name == "II" else s.start_stderr,
                            end_stderr=e_c if s.name == "I" else s.end_stderr)
        out.append(s)
    return tuple(out)


def _fit_contact(dx, e_c, x_c, contact_point, stages, curves, model):
    """The Stage II/III fit's contact as the reference: its model depth is the measured depth
    + ``dx``, so the contact lies ``dx`` farther out (error ``e_c``). Returns the moved
    ``x_c``, ``contact_point``, the stages and curves relative to it, and its ParamResult."""
    curves = {k: CurveData(tuple(map(float, np.asarray(v.x) - dx)), v.y, v.x_unit, v.y_unit,
                           v.label) for k, v in curves.items()}
    cp = contact_point + dx
    return (x_c + dx, cp, _shift_stages(stages, dx, e_c), curves,
            ParamResult("contact_point", cp, "m", "fitted", e_c, model=model))


def _tag_contact(stages, method):
    """Record how the contact (I -> II boundary: end of I, start of II) was found."""
    from dataclasses import replace
    out = []
    for s in stages:
        if s.present and s.name == "II":
            s = replace(s, start_method=method)
        elif s.present and s.name == "I":
            s = replace(s, end_method=method)
        out.append(s)
    return tuple(out)


def _refine_stage1_start(stages, fit1, noise, threshold):
    """Stage I start from the Stage I fit (baseline fitted jointly): F_dl(h) = threshold*noise.

    ``h = lambda ln(F0 / (threshold noise))``, the noise re-estimated from the fit's residuals
    (``noise sqrt(chi2_red)``; the baseline estimate can carry a trend); its error from the error of ``F0`` (which scales
    with ``sigma_c``) and, with lambda free, of lambda (correlation ignored).
    """
    if fit1.status != "fitted" or not fit1.force_at_contact:
        return stages
    F0, lam = abs(fit1.force_at_contact), fit1.lambda_D
    if fit1.redchi and fit1.redchi > 0:    # the residual scale of the fit: a better noise
        noise = noise * math.sqrt(fit1.redchi)
    ratio = F0 / (threshold * noise)
    if ratio <= 1:
        return stages
    h1 = lam * math.log(ratio)
    rel = (fit1.sigma_c_stderr or 0.0) / abs(fit1.sigma_c)
    e = math.hypot(lam * rel, (fit1.lambda_D_stderr or 0.0) * math.log(ratio))
    out = []
    for s in stages:
        if s.name == "I" and s.present:
            s = StageResult(name="I", present=True, start=h1, end=s.end, start_stderr=e,
                            end_stderr=s.end_stderr)
        out.append(s)
    return tuple(out)


def _joint_stage1(stages, gel, noise, threshold, e_c):
    """Stage I from the joint fit's double layer: from where its force falls to
    ``threshold * noise`` (``h = lambda ln(A / (threshold noise))``) to the contact."""
    j = gel["double_layer_joint"]
    a, lam = j["force_at_contact"], j["decay_length"]
    ratio = a / (threshold * noise)
    h1 = lam * math.log(ratio) if ratio > 1 else 0.0
    e1 = math.hypot(lam * j["stderr"] / a, e_c)
    return tuple(StageResult("I", True, h1, 0.0, e1, e_c) if s.name == "I" else s
                 for s in stages)


def _downsample(x, y, n_max):
    n = len(x)
    if n <= n_max:
        return tuple(map(float, x)), tuple(map(float, y))
    idx = np.unique(np.linspace(0, n - 1, n_max).round().astype(int))
    return tuple(map(float, x[idx])), tuple(map(float, y[idx]))


def _debye(settings: FitSettings, curve: Curve) -> tuple[float, str]:
    md = curve.metadata
    if settings.debye_length or settings.ionic_strength or settings.medium:
        return dl.resolve_debye_length(debye_length_m=settings.debye_length,
                                       ionic_strength=settings.ionic_strength,
                                       medium=settings.medium)
    lam, src = dl.resolve_debye_length(debye_length_m=md.debye_length,
                                       ionic_strength=md.ionic_strength, medium=md.medium)
    return lam, (src if src.startswith("default") else "file metadata: " + src)


def fit_curve(curve: Curve, settings: FitSettings | None = None) -> FitResult:
    """Fit one curve (see the module docstring). Raises afmcell errors for unusable input."""
    st = settings or FitSettings()
    md = curve.metadata
    warnings: list[str] = []
    prep = _prep.preprocess(curve, st)
    x, F, noise = prep.separation, prep.force, prep.noise_rms
    lam, lam_src = _debye(st, curve)
    opts = SegmentOptions(threshold=st.threshold, resolvable=st.resolvable,
                          slope_window=st.slope_window, stage1_window=st.stage1_window,
                          debye_length=None if st.lambda_free else lam)
    seg = segment(x, F, noise, options=opts)
    x_c, e_c = seg.contact.value, seg.contact.stderr
    stages = _stage_results(seg, x_c)
    R_t = st.tip_radius or md.tip_radius or PARAMS["R_t"].default
    alpha = st.half_angle or md.half_angle or PARAMS["half_angle"].default

    # --- contact: double layer (Stage I fit), capsule model, or onset of force
    method = "double-layer" if seg.contact_resolved else "force-threshold"
    mc, mc_reason = _model_contact.run(prep, seg, st, curve, R_t, alpha)
    if mc is not None and mc.status == "fitted":
        stages = _shift_stages(stages, mc.x_c - x_c, mc.x_c_stderr)
        x_c, e_c, method = mc.x_c, mc.x_c_stderr, "model"
        s2, s3 = next(s for s in stages if s.name == "II"), next(s for s in stages
                                                                 if s.name == "III")
        if not s2.present and s3.present:   # the onset lay in Stage III: Stage II restored
            stages = tuple(StageResult("II", True, 0.0, s3.start, e_c, s3.start_stderr)
                           if s.name == "II" else s for s in stages)
        warnings.append(_model_contact.warning(mc))
    elif not seg.contact_resolved:
        warnings.append("contact not resolved from the force: taken as the onset of "
                        "measurable force (a soft capsule may be touched earlier); "
                        f"model-based contact not used: {mc_reason}")
    xr = x - x_c
    contact_point = prep.contact_reference + x_c

    # --- Stage I
    s1 = seg.stage("I")
    absent = None
    if not s1.present:
        ref = PARAMS["sigma_c"].default
        f_ref = _stage23_fit.reference_force_at_contact(st, lam, R_t, alpha)
        absent = (f"{s1.reason or 'no Stage I'}; with lambda_D = {lam * 1e9:.3g} nm "
                  f"({lam_src}) the {st.model} force at contact for sigma_c = {ref:g} C/m^2 "
                  f"would be {abs(f_ref) * 1e12:.3g} pN against a noise of {noise * 1e12:.3g} pN")
    joint = bool(s1.present and st.stage1_contact == "joint")
    if s1.present:
        if st.stage1_max_distance:
            h_max = st.stage1_max_distance
        elif st.stage1_baseline == "none":
            h_max = min(10 * lam, (s1.start.value - x_c) + 3 * lam)
        else:       # the residual baseline is fitted jointly: use the whole free approach
            h_max = np.inf
        # joint contact: include the plateau after contact (the segmentation's fit window)
        h_lo = 0.0
        if joint and seg.stage1_fit.get("window"):
            h_lo = min(0.0, float(seg.stage1_fit["window"][1]) - x_c)
        sel = (xr >= h_lo) & (xr <= h_max)
    else:
        sel = np.zeros_like(xr, dtype=bool)
    kw1 = dict(model=st.model, lambda_D=lam, lambda_free=st.lambda_free, sigma_t=st.sigma_t,
               R_t=R_t, eps_r=st.eps_r, half_angle=alpha, contact_stderr=e_c,
               sampling_step=seg.step, resolvable=st.resolvable, absent_reason=absent,
               baseline=st.stage1_baseline)
    fit1 = fit_stage1(xr[sel], F[sel], noise, contact_free=joint,
                      contact_range=max(5 * e_c, 10 * seg.step), **kw1)
    if joint and fit1.status == "failed":      # fall back: contact fixed at the segmentation's
        warnings.append(f"joint Stage I/contact fit failed ({fit1.reason}); contact fixed")
        sel &= xr >= 0
        fit1 = fit_stage1(xr[sel], F[sel], noise, **kw1)
    elif joint and fit1.status == "fitted":   # the joint fit refines the contact
        dx = fit1.contact_shift
        x_c, e_c = x_c + dx, fit1.contact_shift_stderr
        xr = xr - dx
        contact_point += dx
        stages = _shift_stages(stages, dx, e_c)
    stages = _tag_contact(_refine_stage1_start(stages, fit1, noise, st.threshold), method)
    params = {}
    mname = f"stage1:{st.model}"
    if fit1.status == "fitted":
        params["sigma_c"] = ParamResult("sigma_c", fit1.sigma_c, "C/m^2", "fitted",
                                        fit1.sigma_c_stderr, model=mname)
        warnings.extend(fit1.warnings)
    else:
        params["sigma_c"] = ParamResult("sigma_c", None, "C/m^2", fit1.status,
                                        reason=fit1.reason, model=mname)
    if st.lambda_free and fit1.status == "fitted":
        params["lambda_D"] = ParamResult("lambda_D", fit1.lambda_D, "m", "fitted",
                                         fit1.lambda_D_stderr, model=mname)
    else:
        params["lambda_D"] = ParamResult("lambda_D", lam, "m", "fixed", reason=None,
                                         model=f"fixed ({lam_src})")
    params["contact_point"] = ParamResult(
        "contact_point", contact_point, "m", "fitted", e_c,
        model=("joint Stage I/contact fit" if joint and fit1.status == "fitted"
               else "capsule-model fit (model-based contact)" if method == "model"
               else seg.contact.method))
    params["t_c"] = _model_contact.t_c_param(mc, mc_reason)
    if seg.stage3_slope is not None:
        params["k_III"] = ParamResult("k_III", seg.stage3_slope, "N/m", "fitted",
                                      seg.stage3_slope_stderr,
                                      model="Stage III slope (line through its deeper half)")
    models = {"stage1": fit1.models_entry()}
    models["stage1"]["debye_length_source"] = lam_src
    curves = {}
    xa, ya = _downsample(xr, F, st.max_curve_points)
    curves["approach"] = CurveData(xa, ya, label="processed approach")
    if fit1.status == "fitted":
        hx, hy = _downsample(np.asarray(fit1.h), np.asarray(fit1.model_force),
                             st.max_curve_points)
        curves["stage1_fit"] = CurveData(hx, hy, label=f"Stage I {st.model} fit")

    # --- classic contact fit on Stage II
    cfit = _prep.contact_fit(prep, seg, st, contact_point=contact_point, R_t=R_t,
                             half_angle=alpha)
    params.update(cfit["params"])
    if cfit.get("model"):
        models["contact"] = cfit["model"]
    if cfit.get("curve") is not None:
        curves["contact_fit"] = cfit["curve"]
    warnings.extend(cfit.get("warnings", []))
    correlations = dict(fit1.correlations)
    correlations.update(cfit.get("correlations", {}))

    # --- Stages II/III: t_c, N, p, E_e (docs/inversion.md)
    p23, m23, c23, r23, w23 = _stage23_fit.run(curve=curve, settings=st, stages=stages, xr=xr,
                                               F=F, noise=noise, R_t=R_t, half_angle=alpha,
                                               fit1=fit1, contact=(method, e_c),
                                               debye_length=lam, sampling_step=seg.step)
    if "gel" not in m23 and params["t_c"].status == "fitted":
        p23.pop("t_c", None)        # no Stage II/III fit ran: the model-based contact's t_c
    params.update(p23)
    models.update(m23)
    curves.update({k: CurveData(*_downsample(np.asarray(v.x), np.asarray(v.y),
                                             st.max_curve_points), label=v.label)
                   for k, v in c23.items()})
    correlations.update(r23)
    warnings.extend(w23)
    js = _stage23_fit.joint_sigma_c(m23.get("gel", {}), model=st.model, R_t=R_t,
                                    half_angle=alpha, sigma_t=st.sigma_t, eps_r=st.eps_r,
                                    absent_reason=params["sigma_c"].reason)
    if js is not None:
        params["sigma_c"] = js
    if js is not None and js.status == "fitted":
        # the double layer's end marks the contact: the fit's contact (its model depth is the
        # measured depth + dx, so it lies dx farther out) becomes the reference
        cs = m23["gel"]["contact_shift"]
        dx, e_c = float(cs["value"]), float(cs["stderr"])
        method = "double-layer-joint"
        x_c, contact_point, stages, curves, params["contact_point"] = _fit_contact(
            dx, e_c, x_c, contact_point, stages, curves,
            "Stage II/III fit with the double layer free (its end marks the contact)")
        stages = _tag_contact(_joint_stage1(stages, m23["gel"], noise, st.threshold, e_c),
                              method)
        warnings.append("Stage I was not segmented (its double-layer tail merges with Stage "
                        "II); the Stage II/III fit with the double layer free resolves it and "
                        "the contact: sigma_c and the contact point are from that fit")

    cs = (m23.get("gel") or {}).get("contact_shift")
    unresolved = method == "force-threshold" or (method == "model" and not mc.precise)
    if unresolved and cs and params["t_c"].status == "fitted" and cs["stderr"] > 0:
        # no measurement placed the contact, but the Stage II/III fit did: its t_c is
        # determined, and with it where the capsule begins (model depth = depth + dx). The
        # onset of force lies tens of nm after that (a soft capsule's first nm push back
        # below the noise), so the fit's contact is the one reported, with its error
        dx, e_c = float(cs["value"]), float(cs["stderr"])
        method = "stage23-fit"
        x_c, contact_point, stages, curves, params["contact_point"] = _fit_contact(
            dx, e_c, x_c, contact_point, stages, curves,
            "Stage II/III fit (the fitted capsule places the contact)")
        stages = _tag_contact(stages, method)
        side = "before" if dx >= 0 else "after"     # dx < 0: the force's onset is not the capsule's
        warnings.append(f"the contact is not resolved by a measurement: the Stage II/III fit "
                        f"places it {abs(dx) * 1e9:.3g} nm {side} the onset of measurable force "
                        f"(+- {e_c * 1e9:.2g} nm, from the fitted capsule: it carries the "
                        "cell model's error)")
    resolved = method != "force-threshold" and (method != "model" or mc.precise)
    quality = {"noise_rms": noise, "contact_resolved": resolved,
               "contact_method": method, "contact_stderr": e_c,
               "segmentation_contact_stderr": seg.contact.stderr,
               "segmentation_contact": seg.contact.value - x_c,
               "segmentation_contact_resolved": seg.contact_resolved,
               "model_contact": _model_contact.summary(mc, mc_reason, x_c),
               "sampling_step": seg.step, "n_approach": int(len(x)),
               "segmentation_notes": list(seg.notes), **prep.quality}
    inp = {"path": md.source_path, "sha256": md.sha256, "index": md.index, "format": md.format,
           "deflection_signal_unit": md.deflection_signal_unit}
    return FitResult(input=inp, versions=versions(), settings=st.to_dict(), stages=stages,
                     parameters=params, correlations=correlations, models=models,
                     curves=curves, preprocessing=tuple(prep.log), quality=quality,
                     warnings=tuple(dict.fromkeys(warnings)), seed=st.seed)


def reader_overrides(settings: FitSettings, overrides: dict) -> dict:
    ov = {"spring_constant": settings.spring_constant, "sensitivity": settings.sensitivity,
          "tip_radius": settings.tip_radius, "half_angle": settings.half_angle}
    ov = {k: v for k, v in ov.items() if v is not None}
    ov.update({k: v for k, v in overrides.items() if v is not None})
    return ov


def fit_file(path, settings: FitSettings | None = None, **overrides) -> Iterator[FitResult]:
    """One FitResult per curve in ``path`` (streamed). Raises afmcell errors for bad input."""
    from ..io.readers import iter_curves
    st = settings or FitSettings()
    n = 0
    for curve in iter_curves(Path(path), **reader_overrides(st, overrides)):
        n += 1
        yield fit_curve(curve, st)
    if n == 0:
        raise InputError(f"{path}: no curves in the file")
