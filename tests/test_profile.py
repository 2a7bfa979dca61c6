"""Profile-likelihood intervals on problems with known answers."""
import lmfit
import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.fitting.profile import profile_all, profile_interval

SIGMA = 0.1


def _line_data(seed=0, n=40):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n)
    return x, 0.5 + 2.0 * x + SIGMA * rng.standard_normal(n)


def _res_line(p, x, y):
    return (y - (p["a"] + p["b"] * x)) / SIGMA


def _fit(fcn, params, *args, method="leastsq"):
    mini = lmfit.Minimizer(fcn, params, fcn_args=args, scale_covar=False)
    return mini, mini.minimize(method=method)


def test_linear_model_profile_equals_stderr():
    x, y = _line_data()
    p = lmfit.Parameters()
    p.add("a", 0.0)
    p.add("b", 1.0)
    mini, res = _fit(_res_line, p, x, y)
    for n in ("a", "b"):
        pi = profile_interval(mini, n, result=res)
        se = res.params[n].stderr
        assert pi.status == "ok" and not pi.improved
        assert pi.upper - res.params[n].value == pytest.approx(se, rel=1e-3)
        assert res.params[n].value - pi.lower == pytest.approx(se, rel=1e-3)
        assert pi.half_width == pytest.approx(se, rel=1e-3)
    # 95 %: threshold 3.84 -> 1.96 stderr
    pi = profile_interval(mini, "b", result=res, threshold=3.8415)
    assert pi.half_width == pytest.approx(1.96 * res.params["b"].stderr, rel=2e-3)


def test_nonlinear_profile_close_to_stderr_and_model_result_path():
    rng = np.random.default_rng(3)
    x = np.linspace(0, 3, 60)
    y = 2.0 * np.exp(-x / 0.8) + 0.02 * rng.standard_normal(x.size)
    model = lmfit.Model(lambda x, A, tau: A * np.exp(-x / tau))
    mr = model.fit(y, x=x, A=1.0, tau=1.0, weights=np.full(x.size, 1 / 0.02), scale_covar=False)
    out = profile_all(mr)
    for n in ("A", "tau"):
        se = mr.params[n].stderr
        assert out[n].status == "ok"
        assert out[n].half_width == pytest.approx(se, rel=0.1)
        assert out[n].lower < mr.params[n].value < out[n].upper


def _res_product(p, x, y):
    return (y - p["a"] * p["b"] * x) / SIGMA


def test_degenerate_product_has_flat_profiles():
    x = np.linspace(0, 1, 30)
    y = 1.0 * x + SIGMA * np.random.default_rng(1).standard_normal(x.size)
    p = lmfit.Parameters()
    p.add("a", 2.0, min=0.1, max=10.0)
    p.add("b", 0.7, min=0.1, max=10.0)
    mini, res = _fit(_res_product, p, x, y, method="least_squares")
    pi = profile_interval(mini, "a", result=res)
    assert pi.flat and pi.status == "flat"
    assert pi.lower == pytest.approx(0.1) and pi.upper == pytest.approx(10.0)
    assert max(pi.dchi2) < 1.0


def _res_slope(p, x, y):
    return (y - (p["c"] + p["A"] * x)) / SIGMA


def test_parameter_at_its_bound_gives_a_one_sided_interval():
    x = np.linspace(0, 1, 30)
    y = 1.0 + 0.0 * x + SIGMA * np.random.default_rng(5).standard_normal(x.size)
    p = lmfit.Parameters()
    p.add("c", 0.5)
    p.add("A", 0.3, min=0.0, max=5.0)
    mini, res = _fit(_res_slope, p, x, y, method="least_squares")
    pi = profile_interval(mini, "A", result=res, step=0.02)
    assert pi.lower_open and not pi.upper_open and pi.status == "one_sided"
    assert pi.lower == 0.0 and 0.0 < pi.upper < 1.0


def test_bad_requests():
    x, y = _line_data()
    p = lmfit.Parameters()
    p.add("a", 0.0)
    p.add("b", 1.0, vary=False)
    mini, res = _fit(_res_line, p, x, y)
    with pytest.raises(ParameterError):
        profile_interval(mini, "b", result=res)
    with pytest.raises(ParameterError):
        profile_interval(mini, "zz", result=res)
    pi = profile_interval(mini, "a", result=res)       # no other free parameter: direct chi2
    assert pi.status == "ok" and pi.half_width == pytest.approx(res.params["a"].stderr, rel=1e-3)


def test_p_model_error_is_the_least_squares_ratio_of_the_residual_derivatives():
    """Residuals linear in ln E_e and ln p (``r = a ln E_e + b ln p + c``): the change of ln p
    that reproduces a change of ln E_e is (a.b)/(b.b) of it, so p carries that ratio times
    E_E_MODEL_REL_ERROR (in log10) in quadrature with its own error; a p that the residuals do
    not depend on leaves the error as it was."""
    import math
    from afmcell.fitting.valley import E_E_MODEL_REL_ERROR, P_MODEL_REL_ERROR, p_model_error
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=50), rng.normal(size=50), rng.normal(size=50)
    best = {"E_e": 1e8, "p": 5e4}

    def resid(q, extra):
        x = {**best, **extra}
        return a * math.log(x["E_e"]) + b * math.log(x["p"]) + c
    se, entry = p_model_error(resid, {}, best, 0.01)
    ratio = float(a @ b) / float(b @ b)
    assert entry["ratio_dlnp_dlnE_e"] == pytest.approx(ratio, rel=1e-6)
    extra = max(abs(ratio) * E_E_MODEL_REL_ERROR, P_MODEL_REL_ERROR) / math.log(10)
    assert se == pytest.approx(math.hypot(0.01, extra), rel=1e-6)
    # a p that Stage III depends on 3x more strongly than on E_e: the measured floor decides
    big = p_model_error(lambda q, extra: (a * math.log({**best, **extra}["E_e"])
                                          + 3 * a * math.log({**best, **extra}["p"])), {}, best, 0.0)
    assert big[1]["ratio_dlnp_dlnE_e"] == pytest.approx(1 / 3, rel=1e-6)
    assert big[0] == pytest.approx(P_MODEL_REL_ERROR / math.log(10), rel=1e-9)
    flat = p_model_error(lambda q, extra: a * math.log({**best, **extra}["E_e"]), {}, best, 0.01)
    assert flat == (0.01, None)
