"""Contact models vs closed-form limits and Sneddon's integrals by quadrature."""
import math

import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.physics import contact as C

E, NU, R = 100e3, 0.5, 40e-9
ALPHA = math.radians(20.0)


def _sphere_slope(R):
    return lambda r: r / math.sqrt(R * R - r * r)


def _capped_slope(R, alpha):
    b = R * math.cos(alpha)
    return lambda r: r / math.sqrt(R * R - r * r) if r < b else 1.0 / math.tan(alpha)


def test_reduced_modulus_and_hertz_closed_form():
    assert C.reduced_modulus(3.0, 0.5) == pytest.approx(4.0)
    d = 10e-9
    assert C.hertz_paraboloid(d, E, R, NU) == pytest.approx(4 / 3 * E / 0.75 * math.sqrt(R) * d**1.5)
    assert C.hertz_paraboloid(-1e-9, E, R) == 0.0


def test_hertz_equals_sneddon_punch_paraboloid():
    for d in (1e-9, 30e-9, 200e-9):
        ref = C.sneddon_punch(d, E, lambda r: r / R, NU, a_max=10 * math.sqrt(R * d))
        assert C.hertz_paraboloid(d, E, R, NU) == pytest.approx(ref, rel=1e-9)


def test_cone_equals_sneddon_punch():
    for d in (5e-9, 500e-9):
        ref = C.sneddon_punch(d, E, lambda r: 1 / math.tan(ALPHA), NU, a_max=10 * d)
        assert C.sneddon_cone(d, E, ALPHA, NU) == pytest.approx(ref, rel=1e-9)


def test_sphere_tends_to_hertz():
    d = R * np.array([1e-12, 1e-8, 1e-4, 1e-3])
    ratio = C.sneddon_sphere(d, E, R, NU) / C.hertz_paraboloid(d, E, R, NU)
    # next order: F_sphere/F_hertz = 1 - d/(10R) + ... ; at d/R=1e-3 the difference is ~1e-4
    assert np.all(np.abs(ratio - 1) < 1e-3)
    assert np.abs(ratio[0] - 1) < 1e-10
    # and it is a real deviation of relative order d/R, not an identical copy of Hertz
    assert 1e-5 < abs(ratio[-1] - 1) < 1e-3


@pytest.mark.parametrize("dR", [1e-3, 0.05, 0.3, 1.0, 3.0])
def test_sphere_matches_sneddon_punch(dR):
    d = dR * R
    ref = C.sneddon_punch(d, E, _sphere_slope(R), NU, a_max=R * (1 - 1e-15))
    assert C.sneddon_sphere(d, E, R, NU) == pytest.approx(ref, rel=1e-7)
    a = C.sphere_contact_radius(d, R)
    assert a < R
    assert a / 2 * math.log((R + a) / (R - a)) == pytest.approx(d, rel=1e-10)


def test_sphere_exact_closed_form_of_theory_md():
    a = 0.7 * R
    d = a / 2 * math.log((R + a) / (R - a))
    F = E / 0.75 / 2 * ((a * a + R * R) * math.log((R + a) / (R - a)) - 2 * a * R)
    assert C.sneddon_sphere(d, E, R, NU) == pytest.approx(F, rel=1e-10)


def test_sphere_deep_indentation_is_finite():
    F = C.sneddon_sphere(np.array([5 * R, 30 * R]), E, R)
    assert np.all(np.isfinite(F)) and F[1] > F[0] > 0


@pytest.mark.parametrize("deg", [10.0, 20.0, 45.0, 70.0])
@pytest.mark.parametrize("dR", [0.01, 0.2, 1.0, 5.0, 40.0])
def test_capped_cone_matches_sneddon_punch(deg, dR):
    alpha = math.radians(deg)
    d = dR * R
    ref = C.sneddon_punch(d, E, _capped_slope(R, alpha), NU, a_max=R + 5 * d * math.tan(alpha))
    assert C.capped_cone(d, E, R, alpha, NU) == pytest.approx(ref, rel=1e-7)


def test_capped_cone_limits():
    small = R * np.array([1e-6, 1e-4])
    rs = C.capped_cone(small, E, R, ALPHA) / C.hertz_paraboloid(small, E, R)
    assert np.all(np.abs(rs - 1) < 1e-3)
    big = R * np.array([1e3, 1e4])
    rb = C.capped_cone(big, E, R, ALPHA) / C.sneddon_cone(big, E, ALPHA)
    assert np.all(np.abs(rb - 1) < 1e-2)
    assert abs(rb[1] - 1) < abs(rb[0] - 1)  # converging to the cone
    # continuous across the sphere/cone junction
    b = R * math.cos(ALPHA)
    d_b = b * math.atanh(math.cos(ALPHA))
    lo, hi = C.capped_cone(np.array([d_b * (1 - 1e-9), d_b * (1 + 1e-9)]), E, R, ALPHA)
    assert hi == pytest.approx(lo, rel=1e-6)


def test_capped_cone_is_vectorised_and_monotone():
    d = np.linspace(-5e-9, 300e-9, 400)
    F = C.capped_cone(d, E, R, ALPHA)
    assert F.shape == d.shape and np.all(F[d <= 0] == 0)
    assert np.all(np.diff(F[d > 0]) > 0)


def test_dimitriadis_correction():
    h, d = 200e-9, 50e-9
    x = math.sqrt(R * d) / h
    bonded = 1 + 1.133 * x + 1.283 * x**2 + 0.769 * x**3 + 0.0975 * x**4
    assert C.dimitriadis_correction(d, R, h) == pytest.approx(bonded, rel=1e-12)
    assert C.hertz_thin_layer(d, E, R, h) == pytest.approx(C.hertz_paraboloid(d, E, R) * bonded)
    free = C.dimitriadis_correction(d, R, h, bonded=False)
    assert 1 < free < bonded
    # thick layer -> Hertz
    assert C.dimitriadis_correction(d, R, 1.0) == pytest.approx(1.0, abs=1e-4)


def test_bad_geometry_raises():
    with pytest.raises(ParameterError):
        C.sneddon_cone(1e-9, E, math.radians(95))
    with pytest.raises(ParameterError):
        C.hertz_paraboloid(1e-9, E, -1e-9)
    with pytest.raises(ParameterError):
        C.reduced_modulus(E, 0.7)


def test_dimitriadis_coefficients_follow_from_alpha_beta():
    """Transcription check: the series 1 - 2a/pi x + 4a^2/pi^2 x^2 - 8/pi^3 (a^3 + 4 pi^2 b/15)
    x^3 + ... of Dimitriadis et al. (2002) with their alpha0, beta0 at nu = 0.5 reproduces
    the published coefficients of x, x^2, x^3 (bonded and not bonded) and of x^4 (not bonded).
    (For the bonded x^4 term the general expression gives -0.0975; the paper's Eq. 12 prints
    +0.0975, which afmcell uses.)"""
    nu = 0.5
    cases = {True: (-(1.2876 - 1.4678 * nu + 1.3442 * nu**2) / (1 - nu),
                    (0.6387 - 1.0277 * nu + 1.5164 * nu**2) / (1 - nu)),
             False: (-0.347 * (3 - 2 * nu) / (1 - nu), 0.056 * (5 - 2 * nu) / (1 - nu))}
    pi = math.pi
    for bonded, (a, b) in cases.items():
        c = [-2 * a / pi, 4 * a * a / pi**2, -8 / pi**3 * (a**3 + 4 * pi**2 * b / 15),
             16 * a / pi**4 * (a**3 + 3 * pi**2 * b / 5)]
        pub = C._DIMITRIADIS[bonded]
        assert c[:3] == pytest.approx(pub[:3], abs=1.5e-3)
        assert abs(c[3]) == pytest.approx(pub[3], abs=1e-3)


def test_general_nu_bonded_series_reduces_to_published_at_half():
    c = C.dimitriadis_bonded_coefficients(0.5)
    assert c == pytest.approx((1.133, 1.283, 0.769, -0.0975), abs=1e-3)
    # general nu: the same series from alpha0(nu), beta0(nu) at nu = 0.3 (hand-evaluated)
    a = -(1.2876 - 1.4678 * 0.3 + 1.3442 * 0.09) / 0.7
    assert C.dimitriadis_bonded_coefficients(0.3)[0] == pytest.approx(-2 * a / math.pi)
    h, d = 200e-9, 50e-9
    x = math.sqrt(R * d) / h
    c = C.dimitriadis_bonded_coefficients(0.3)
    F = C.hertz_bonded_layer(d, E, R, h, 0.3)
    assert F == pytest.approx(C.hertz_paraboloid(d, E, R, 0.3)
                              * (1 + sum(ci * x ** (i + 1) for i, ci in enumerate(c))))
    with pytest.raises(ParameterError):
        C.dimitriadis_bonded_coefficients(0.6)


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_layer_kernel_pair_is_the_direct_quadrature(nu):
    """The Nystrom matrix K(s - t) + K(s + t) from the product form 2 cos(ys) cos(yt) equals
    the direct cosine quadrature of each argument (the form it replaced) to rounding."""
    for a in (0.05, 0.7, 2.5):
        t = 0.5 * a * (np.polynomial.legendre.leggauss(24)[0] + 1.0)
        s = np.append(t[::3], a)
        for rows in (t, s):
            direct = (C._layer_kernel(np.subtract.outer(rows, t), nu)
                      + C._layer_kernel(np.add.outer(rows, t), nu))
            pair = C._layer_kernel_pair(rows, t, nu)
            assert pair.shape == direct.shape == (rows.size, t.size)
            assert np.max(np.abs(pair - direct)) < 1e-13 * np.max(np.abs(direct))


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_exact_bonded_layer_against_series(nu):
    """The Fredholm (exact small-strain) solution: slope at x -> 0 matches the series' first
    coefficient -2 alpha0/pi within 2 % (alpha0 is a fit in the paper); at x = 0.25 the
    truncated series is within 2 %; at x = 1 it is 10-25 % low (measured 12.7 % at nu = 0.3,
    22 % at nu = 0.49) -- the cause of the FE 'disagreement' at x = 1."""
    c1 = C.dimitriadis_bonded_coefficients(nu)[0]
    f = C.bonded_layer_factor_numeric(0.01, nu)
    assert (f - 1) / 0.01 == pytest.approx(c1, rel=0.02)
    s = lambda x: float(C.dimitriadis_bonded_correction(1.0, 1.0, 1.0 / x, nu))  # noqa: E731
    assert C.bonded_layer_factor_numeric(0.25, nu) / s(0.25) == pytest.approx(1, abs=0.02)
    assert 0.10 < C.bonded_layer_factor_numeric(1.0, nu) / s(1.0) - 1 < 0.25
    # quadrature converged
    assert C.bonded_layer_factor_numeric(1.0, nu, m=24) == pytest.approx(
        C.bonded_layer_factor_numeric(1.0, nu, m=64), rel=1e-6)
