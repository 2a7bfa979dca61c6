"""Identifiability: which fitted parameters the data determine, and what they determine instead.

From the covariance of a fit (and, if computed, the profile likelihoods of
:mod:`afmcell.fitting.profile`) each parameter is flagged when

- ``high_correlation``: ``|r| > corr_threshold`` with another free parameter (default 0.95),
- ``large_stderr``: relative standard error above its limit (:func:`rel_stderr_limit`: 0.5,
  tighter for ``p`` and ``E_e``, :data:`REL_STDERR_MAX`; for a parameter fitted as
  ``log10 x`` the relative error is ``ln(10) * stderr``),
- ``flat_profile`` / ``one_sided_profile``: its profile stays below the threshold up to a bound,
- ``no_covariance``: the fit could not estimate the covariance (singular Jacobian).

``high_correlation`` alone does not block (correlated parameters can both be precise; an
exact degeneracy also shows as a huge error in the regularised covariance); any other flag
does: the parameter gets the JSON contract's status ``not_determinable`` with a ``reason``
that says why in physical terms when known (``p`` and ``E_e`` from one Stage III slope,
``N`` with a Stage II force within the noise) and names the option that fixes it
(``--fix E_e=115MPa``). For a group of correlated parameters, :func:`best_combination`
gives the combination that *is* determined (the covariance's stiffest direction, as a
product of powers when the parameters are fitted in log) with its relative error;
:func:`propagate` gives a derived quantity (e.g. the Stage III stiffness) with its error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..errors import AfmcellError
from ..params import PARAMS
from ..units import format_quantity
from .results import ParamResult

LN10 = math.log(10.0)
#: flags that make a parameter not determinable; ``high_correlation`` alone is a warning (two
#: strongly correlated parameters can both be precise), it names the partner in the reason
BLOCKING = ("large_stderr", "flat_profile", "one_sided_profile", "no_covariance")

#: physical reasons for pairs that are known not to separate
PAIR_REASONS = {frozenset({"p", "E_e"}): "p and E_e are not separable from one Stage III slope"}
#: physical reasons for single parameters that are poorly determined
SINGLE_REASONS = {"N": "the Stage II force is within the noise, so N is not determined",
                  "t_c": "the start of the steep rise (Stage II -> III) is not resolved"}


#: the relative standard error above which a parameter is not reported as determined
DEFAULT_REL_STDERR_MAX = 0.5
#: tighter limits where the tool claims a precision (issue 6: ``p`` and ``E_e`` to a median
#: error under 10 %; docs/inversion_history.md, session 7, on 330 FE-made curves). ``p``: only where
#: its stated error could deliver that (median |error| = 0.67 stderr for honest errors: 15 %);
#: no ``p`` there has one below 30 %, and the 19 that 50 % let through had median errors of
#: 8 % (box 1) and 40 % (high N). ``E_e``: 25 %, where its errors are still 4-9 % (median) and
#: its intervals cover (15 % would withhold 1 in 6 with no gain in either)
REL_STDERR_MAX = {"p": 0.15, "E_e": 0.25}


def rel_stderr_limit(name: str, rel_stderr_max=None) -> float:
    """The limit on ``name``'s relative standard error: ``rel_stderr_max`` a mapping (name ->
    limit, others from :data:`REL_STDERR_MAX` / the default), a number (the loosest limit for
    every parameter: the per-parameter limits only tighten it) or None (the defaults)."""
    own = REL_STDERR_MAX.get(name, DEFAULT_REL_STDERR_MAX)
    if isinstance(rel_stderr_max, Mapping):
        return float(rel_stderr_max.get(name, own))
    return own if rel_stderr_max is None else min(float(rel_stderr_max), own)


def fix_hint(name: str) -> str:
    """``--fix E_e=115MPa``: the option that fixes ``name`` at its documented default."""
    pdef = PARAMS.get(name)
    if pdef is None or pdef.default is None:
        return f"--fix {name}=VALUE"
    return f"--fix {name}={format_quantity(pdef.default, pdef.unit).replace(' ', '')}"


@dataclass(frozen=True)
class Verdict:
    name: str
    determinable: bool
    flags: tuple = ()
    partners: tuple = ()                 # names it is strongly correlated with
    reason: str | None = None
    relative_stderr: float | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "determinable": self.determinable, "flags": list(self.flags),
                "partners": list(self.partners), "reason": self.reason,
                "relative_stderr": self.relative_stderr}


def jacobian(fun: Callable, x, *, rel_step: float = 1e-6, lower=None, upper=None) -> np.ndarray:
    """Jacobian ``d fun / d x`` (``(n_residuals, n_params)``) by central differences, one-sided
    where a step would leave ``[lower, upper]`` (a model defined only inside a box)."""
    x = np.asarray(x, dtype=float)
    lo = np.full(x.shape, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(x.shape, np.inf) if upper is None else np.asarray(upper, dtype=float)
    f0 = None
    cols = []
    for i in range(x.size):
        h = rel_step * max(abs(x[i]), 1.0)
        xp, xm = x.copy(), x.copy()
        xp[i] = min(x[i] + h, hi[i])
        xm[i] = max(x[i] - h, lo[i])
        if xp[i] == x[i] or xm[i] == x[i]:
            if f0 is None:
                f0 = np.asarray(fun(x), dtype=float)
            fa = f0 if xm[i] == x[i] else np.asarray(fun(xm), dtype=float)
            fb = f0 if xp[i] == x[i] else np.asarray(fun(xp), dtype=float)
        else:
            fa, fb = np.asarray(fun(xm), dtype=float), np.asarray(fun(xp), dtype=float)
        cols.append((fb - fa) / (xp[i] - xm[i]))
    return np.column_stack(cols)


def covariance_from_jacobian(J, *, rcond: float = 1e-13) -> np.ndarray:
    """Covariance ``(J^T J)^-1`` of weighted residuals, regularised so that a (near) null
    direction of the information matrix gets a huge, not a garbage, variance: the correlation
    of the parameters along it then tends to +-1 and their errors blow up, as they should."""
    J = np.asarray(J, dtype=float)
    F = J.T @ J
    w, V = np.linalg.eigh(F)
    floor = max(float(w.max()), 1e-300) * rcond
    return (V / np.maximum(w, floor)) @ V.T


def noise_only_variance_factors(J, share) -> np.ndarray:
    """Per coordinate, the variance of a weighted least-squares estimate under the noise alone
    over the variance its weights state: ``diag(A B A) / diag(A)``, ``A = (J^T J)^-1`` (the
    sandwich), ``B = J^T diag(share) J``. ``J``: the Jacobian of residuals weighted by ``sig``,
    the noise and a model error in quadrature; ``share``: ``(noise / sig)^2`` per residual row
    (1 for a prior row). In (0, 1], 1 where ``sig`` is the noise alone: with ``share <= 1``,
    ``B <= A^-1`` so ``A B A <= A``. A model error that is then carried as its own term is
    not counted twice. Where it cannot be formed (a non-finite ``share`` or Jacobian, a null
    variance) the factor is 1: the weights' error stands."""
    J = np.asarray(J, dtype=float)
    share = np.asarray(share, dtype=float)
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(share))):
        return np.ones(J.shape[1])
    A = covariance_from_jacobian(J)
    sand = A @ (J.T @ (J * share[:, None])) @ A
    a = np.diag(A)
    ok = (a > 0) & np.isfinite(np.diag(sand))
    return np.where(ok, np.clip(np.diag(sand) / np.where(ok, a, 1.0), 0.0, 1.0), 1.0)


def extra_derivative(resid, q, name: str, x: float, h: float, *, log: bool = False):
    """Central difference of the residuals ``resid(q, extra)`` in a physical value ``name``
    given through ``extra``, about ``x`` (in ``ln x`` where ``log``), step ``h``."""
    up, down = (x * math.exp(h), x * math.exp(-h)) if log else (x + h, x - h)
    return (np.asarray(resid(q, {name: up})) - np.asarray(resid(q, {name: down}))) / (2.0 * h)


def marginal_covariance(J, resid_q, qv, free, systematic):
    """``(cov_q, report)``: the covariance in ``q`` of the free parameters ``free`` (at ``qv``,
    Jacobian ``J`` of the residuals ``resid_q(q, extra=None)``), with each
    ``systematic`` nuisance ``s`` marginalised: ``{name: sigma}`` a relative scale (at 1, or
    at 0 for a ``*_tilt``), or ``{name: {"sigma_ln": s, "at": value}}`` a physical parameter
    held at ``value`` whose logarithm has the prior error ``s`` (a parameter the data do not
    determine, held at a reference value). The Jacobian gets the column ``dr/ds`` (central
    difference, step 1e-3) and a prior row ``1/sigma``, and the free block of the inverse is
    kept. ``report``: per nuisance its prior and the error the data leave it (below
    ``sigma`` where the curve itself constrains it)."""
    if not systematic:
        return covariance_from_jacobian(J), {}
    names = list(systematic)
    base = dict(zip(free, qv))
    h = 1e-3
    cols, sigmas, held = [], [], {}
    for n in names:
        spec = systematic[n]
        if isinstance(spec, Mapping):          # a held physical parameter, in its logarithm
            held[n] = {"held_at": float(spec["at"]), "scale": "ln"}
            cols.append(extra_derivative(resid_q, base, n, held[n]["held_at"], h, log=True))
            sigmas.append(float(spec["sigma_ln"]))
        else:                                  # a relative scale at 1, or a tilt at 0
            cols.append(extra_derivative(resid_q, base, n, 0.0 if n.endswith("_tilt")
                                         else 1.0, h))
            sigmas.append(float(spec))
    k, m = J.shape[1], len(names)
    Ja = np.zeros((J.shape[0] + m, k + m))
    Ja[:J.shape[0], :k] = J
    for j, col in enumerate(cols):
        Ja[:J.shape[0], k + j] = col
        Ja[J.shape[0] + j, k + j] = 1.0 / sigmas[j]
    cov = covariance_from_jacobian(Ja)
    report = {n: {"prior_sigma": sigmas[j],
                  "posterior_sigma": float(math.sqrt(max(cov[k + j, k + j], 0.0))),
                  **held.get(n, {})}
              for j, n in enumerate(names)}
    return cov[:k, :k], report


def usable_covariance(cov) -> bool:
    if cov is None:
        return False
    cov = np.asarray(cov, dtype=float)
    return bool(np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0))


def correlation_matrix(cov) -> np.ndarray:
    cov = np.asarray(cov, dtype=float)
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return cov / np.outer(d, d)


def relative_stderr(value: float, stderr: float | None, log: bool) -> float | None:
    if stderr is None or not np.isfinite(stderr):
        return None
    if log:
        return LN10 * float(stderr)
    return abs(float(stderr) / value) if value != 0 else math.inf


def assess(names, values, stderrs, cov, *, log=(), corr_threshold: float = 0.95,
           rel_stderr_max=None, profiles: Mapping | None = None,
           fixable: Mapping | None = None, combos: Mapping | None = None) -> dict:
    """One :class:`Verdict` per name; see the module docstring.

    ``names`` are the physical names (``values``/``stderrs``/``cov`` in fitted coordinates,
    log10 for those in ``log``); ``rel_stderr_max``: see :func:`rel_stderr_limit`;
    ``profiles``: name -> ProfileInterval; ``fixable``: name ->
    hint text (default :func:`fix_hint`); ``combos``: frozenset of names -> text of the
    determined combination, appended to the reason.
    """
    names = list(names)
    log = set(log)
    profiles = dict(profiles or {})
    combos = dict(combos or {})
    hint = (lambda n: (fixable or {}).get(n) or fix_hint(n))
    corr = correlation_matrix(cov) if usable_covariance(cov) else None
    out = {}
    for i, n in enumerate(names):
        flags, partners = [], []
        rse = relative_stderr(values[i], stderrs[i], n in log)
        lim = rel_stderr_limit(n, rel_stderr_max)
        if corr is None:
            flags.append("no_covariance")
        else:
            for j, m in enumerate(names):
                if j != i and abs(corr[i, j]) > corr_threshold:
                    partners.append(m)
            if partners:
                flags.append("high_correlation")
        if rse is None:
            if "no_covariance" not in flags:
                flags.append("no_covariance")
        elif rse > lim:
            flags.append("large_stderr")
        prof = profiles.get(n)
        if prof is not None:
            if prof.flat:
                flags.append("flat_profile")
            elif prof.lower_open or prof.upper_open:
                flags.append("one_sided_profile")
        blocking = [f for f in flags if f in BLOCKING]
        reason = None
        if blocking:
            reason = _reason(n, flags, partners, rse, lim, corr, names, prof, hint, combos)
        out[n] = Verdict(n, not blocking, tuple(flags), tuple(partners), reason, rse)
    return out


def _reason(n, flags, partners, rse, rse_max, corr, names, prof, hint, combos):
    parts = []
    if partners and ("large_stderr" in flags or "flat_profile" in flags
                     or "one_sided_profile" in flags):
        m = partners[0]
        r = corr[names.index(n), names.index(m)]
        key = frozenset({n, m})
        why = PAIR_REASONS.get(key, f"{n} and {m} are not separately determined")
        parts.append(f"{why} (correlation {r:+.3f})")
        if "large_stderr" in flags:
            parts.append(_precision(n, rse, rse_max))
        combo = next((t for k, t in combos.items() if n in k), None)
        if combo:
            parts.append(f"the data determine {combo}")
        opts = " or ".join(hint(x) for x in sorted([m, n], key=_fix_preference))
        parts.append(f"fix one with {opts}")
        return "; ".join(parts)
    if n in SINGLE_REASONS and ("large_stderr" in flags or "flat_profile" in flags
                                or "one_sided_profile" in flags):
        parts.append(SINGLE_REASONS[n])
    if "large_stderr" in flags:
        parts.append(_precision(n, rse, rse_max))
    if "no_covariance" in flags:
        parts.append("the covariance could not be estimated (singular or flat chi-square)")
    if prof is not None and prof.flat:
        parts.append(f"its profile likelihood is flat over [{_q(n, prof.lower)}, "
                     f"{_q(n, prof.upper)}]")
    elif prof is not None and (prof.lower_open or prof.upper_open):
        side = "upper" if prof.lower_open else "lower"
        lim = prof.upper if prof.lower_open else prof.lower
        parts.append(f"only a one-sided 68 % limit is determined: {n} "
                     f"{'<' if side == 'upper' else '>'} {_q(n, lim)}")
    parts.append(f"fix it with {hint(n)}")
    return "; ".join(parts)


def _precision(n, rse, rse_max):
    return (f"its relative standard error {100 * rse:.0f} % exceeds the {100 * rse_max:.0f} % "
            f"to which {n} is reported")


def _q(name: str, value: float) -> str:
    pdef = PARAMS.get(name)
    return format_quantity(value, pdef.unit) if pdef is not None else f"{value:g}"


def _fix_preference(name: str):
    """Order of fix hints: the parameter most often known independently first."""
    order = ("E_e", "p", "t_c", "N")
    return (order.index(name) if name in order else len(order), name)


def best_combination(names, values, cov, *, log: bool = True) -> dict:
    """The best-determined combination of a group of parameters.

    The eigenvector ``v`` of the group's covariance with the smallest eigenvalue ``s^2``
    (scaled so that its largest component is 1). In log10 coordinates it is the product
    ``prod x_i^v_i``, determined to the relative error ``ln(10) s``; the worst direction
    (largest eigenvalue) is reported too.
    """
    cov = np.asarray(cov, dtype=float)
    w, V = np.linalg.eigh(cov)
    v = V[:, 0]
    v = v / v[np.argmax(np.abs(v))]
    t = float(np.dot(v, values))
    s = math.sqrt(max(w[0], 0.0))
    worst = V[:, -1] / V[np.argmax(np.abs(V[:, -1])), -1]
    if log:
        expr = " * ".join(f"{n}^{c:.3g}" for n, c in zip(names, v) if abs(c) > 1e-3)
        return {"expression": expr, "exponents": dict(zip(names, map(float, v))),
                "log10_value": t, "value": 10.0 ** t, "relative_stderr": LN10 * s,
                "worst_direction": dict(zip(names, map(float, worst))),
                "worst_relative_stderr": LN10 * math.sqrt(max(w[-1], 0.0))}
    expr = " + ".join(f"{c:.3g}*{n}" for n, c in zip(names, v) if abs(c) > 1e-3)
    return {"expression": expr, "coefficients": dict(zip(names, map(float, v))), "value": t,
            "stderr": s, "worst_direction": dict(zip(names, map(float, worst)))}


def propagate(func: Callable, x, cov, *, rel_step: float = 1e-6) -> tuple[float, float]:
    """Value and standard error of ``func(x)`` by the delta method (central differences).

    Where a step leaves the model's range (``func`` raises an afmcell error, e.g. past the
    envelope table's turgor strain at an optimum on that limit), the difference is one-sided
    on the other side; if both sides fail, the error is raised."""
    x = np.asarray(x, dtype=float)
    f0 = float(func(x))
    g = np.empty_like(x)

    def at(z):
        try:
            return float(func(z)), None
        except AfmcellError as err:
            return None, err
    for i in range(x.size):
        h = rel_step * max(abs(x[i]), 1.0)
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        (fp, err), (fm, _) = at(xp), at(xm)
        if fp is not None and fm is not None:
            g[i] = (fp - fm) / (2 * h)
        elif fp is not None or fm is not None:
            g[i] = (fp - f0) / h if fp is not None else (f0 - fm) / h
        else:
            raise err                     # both sides outside the model's range
    var = float(g @ np.asarray(cov, dtype=float) @ g)
    return f0, math.sqrt(max(var, 0.0))


def to_param_result(name: str, value: float, stderr: float | None, unit: str,
                    verdict: Verdict | None, *, model: str | None = None) -> ParamResult:
    """ParamResult with the status the verdict gives: ``fitted`` or ``not_determinable``
    (value and stderr withheld: never reported as precise)."""
    if verdict is not None and not verdict.determinable:
        return ParamResult(name, None, unit, "not_determinable", None, verdict.reason, model)
    return ParamResult(name, value, unit, "fitted", stderr, None, model)


def stage3_stiffness(model, physical, qbest, free, d, cov_q):
    """Slope [N/m] of the fitted curve over the data beyond ``t_c``, with its error."""
    best = physical(qbest)
    sel = d + float(best.get("dx", 0.0)) > best["t_c"]      # beyond t_c in the model's depth
    if sel.sum() < 3:
        return None
    ds = d[sel]

    def slope(z):
        y = np.asarray(model(physical(dict(zip(free, z))), ds), dtype=float)
        return np.polyfit(ds, y, 1)[0]
    z0 = np.array([qbest[n] for n in free])
    val, se = propagate(slope, z0, cov_q, rel_step=1e-5)
    return {"value": val, "stderr": se, "unit": "N/m", "depth_range": [float(ds.min()),
                                                                      float(ds.max())]}
