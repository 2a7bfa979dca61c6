"""The Stage II/III fit's verdicts on a fitted cell (fitting/_stage23_fit.py; docs/inversion.md,
"When a parameter is not determinable"): a parameter at the bound of the box, ``p`` and ``E_e``
not separated by one Stage III slope, the determined Stage III stiffness named in every such
reason, and the cell model's validated range (fitting/_validity.py) with these verdicts."""
from __future__ import annotations

import math

from ..params import PARAMS
from . import _validity
from .cell_model import CAPSULE_LABEL
from .results import ParamResult
from .box import DEFAULT_BOX, NAMES, at_bound

#: p and E_e count as separated (by the curvature of Stage III, a second feature beside its
#: slope) only when their correlation stays below SEPARATION_CORR and the model fits the
#: curve (chi2_red <= REDCHI_OK: otherwise the "curvature" it reads may be model error)
SEPARATION_CORR = 0.99
REDCHI_OK = 2.0
MODEL = f"Stage II/III fit (envelope: FE table; {CAPSULE_LABEL})"


def _nd(name, reason):
    return ParamResult(name, None, PARAMS[name].unit, "not_determinable", reason=reason,
                       model=MODEL)


def _all_nd(reason, names=NAMES):
    return {n: _nd(n, reason) for n in names}


def _bounds(params, best, priors, fix, model, contact_measured: bool = True):
    """A free parameter whose optimum lies at the bound of the box is not determined (the
    data push it outside the model's range); ``p`` and ``E_e`` compensate each other, so one
    of them at a bound blocks both. That holds too for a bound-hitter already not determined
    for another reason (e.g. E_e at 5 MPa with a large error leaves p to absorb the slope),
    except ``p`` at its lower bound: there the turgor's part of the Stage III stiffness
    vanishes (``g(tau) -> 1``) and the slope fixes ``E_e`` alone. Without a measured contact
    ``t_c`` rests on the Stage II shape that ``N`` scales, so ``N`` at a bound blocks ``t_c``
    too; and ``t_c`` at a bound always blocks ``N``."""
    box = {**DEFAULT_BOX, **{k: (lo, hi, DEFAULT_BOX[k][2]) for k, (lo, hi) in priors.items()}}
    out, hit = dict(params), {}
    for n in NAMES:
        if n in fix or params[n].status == "fixed":
            continue
        lo, hi, scale = box[n]
        v = float(best[n])
        if not at_bound(v, lo, hi, scale):
            continue
        where = (f"{n} = {v:.4g} {PARAMS[n].unit} lies at the bound of the fit box "
                 f"[{lo:g}, {hi:g}] {PARAMS[n].unit}")
        if params[n].status == "not_determinable":
            # a verdict already given (e.g. within the noise) stays; it still blocks its partner
            near_lo = v <= (math.sqrt(lo * hi) if scale == "log" else 0.5 * (lo + hi))
            if n == "E_e" or (n == "p" and not near_lo):
                hit[n] = where
            continue
        hit[n] = where
        out[n] = _nd(n, where + ": the data push it outside the model's range")
    full = {**model.base, **best}
    s_best = float(full["p"]) * float(full["R"]) / (float(full["E_e"]) * float(full["t_e"]))
    if s_best > model.s_max * (1 - 2e-3) and "p" not in fix and "E_e" not in fix:
        hit["p"] = (f"the turgor strain p R/(E_e t_e) = {s_best:.3g} lies at the envelope "
                    f"table's limit {model.s_max:g} (near the inflation limit of the envelope)")
        out["p"] = _nd("p", hit["p"] + ": the data push it outside the model's range")
    for a, b in (("p", "E_e"), ("E_e", "p")):
        if a in hit and out[b].status == "fitted":
            out[b] = _nd(b, f"fitted jointly with {a}, which it compensates: {hit[a]}")
    if "t_c" in hit and out["N"].status == "fitted":
        # the capsule's force scales with N at a given t_c: with t_c pinned at a bound, N
        # is what the pin leaves it (session 12: t_c at 50 nm, N 8.6e24 against 9.5e22)
        out["N"] = _nd("N", f"fitted jointly with t_c, which lies at the bound of the fit box "
                            f"({hit['t_c']}): N is only what that bound leaves it; fix t_c "
                            "with --fix t_c=VALUE (e.g. from imaging)")
    if "N" in hit and not contact_measured and "t_c" not in fix and \
            out["t_c"].status == "fitted":
        out["t_c"] = _nd("t_c", f"the contact is not resolved by a measurement, so t_c rests "
                                f"on the Stage II shape, fitted jointly with N, which lies at the "
                                f"bound of the fit box ({hit['N']}); fix t_c with "
                                "--fix t_c=VALUE (e.g. from imaging) or N with --fix N=VALUE")
    return out


def _wall_validity(params, model, best, gel, warnings, correlations=None):
    """:func:`afmcell.fitting._validity.wall_validity` with this module's verdicts."""
    return _validity.wall_validity(params, model, best, gel, warnings, correlations, nd=_nd)


def _strain_validity(params, model, best, gel, warnings):
    """:func:`afmcell.fitting._validity.strain_validity` with this module's verdicts."""
    return _validity.strain_validity(params, model, best, gel, warnings, nd=_nd)


def _with_stiffness(params, res):
    """Every not-determined ``p``/``E_e`` reason names what the data do determine: the
    Stage III stiffness with its error, and the option that fixes one of them."""
    from .identify import fix_hint
    k3 = res.models["gel"].get("combinations", {}).get("stage3_stiffness")
    out = dict(params)
    for n in ("p", "E_e"):
        p = out[n]
        if p.status != "not_determinable" or "k = " in (p.reason or ""):
            continue
        extra = (f"; the data determine the Stage III stiffness k = {k3['value']:.4g} +- "
                 f"{k3['stderr']:.2g} N/m" if k3 else "")
        hint = "" if "--fix" in p.reason else f"; fix one with {fix_hint('E_e')} or {fix_hint('p')}"
        out[n] = _nd(n, p.reason + extra + hint)
    return out


def _separability(params, res, redchi, warnings):
    """``p`` and ``E_e`` from one Stage III slope: not determinable, with the combination the
    data determine (the stiffest direction, and the Stage III stiffness ``k`` with its error)
    and the options that fix one of them. They count as separated only when both are fitted,
    their correlation stays within SEPARATION_CORR and the model fits the curve
    (chi2_red <= REDCHI_OK)."""
    from .identify import fix_hint
    pp, pe = params.get("p"), params.get("E_e")
    if pp is None or pe is None or "fixed" in (pp.status, pe.status):
        return params
    if "fitted" not in (pp.status, pe.status):
        return params
    r = res.correlations.get("p|E_e")
    both = pp.status == pe.status == "fitted"
    if both and r is not None and abs(r) <= SEPARATION_CORR and redchi <= REDCHI_OK:
        return params
    if not both and redchi <= REDCHI_OK:
        return params           # one of them imprecise, the other determined on its own
    comb = res.models["gel"].get("combinations", {})
    cb, k3 = comb.get("p|E_e"), comb.get("stage3_stiffness")
    det = []
    if cb:
        det.append(f"{cb['expression']} = {cb['value']:.4g} "
                   f"(+-{100 * cb['relative_stderr']:.2g} %)")
    if k3:
        det.append(f"the Stage III stiffness k = {k3['value']:.4g} +- {k3['stderr']:.2g} N/m")
    rtxt = f"correlation {r:.3f}" if r is not None else "no correlation estimate"
    if redchi > REDCHI_OK:
        cause = (f"the model misses the curve (chi2_red = {redchi:.3g} > {REDCHI_OK:g}), so "
                 f"the curvature of Stage III, not its slope, would separate them; {rtxt}")
    else:
        cause = f"{rtxt} beyond {SEPARATION_CORR:g}"
    why = (f"p and E_e are not separable from one Stage III slope ({cause}); the data "
           "determine " + (" and ".join(det) or "one combination")
           + f"; fix one with {fix_hint('E_e')} or {fix_hint('p')}")
    warnings.append(why)
    out = dict(params)
    for n in ("p", "E_e"):
        if out[n].status == "fitted":
            out[n] = _nd(n, why)
    return out
