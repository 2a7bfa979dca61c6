import math

import numpy as np
import pytest

from afmcell.physics import double_layer as dl
from afmcell.params import MEDIA


def test_eq20_table1_value_at_contact():
    # theory.md §7: F_e(h=0) with Table 1 and eps_r = 78.5 is 2.314e-10 N
    assert dl.force_eq20(0.0, -2e-4, 100e-9) == pytest.approx(2.314e-10, rel=2e-4)
    # "still about 11 pN at 300 nm"
    assert dl.force_eq20(300e-9, -2e-4, 100e-9) == pytest.approx(11.5e-12, rel=0.02)


def test_eq20_closed_form_and_decay():
    eps = 78.5 * 8.8541878128e-12
    F = dl.force_eq20(np.array([0.0, 50e-9]), -3e-4, 40e-9, sigma_t=-0.01, R_t=30e-9)
    expect0 = 4 * math.pi * 30e-9 * (-3e-4) * (-0.01) * 40e-9 / eps
    assert F[0] == pytest.approx(expect0, rel=1e-12)
    assert F[1] / F[0] == pytest.approx(math.exp(-50 / 40), rel=1e-12)


def test_superposition_reduces_to_eq20_at_low_potential():
    # tiny charges: tanh(asinh(x)) ~ x, so Z -> 4 pi sigma_c sigma_t lambda^2 / eps
    for lam in (1e-9, 30e-9, 300e-9):
        a = dl.force_superposition(0.0, -1e-7, lam, sigma_t=-2e-7)
        b = dl.force_eq20(0.0, -1e-7, lam, sigma_t=-2e-7)
        assert a == pytest.approx(b, rel=1e-4)


def test_superposition_saturates_at_ceiling():
    eps = dl.permittivity()
    ceiling = 20e-9 * dl.z_max(eps) / 100e-9
    assert ceiling == pytest.approx(18e-12, rel=0.05)          # theory.md §8: about 18 pN
    F = dl.force_superposition(0.0, -10.0, 100e-9, sigma_t=-10.0)
    assert F == pytest.approx(ceiling, rel=1e-6)
    # the paper's Eq. (20) number is about 12x above the ceiling (theory.md §8)
    assert dl.force_eq20(0.0, -2e-4, 100e-9) / ceiling == pytest.approx(12.6, rel=0.02)


def test_grahame_inverse():
    eps, lam = dl.permittivity(), 10e-9
    psi = dl.grahame_potential(-0.05, lam, eps)
    vt = dl.thermal_voltage()
    sigma_back = 2 * eps * vt / (lam) * math.sinh(psi / (2 * vt))
    assert sigma_back == pytest.approx(-0.05, rel=1e-12)
    # low-potential limit psi = sigma lambda / eps
    assert dl.grahame_potential(-1e-6, lam, eps) == pytest.approx(-1e-6 * lam / eps, rel=1e-6)


@pytest.mark.parametrize("lam", [0.3e-9, 2e-9, 20e-9, 100e-9, 1e-6])
@pytest.mark.parametrize("alpha_deg", [5.0, 15.0, 35.0])
def test_blunted_cone_matches_numerical_sei(lam, alpha_deg):
    a = math.radians(alpha_deg)
    G = dl.blunted_cone_factor(lam, 20e-9, a)
    ref = dl.blunted_cone_sei_numeric(0.0, lam, 20e-9, a)
    assert G == pytest.approx(ref, rel=1e-8)


def test_blunted_cone_returns_sphere_for_short_debye_length():
    R = 20e-9
    for lam, tol in ((1e-9, 0.06), (0.1e-9, 0.006), (0.01e-9, 6e-4)):
        ratio = dl.blunted_cone_factor(lam, R, math.radians(15)) / (2 * math.pi * R * lam)
        assert abs(ratio - 1) < tol          # leading correction is -lambda/R
        assert ratio == pytest.approx(1 - lam / R, abs=3 * (lam / R) ** 2)
    F_bc = dl.force_blunted_cone(0.0, -2e-4, 0.05e-9)
    F_20 = dl.force_eq20(0.0, -2e-4, 0.05e-9)
    assert F_bc == pytest.approx(F_20, rel=0.005)


def test_blunted_cone_exceeds_sphere_for_long_debye_length():
    # the cone flank adds area far from the apex: more force than the sphere when lambda >> R
    lam = 300e-9
    assert dl.blunted_cone_factor(lam, 20e-9, math.radians(15)) > 2 * math.pi * 20e-9 * lam


def test_validity_flags_table1_use():
    w = dl.validity("eq20", sigma_c=-2e-4, lambda_D=100e-9, h_min=0.0)
    text = " ".join(w)
    assert "low-potential" in text and "4.6e+03 mV" in text
    assert "R_t/lambda_D = 0.2" in text
    assert "ceiling" in text
    assert "weak-overlap" in text
    ok = dl.validity("superposition", sigma_c=-1e-3, lambda_D=1e-9, h_min=2e-9)
    assert ok == []


def test_debye_length_sources():
    lam, src = dl.resolve_debye_length(ionic_strength=0.3)
    assert lam == pytest.approx(0.555e-9, rel=2e-3)
    lam2, src2 = dl.resolve_debye_length(medium="cacl2")
    assert lam2 == pytest.approx(lam) and "cacl2" in src2
    assert dl.resolve_debye_length(medium="milliq")[0] == MEDIA["milliq"].debye_length == 100e-9
    assert dl.resolve_debye_length(debye_length_m=42e-9)[0] == 42e-9
    assert dl.resolve_debye_length()[0] == 100e-9


def test_cacl2_force_below_2pN():
    # theory.md §8: in 100 mM CaCl2 the double-layer force is below 2 pN even at contact
    assert dl.force_eq20(0.0, -2e-4, MEDIA["cacl2"].debye_length) < 2e-12


@pytest.mark.parametrize("model", ["eq20", "superposition", "blunted-cone"])
def test_sigma_for_contact_force_inverts_the_force(model):
    """sigma_for_contact_force is the inverse of force(model, 0, sigma_c) in sigma_c: round
    trips at three charges over two decades (linear models by scaling, the Grahame
    superposition by bisection), and the superposition's saturated force is refused."""
    for s in (-2e-5, -2e-4, -2e-3):
        F0 = float(dl.force(model, 0.0, s, 100e-9, half_angle=math.radians(15)))
        got = dl.sigma_for_contact_force(model, F0, 100e-9, half_angle=math.radians(15))
        assert got == pytest.approx(s, rel=1e-9)
    if model == "superposition":
        F_sat = float(dl.force(model, 0.0, -10.0, 100e-9))
        with pytest.raises(ValueError, match="saturated"):
            dl.sigma_for_contact_force(model, 2.0 * F_sat, 100e-9)
