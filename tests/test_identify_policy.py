"""The determinability policy for ``p`` and ``E_e`` (issue 6, acceptance 1;
docs/inversion_history.md, session 7): a value is reported only at the precision the tool
claims for it, and ``E_e``'s interval along a curved ``p``-``E_e`` valley is a profile, not
the Jacobian's linear marginal.

``toy_valley`` is a test model, not physics: a Stage III spring whose slope is the sum
``a E_e + b p`` (one slope: ``E_e`` and ``p`` trade off along a valley that is curved in the
fit's log coordinates and ends where ``p`` reaches its bound: ``E_e <= k / a``) and a weak
curvature from ``p`` alone that separates them a little. With ``t_c`` and ``N`` fixed the force
is linear in ``p`` at a given ``E_e``, so the exact profile of ``E_e`` is a closed form.
"""
import functools
import math

import numpy as np
import pytest

from afmcell.fitting import identify, stage23

T_C, N_C = 300e-9, 5e23
TRUE = {"t_c": T_C, "N": N_C, "p": 80e3, "E_e": 115e6}
A_E, B_P = 2.6e-10, 3.75e-7


def _ramp(d):
    w = 0.033 * T_C
    return w * np.logaddexp(0.0, (d - T_C) / w)


def _parts(d, eps):
    """Force = base + E_e * gE + p * gp (t_c and N at their true values)."""
    ramp = _ramp(d)
    base = 20e-12 * (N_C / 1e23) ** 1.2 * (d / T_C) ** 2
    return base, A_E * ramp, B_P * ramp + eps * 3.75 * ramp ** 2


def toy_valley(params, d, eps=0.02):
    base, ge, gp = _parts(d, eps)
    return base + params["E_e"] * ge + params["p"] * gp


def _data(seed, noise, eps, n=200):
    rng = np.random.default_rng(seed)
    d = np.linspace(1e-9, T_C + 100e-9, n)
    return d, toy_valley(TRUE, d, eps) + noise * rng.standard_normal(n)


def _exact_profile(d, f, noise, eps, box_p=stage23.DEFAULT_BOX["p"]):
    """Delta chi^2 of E_e's profile on a dense log grid: at each E_e the best p is linear least
    squares clipped to the box (a convex one-dimensional problem: clipping is exact)."""
    base, ge, gp = _parts(d, eps)
    grid = np.logspace(math.log10(5e6), math.log10(5e8), 20001)
    y = (f[None, :] - base[None, :] - grid[:, None] * ge[None, :]) / noise
    g = gp / noise
    p = np.clip(y @ g / (g @ g), box_p[0], box_p[1])
    chi2 = np.sum((y - p[:, None] * g[None, :]) ** 2, axis=1)
    return grid, chi2 - chi2.min()


def _crossings(grid, dchi, thr=1.0):
    i = int(np.argmin(dchi))
    lo = np.interp(thr, dchi[:i + 1][::-1], grid[:i + 1][::-1])
    hi = np.interp(thr, dchi[i:], grid[i:])
    return lo, hi


def test_p_is_reported_only_at_its_precision():
    """30 % relative error on p: reported before (limit 0.5 for all), not determinable now,
    with the precision and the fixing option in the reason; N keeps its 0.5."""
    names, se = ["N", "p", "E_e"], np.array([0.30, 0.30, 0.05]) / identify.LN10
    corr = np.array([[1.0, 0.2, 0.1], [0.2, 1.0, -0.5], [0.1, -0.5, 1.0]])
    cov = corr * np.outer(se, se)
    vals = [math.log10(1e24), math.log10(80e3), math.log10(115e6)]
    v = identify.assess(names, vals, list(se), cov, log=names, rel_stderr_max=0.5)
    assert identify.REL_STDERR_MAX["p"] < 0.30
    assert v["N"].determinable and v["E_e"].determinable
    assert not v["p"].determinable and v["p"].flags == ("large_stderr",)
    lim = round(100 * identify.REL_STDERR_MAX["p"])
    assert f"30 % exceeds the {lim} % to which p is reported" in v["p"].reason
    assert "--fix p=80kPa" in v["p"].reason
    old = identify.assess(names, vals, list(se), cov, log=names, rel_stderr_max={"p": 0.5})
    assert old["p"].determinable                       # the old policy
    # strongly correlated with E_e: the pair's reason, the precision, both fixing options
    corr[1, 2] = corr[2, 1] = -0.98
    v = identify.assess(names, vals, list(se), corr * np.outer(se, se), log=names)
    r = v["p"].reason
    assert "not separable from one Stage III slope (correlation -0.980)" in r
    assert "to which p is reported" in r and "--fix E_e=115MPa" in r
    pr = identify.to_param_result("p", 80e3, 24e3, "Pa", v["p"])
    assert pr.status == "not_determinable" and pr.value is None and pr.stderr is None


def test_limits_resolve_per_parameter():
    assert identify.rel_stderr_limit("N") == identify.DEFAULT_REL_STDERR_MAX
    assert identify.rel_stderr_limit("p", 0.5) == identify.REL_STDERR_MAX["p"]
    assert identify.rel_stderr_limit("p", 0.1) == 0.1          # a number only tightens
    assert identify.rel_stderr_limit("p", {"p": 0.6}) == 0.6   # a mapping sets it


def test_fitted_p_with_a_large_error_is_flagged_by_the_fit():
    d, f = _data(1, 80e-12, eps=0.1)
    fix = {"t_c": T_C, "N": N_C}
    model = functools.partial(toy_valley, eps=0.1)
    r = stage23.fit_stage23(d, f, model, noise=80e-12, starts=2, seed=0, fix=fix,
                            compare=False)
    rse = r.models["gel"]["identifiability"]["p"]["relative_stderr"]
    assert identify.REL_STDERR_MAX["p"] < rse < 0.5
    pr = r.parameters["p"]
    assert pr.status == "not_determinable" and pr.value is None, pr
    assert f"{100 * rse:.0f} % exceeds" in pr.reason and "--fix E_e=115MPa" in pr.reason
    old = stage23.fit_stage23(d, f, model, noise=80e-12, starts=2, seed=0, fix=fix,
                              compare=False, rel_stderr_max={"p": 0.5, "E_e": 0.5})
    assert old.parameters["p"].status == "fitted"


@pytest.mark.parametrize("seed", [1, 3])
def test_valley_interval_of_E_e_is_the_profile(seed):
    """Where |r(p, E_e)| > 0.99 the E_e interval is the profile's along the valley (here it
    ends where p reaches its bound: a wall at E_e = k / a), within 2 % of the exact
    closed-form profile; its error is the interval's half-width, where the Jacobian's
    linear marginal ran past the wall (14 % and 70 % wider for these two seeds)."""
    noise, eps = 40e-12, 0.02
    d, f = _data(seed, noise, eps)
    r = stage23.fit_stage23(d, f, toy_valley, noise=noise, starts=2, seed=0,
                            fix={"t_c": T_C, "N": N_C}, compare=False)
    assert abs(r.correlations["p|E_e"]) > 0.99
    prof = r.models["gel"]["profiles"]["E_e"]
    assert prof["method"] == "valley" and not (prof["lower_open"] or prof["upper_open"])
    lo, hi = _crossings(*_exact_profile(d, f, noise, eps))
    assert prof["lower"] == pytest.approx(lo, rel=0.02)
    assert prof["upper"] == pytest.approx(hi, rel=0.02)
    best, jac = r.models["gel"]["best"]["E_e"], prof["jacobian_stderr"]
    half = 0.5 * (hi - lo)
    rse = r.models["gel"]["identifiability"]["E_e"]["relative_stderr"]
    assert rse == pytest.approx(half / best, rel=0.03)
    assert jac > 1.1 * half                              # the old, linear one
    assert prof["n_evals"] < 150
    # the value is withheld at this precision (above E_e's limit), never reported as precise
    assert rse > identify.REL_STDERR_MAX["E_e"]
    assert r.parameters["E_e"].status == "not_determinable"


def test_surrogate_model_error_on_E_e_is_added_in_quadrature():
    """With a forward model that has an error (the FE surrogate: model_rel_error > 0), E_e's
    relative error gets the surrogate's own 5 % on E_e in quadrature; a closed form does not."""
    from afmcell.fitting.valley import E_E_MODEL_REL_ERROR
    d, f = _data(4, 10e-12, eps=1.0)
    model = functools.partial(toy_valley, eps=1.0)
    kw = dict(noise=10e-12, starts=2, seed=0, fix={"t_c": T_C, "N": N_C}, compare=False)
    exact = stage23.fit_stage23(d, f, model, **kw)
    sur = stage23.fit_stage23(d, f, model, model_rel_error=1e-9, **kw)
    r0 = exact.models["gel"]["identifiability"]["E_e"]["relative_stderr"]
    r1 = sur.models["gel"]["identifiability"]["E_e"]["relative_stderr"]
    assert exact.models["gel"]["E_e_model_rel_error"] == 0.0
    assert sur.models["gel"]["E_e_model_rel_error"] == E_E_MODEL_REL_ERROR > 0
    assert r1 == pytest.approx(math.hypot(r0, E_E_MODEL_REL_ERROR), rel=0.01)
    assert sur.parameters["E_e"].stderr == pytest.approx(r1 * sur.parameters["E_e"].value,
                                                         rel=1e-6)


@pytest.mark.parametrize("seed", [1, 3])
def test_fit_restarts_from_a_lower_point_of_the_valley(seed):
    """A fit stopped short of the valley's minimum (8 evaluations) is restarted once from the
    lowest point E_e's valley walk found: it ends within 0.01 of the converged fit's
    chi-square, where without the restart it stays 1.6-2.4 above it; a converged fit is not
    restarted."""
    noise, eps = 40e-12, 0.02
    d, f = _data(seed, noise, eps)
    kw = dict(noise=noise, starts=1, seed=0, fix={"t_c": T_C, "N": N_C}, compare=False)
    full = stage23.fit_stage23(d, f, toy_valley, **kw)
    short = stage23.fit_stage23(d, f, toy_valley, max_nfev=8, **kw)
    stuck = stage23.fit_stage23(d, f, toy_valley, max_nfev=8, _restart=False, **kw)
    c_full = full.models["gel"]["chisqr"]
    assert "restarted_from_valley" not in full.models["gel"]
    rs = short.models["gel"]["restarted_from_valley"]
    assert rs["chisqr_before"] == pytest.approx(stuck.models["gel"]["chisqr"])
    assert stuck.models["gel"]["chisqr"] > c_full + 1.0
    assert short.models["gel"]["chisqr"] == pytest.approx(c_full, abs=0.01)
    assert any("restarted there" in w for w in short.warnings)
