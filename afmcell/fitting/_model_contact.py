"""Glue of the fit pipeline to the model-based contact (private; docs/segmentation.md).

``run(prep, seg, settings, curve, R_t, half_angle)`` decides whether the model-based contact
applies (contact not resolved by a Stage I fit, Stage III present, the bath known so that the
capsule material follows from the gel model), runs
:func:`afmcell.fitting.contact_model.fit_model_contact` and returns ``(ModelContact | None,
reason)``. ``t_c_param`` turns the result into the ``t_c`` parameter, ``summary`` into the
``quality`` entry.
"""

from __future__ import annotations

from ..errors import AfmcellError
from ..params import medium as get_medium
from .contact_model import ModelContact, capsule_family, fit_model_contact
from .results import ParamResult

T_C_MODEL = ("capsule-model contact fit (the model_contact_family's capsule at Table 1's N "
             "in series with an envelope spring: capsule-fe, the FE capsule table, by default; "
             "capsule-winkler, the analytic stand-in)")


def _capsule_winkler(med, R_t, half_angle):
    return capsule_family(med.c0, R_t=R_t, half_angle=half_angle, medium=med.name)


# Plug-in point: name -> factory(medium, R_t, half_angle) -> family (an object with
# make(t_c=, k_e=) -> ContactModel, scaled(factor), describe(), name). The FE surrogate of
# issue 6 registers itself here and is chosen with the setting ``model_contact_family``.
def _capsule_fe(med, R_t, half_angle):
    from .cell_model import CapsuleFEFamily
    return CapsuleFEFamily(med.c0, R_t, half_angle, source=f"FE capsule table, {med.name}, "
                           "Table 1 N")


FAMILIES = {"capsule-winkler": _capsule_winkler, "capsule-fe": _capsule_fe}


def register_family(name: str, factory) -> None:
    FAMILIES[name] = factory


def _bath(settings, curve):
    name = settings.medium or curve.metadata.medium
    if not name:
        return None, ("the bath is unknown (give --medium): the capsule model needs its ion "
                      "concentration")
    try:
        return get_medium(name), None
    except AfmcellError as err:
        return None, f"no capsule model for medium {name!r}: {err}"


def run(prep, seg, settings, curve, R_t: float, half_angle: float):
    if not settings.model_contact:
        return None, "model-based contact switched off (model_contact = false)"
    if seg.contact_resolved:
        return None, ("contact resolved by the Stage I fit: the capsule-model fit is not run "
                      "(the FE-surrogate fit of issue 6 will give t_c on every curve)")
    if not seg.stage("III").present or seg.stage3_slope is None:
        return None, ("no Stage III: the model-based contact needs the envelope response to "
                      "anchor the capsule")
    med, why = _bath(settings, curve)
    if med is None:
        return None, why
    factory = FAMILIES.get(settings.model_contact_family)
    if factory is None:
        return None, (f"unknown model_contact_family {settings.model_contact_family!r}; "
                      f"known: {', '.join(FAMILIES)}")
    try:
        fam = factory(med, R_t, half_angle)
    except AfmcellError as err:
        return None, f"capsule model unavailable: {err}"
    try:
        mc = fit_model_contact(prep.separation, prep.force, prep.noise_rms, family=fam,
                               x3=seg.stage("III").start.value, k3=seg.stage3_slope,
                               x_on=seg.contact.value,
                               max_stderr=settings.model_contact_max_stderr,
                               spring_constant=curve.metadata.spring_constant)
    except AfmcellError as err:
        return None, f"the capsule-model contact fit failed: {err}"
    return mc, mc.reason


def t_c_param(mc: ModelContact | None, reason: str | None) -> ParamResult:
    if mc is not None and mc.status == "fitted" and mc.t_c_stderr is not None:
        fam = mc.family.get("family", "capsule-winkler")
        model = T_C_MODEL if fam == "capsule-winkler" else f"model-based contact fit ({fam})"
        return ParamResult("t_c", mc.t_c, "m", "fitted", mc.t_c_stderr, model=model)
    why = reason or (mc.reason if mc is not None else "no model-based capsule fit")
    return ParamResult("t_c", None, "m", "not_determinable",
                       reason=f"no model-based capsule fit: {why}", model=T_C_MODEL)


def warning(mc: ModelContact) -> str:
    fam = mc.family
    sens = [v for v in mc.sensitivity.values() if v is not None]
    s = (f"; {max(abs(v) for v in sens) * 1e9:.2g} nm if E_c is off by 20-25 %" if sens else "")
    return (f"contact located by the capsule-model fit (not by the force alone): "
            f"+- {mc.x_c_stderr * 1e9:.2g} nm from the data{s}; it assumes the capsule "
            f"material of the gel model (E_c = {fam.get('E_c', float('nan')):.4g} Pa, lambda0 = "
            f"{fam.get('lambda0', float('nan')):.4g}: {fam.get('source', '')})"
            + ("" if mc.precise else f"; low precision, not claimed as resolved ({mc.reason})"))


def summary(mc: ModelContact | None, reason: str | None, x_ref: float) -> dict:
    """The ``quality.model_contact`` entry; separations relative to ``x_ref`` (the contact
    the result reports), so that they read in the result's own axis."""
    if mc is None:
        return {"status": "not_run", "reason": reason}
    d = mc.to_dict()
    for k in ("x_c",):
        if d.get(k) is not None:
            d[k] = d[k] - x_ref
    if d.get("x_c_interval"):
        d["x_c_interval"] = [None if v is None else v - x_ref for v in d["x_c_interval"]]
    if d.get("window"):
        d["window"] = [v - x_ref for v in d["window"]]
    d["profile"] = [[a - x_ref, b] for a, b in d["profile"]]
    d["unit"] = "m (separation from the reported contact), N/m for k_e, N for offset"
    return d
