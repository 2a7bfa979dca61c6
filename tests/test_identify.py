"""Identifiability verdicts, determined combinations and the JSON-contract statuses."""
import math

import lmfit
import numpy as np
import pytest

from afmcell.fitting import identify as ident
from afmcell.fitting.profile import profile_interval

SIGMA = 0.05


def _fit(fcn, params, x, y):
    mini = lmfit.Minimizer(fcn, params, fcn_args=(x, y), scale_covar=False)
    return mini, mini.minimize(method="least_squares")


def _names_vals(res):
    names = [n for n, p in res.params.items() if p.vary]
    return names, [res.params[n].value for n in names], [res.params[n].stderr for n in names]


def test_well_posed_fit_is_determinable():
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 50)
    y = 0.5 + 2.0 * x + SIGMA * rng.standard_normal(x.size)
    p = lmfit.Parameters()
    p.add("a", 0.0)
    p.add("b", 1.0)
    mini, res = _fit(lambda p, x, y: (y - p["a"] - p["b"] * x) / SIGMA, p, x, y)
    names, vals, ses = _names_vals(res)
    v = ident.assess(names, vals, ses, res.covar,
                     profiles={n: profile_interval(mini, n, result=res) for n in names})
    assert all(x.determinable for x in v.values()), v
    r = ident.to_param_result("b", vals[1], ses[1], "", v["b"])
    assert r.status == "fitted" and r.stderr == pytest.approx(ses[1])


def _res_prod(p, x, y):
    return (y - 10 ** p["lg_p"] * 10 ** p["lg_E_e"] * x) / SIGMA


@pytest.mark.filterwarnings("ignore:invalid value encountered in sqrt")
def test_degenerate_product_flagged_with_reason_and_combination():
    # y = p * E_e * x: a caricature of one Stage III slope fixing one combination of p and E_e
    rng = np.random.default_rng(2)
    x = np.linspace(0, 1, 40)
    y = 3.0 * x + SIGMA * rng.standard_normal(x.size)
    p = lmfit.Parameters()
    p.add("lg_p", 0.3, min=-2, max=2)
    p.add("lg_E_e", 0.1, min=-3, max=3)
    mini, res = _fit(_res_prod, p, x, y)
    names, vals, ses = ["p", "E_e"], [res.params["lg_p"].value, res.params["lg_E_e"].value], \
        [res.params["lg_p"].stderr, res.params["lg_E_e"].stderr]
    # lmfit's covariance of an exactly degenerate fit is garbage (or missing): flagged as such
    assert not ident.assess(names, vals, ses, res.covar, log=names)["p"].determinable
    # the regularised covariance from the Jacobian says what is and is not determined
    J = ident.jacobian(lambda t: _res_prod({"lg_p": t[0], "lg_E_e": t[1]}, x, y), vals)
    cov = ident.covariance_from_jacobian(J)
    ses = list(np.sqrt(np.diag(cov)))
    combo = ident.best_combination(names, vals, cov, log=True)
    assert combo["exponents"]["p"] == pytest.approx(1.0, abs=1e-3)
    assert combo["exponents"]["E_e"] == pytest.approx(1.0, abs=1e-3)
    assert combo["value"] == pytest.approx(3.0, rel=0.05)          # p * E_e is determined
    assert combo["relative_stderr"] < 0.05
    prof = profile_interval(mini, "lg_p", result=res)
    assert prof.flat
    v = ident.assess(names, vals, ses, cov, log=names, profiles={"p": prof},
                     combos={frozenset(names): f"{combo['expression']} = {combo['value']:.3g}"})
    for n in names:
        assert not v[n].determinable
        assert "high_correlation" in v[n].flags
    assert "p and E_e are not separable from one Stage III slope" in v["p"].reason
    assert "--fix E_e=115MPa" in v["p"].reason and "--fix p=80kPa" in v["p"].reason
    assert "p^1 * E_e^1" in v["E_e"].reason
    assert "flat_profile" in v["p"].flags
    r = ident.to_param_result("p", 10 ** vals[0], None, "Pa", v["p"])
    assert r.status == "not_determinable" and r.value is None and "--fix" in r.reason
    assert r.to_dict()["reason"].startswith("p and E_e")


def test_n_within_noise_gets_the_physical_reason():
    v = ident.assess(["N", "t_c"], [23.0, 3e-7], [0.6, 1e-9], np.diag([0.36, 1e-18]), log=["N"])
    assert not v["N"].determinable and v["t_c"].determinable
    assert v["N"].relative_stderr == pytest.approx(math.log(10) * 0.6)
    assert "Stage II force is within the noise" in v["N"].reason
    assert "--fix N=2.6e+23m^-3" in v["N"].reason


def test_correlation_threshold_and_unknown_pair():
    cov = np.array([[1.0, 0.97], [0.97, 1.0]]) * 1e-4
    v = ident.assess(["a", "b"], [1.0, 2.0], [0.01, 0.01], cov, corr_threshold=0.98)
    assert all(x.determinable for x in v.values())
    v = ident.assess(["a", "b"], [1.0, 2.0], [0.01, 0.01], cov, corr_threshold=0.95)
    assert v["a"].partners == ("b",) and "high_correlation" in v["a"].flags
    assert v["a"].determinable               # correlated but precise: a warning, not a verdict
    cov = np.array([[1.0, 0.97], [0.97, 1.0]])
    v = ident.assess(["a", "b"], [1.0, 2.0], [1.0, 1.0], cov, corr_threshold=0.95)
    assert not v["a"].determinable
    assert "a and b are not separately determined" in v["a"].reason
    assert "--fix a=VALUE" in v["a"].reason


def test_propagate_delta_method():
    x = np.array([2.0, 3.0])
    cov = np.diag([0.01, 0.04])
    val, se = ident.propagate(lambda z: z[0] * z[1], x, cov)
    assert val == pytest.approx(6.0)
    assert se == pytest.approx(math.sqrt(9 * 0.01 + 4 * 0.04), rel=1e-6)


def test_fix_hints_parse_back_to_the_defaults():
    from afmcell.params import PARAMS
    from afmcell.units import parse_quantity
    for n in ("E_e", "p", "N", "t_c"):
        opt, val = ident.fix_hint(n).split(" ")[1].split("=")
        assert opt == n
        assert parse_quantity(val, PARAMS[n].unit) == pytest.approx(PARAMS[n].default)


def test_propagate_steps_one_sided_at_the_edge_of_the_model():
    """At an optimum on the model's limit (session 5: the envelope table's turgor strain)
    one side of the central difference is outside: the derivative is taken on the other."""
    from afmcell.errors import ParameterError
    from afmcell.fitting.identify import propagate

    def f(z):
        if z[0] > 1.0:
            raise ParameterError("outside the table")
        return 3.0 * z[0] + z[1] ** 2
    val, se = propagate(f, [1.0, 2.0], np.diag([0.01, 0.04]), rel_step=1e-6)
    assert val == pytest.approx(7.0)
    assert se == pytest.approx(np.sqrt(9 * 0.01 + 16 * 0.04), rel=1e-4)

    def g(z):
        raise ParameterError("nowhere")
    with pytest.raises(ParameterError):
        propagate(lambda z: 1.0 if z[0] == 0.5 else g(z), [0.5], np.eye(1))


def test_noise_only_variance_factors_are_the_weighted_estimates_scatter():
    """A straight line whose weights hold a model error of 20 % of the signal in quadrature
    with the noise (as the Stage II/III fit's do): over 6000 noise draws (noise alone) the
    weighted least-squares slope scatters by the sandwich's factor times the variance the
    weights state (0.20 here), not by that variance (factor 1) nor by the optimal
    noise-weighted estimate's (a factor 0.070); with the noise alone in the weights the
    factor is 1."""
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 1.0, 60)
    y = 2.0 + 40.0 * x                                # the signal; noise 1
    sig = np.sqrt(1.0 + (0.2 * y) ** 2)
    X = np.column_stack([np.ones_like(x), x])
    J = X / sig[:, None]                              # the weighted residuals' Jacobian
    fac = ident.noise_only_variance_factors(J, 1.0 / sig ** 2)
    stated = np.diag(ident.covariance_from_jacobian(J))
    draws = y + rng.standard_normal((6000, x.size))
    est = np.linalg.lstsq(J, (draws / sig).T, rcond=None)[0]       # weighted LS, each draw
    measured = est.var(axis=1, ddof=1) / stated
    assert fac == pytest.approx(measured, rel=0.08)
    assert 0.15 < fac[1] < 0.25                       # far from 1 and from the optimal
    optimal = np.diag(np.linalg.inv(X.T @ X)) / stated
    assert not np.allclose(optimal, measured, rtol=0.3)
    assert ident.noise_only_variance_factors(X, np.ones(x.size)) == pytest.approx([1.0, 1.0])
    bad = (1.0 / sig ** 2).copy()
    bad[3] = np.nan                                   # a non-finite model force: no factor
    assert list(ident.noise_only_variance_factors(J, bad)) == [1.0, 1.0]
