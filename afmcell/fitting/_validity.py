"""Where the composed cell model is validated against the full FE: the verdicts of the Stage
II/III fit (fitting/_stage23_fit.py) on a fitted cell outside that range. ``nd(name,
reason)`` makes the not-determinable result."""
from __future__ import annotations

import math

from ..errors import AfmcellError
from .cell_model import turgor_strain

#: the composed cell model is validated against full capsule-on-envelope FE runs up to this
#: stiffening of the wall by the bonded capsule, K_II (docs/highn_coupling.md, 15 runs at N
#: 1.4e25-4.8e26: Stage III within 2-5 % median up to K_II 2.84; 11-12 % at 4.5-4.7, 52 % at
#: 6.9; Stage II's worst point 12-47 % from 4.5 on): a fit beyond it reports no t_c, N, p, E_e
K_II_VALID = 3.0
#: and up to this turgor strain s = p R/(E_e t_e) (docs/inversion.md, session 11): the 76
#: stored runs of the recovery boxes have s <= 0.10 (Stage II/III within 2.3 % median in
#: every run); 19 runs with E_e 5-50 MPa: within 3.4 % at s <= 0.15 with K_II <= 3, but 3 of
#: the 4 at s 0.16-0.22 are 9-14 % off in Stage III. A fit beyond it reports no t_c, N, p, E_e
S_VALID = 0.15


def wall_validity(params, model, best, gel, warnings, correlations=None, *, nd):
    """``t_c``, ``N``, ``p``, ``E_e`` not determinable where the fitted cell's capsule
    stiffens the wall beyond :data:`K_II_VALID` within two of its standard errors (the cell
    model is not validated there: it would report a thick, stiff capsule's own rise as the
    envelope's, confidently wrong); ``K_II``'s error from the fit's (``identifiability``
    relative errors, ``correlations``: ``"a|b"``), linearised in the logarithms and capped
    at 100 %. ``gel["wall"]`` records ``K_II`` and its error, ``K_III`` and the gel's
    small-strain modulus."""
    try:
        w = model.wall(best)
        k2, se = w["K_II"], _wall_stderr(model, best, w["K_II"], gel, correlations or {})
    except AfmcellError:
        return params
    gel["wall"] = {"K_II": k2, "K_II_stderr": se, "K_III": w["K_III"],
                   "K_II_valid_max": K_II_VALID, "E_c": w.get("E_c"), "E_c_unit": "Pa"}
    if not _beyond_wall(k2, se):
        return params
    e_c = f" (gel modulus {w['E_c'] / 1e6:.3g} MPa)" if w.get("E_c") else ""
    head = f"the fitted capsule{e_c}, bonded on the envelope, stiffens the wall "
    tail = (" (beyond, 10-50 % off: docs/highn_coupling.md), so the fit does not determine "
            "t_c, N, p or E_e of a capsule this dense and thick")
    if k2 > K_II_VALID:
        why = (f"{head}{k2:.3g}x; the cell model is validated against the full FE only up to "
               f"{K_II_VALID:g}x{tail}")
    else:
        why = (f"{head}{k2:.3g} +- {se:.2g}x, within two standard errors of the {K_II_VALID:g}x "
               f"to which the cell model is validated against the full FE{tail}")
    return _not_determined(params, why, nd, warnings)


def strain_validity(params, model, best, gel, warnings, *, nd):
    """``t_c``, ``N``, ``p``, ``E_e`` not determinable where the fitted turgor strain
    ``s = p R/(E_e t_e)`` exceeds :data:`S_VALID` (the composed cell model is not validated
    against the full FE there); ``gel["turgor_strain"]`` records it."""
    try:
        s = turgor_strain({**model.base, **best})
    except (TypeError, ValueError, ZeroDivisionError):
        return params
    gel["turgor_strain"] = {"value": s, "valid_max": S_VALID,
                            "definition": "p R / (E_e t_e) at the fit's optimum"}
    if not _beyond_strain(s):
        return params
    fixed = [n for n in ("p", "E_e") if params.get(n) is not None and params[n].status == "fixed"]
    why = (f"the fitted turgor strain p R/(E_e t_e) = {s:.3g} exceeds the {S_VALID:g} to which "
           "the cell model is validated against the full FE (at 0.16-0.22 three of four FE "
           "runs are 9-14 % off in Stage III: docs/inversion.md), so the fit does not "
           "determine t_c, N, p or E_e" + (f" ({' and '.join(fixed)} fixed: the strain follows "
                                           "from the value given)" if fixed else
                                           "; a known E_e or p (--fix) may place it lower"))
    return _not_determined(params, why, nd, warnings)


def _beyond_wall(k2: float, se: float) -> bool:
    """The wall rule: ``K_II`` beyond :data:`K_II_VALID` within two standard errors."""
    return k2 + 2.0 * se > K_II_VALID


def _beyond_strain(s: float) -> bool:
    """The strain rule: the turgor strain beyond :data:`S_VALID`."""
    return s > S_VALID


def _not_determined(params, why, nd, warnings):
    """Every parameter but a fixed one not determinable, for ``why`` (also a warning)."""
    warnings.append(why)
    return {n: (p if p.status == "fixed" else nd(n, why)) for n, p in params.items()}


def _wall_stderr(model, best, k2, gel, correlations) -> float:
    """``K_II``'s standard error from the fitted parameters' (see :func:`_wall_validity`)."""
    ident = gel.get("identifiability", {})
    names = [n for n in ("t_c", "N", "p", "E_e") if n in best and best[n] and
             ident.get(n, {}).get("relative_stderr") is not None]
    g, s = [], []
    for n in names:
        h = 1e-3
        g.append((model.wall({**best, n: best[n] * (1 + h)})["K_II"] - k2) / h)
        s.append(min(float(ident[n]["relative_stderr"]), 1.0))
    var = 0.0
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            rho = 1.0 if i == j else float(correlations.get(f"{a}|{b}",
                                                            correlations.get(f"{b}|{a}", 0.0)))
            var += g[i] * g[j] * s[i] * s[j] * rho
    return math.sqrt(max(var, 0.0))


def outside(gel: dict) -> str | None:
    """Why the Stage II/III fit's cell (its ``models.gel`` entry) lies outside the validated
    model, from what :func:`wall_validity` and :func:`strain_validity` recorded; ``None``
    inside it."""
    w, s = gel.get("wall") or {}, gel.get("turgor_strain") or {}
    k2, se = w.get("K_II"), w.get("K_II_stderr") or 0.0
    if k2 is not None and _beyond_wall(k2, se):
        return (f"the fitted capsule stiffens the wall {k2:.3g} +- {se:.2g}x, not within the "
                f"validated {K_II_VALID:g}x")
    if s.get("value") is not None and _beyond_strain(s["value"]):
        return (f"the fitted turgor strain {s['value']:.3g} exceeds the validated "
                f"{S_VALID:g}")
    return None
