import math

import numpy as np
import pytest

from afmcell.fitting.stage1 import fit_stage1
from afmcell.physics import double_layer as dl

LAMBDAS = [1e-9, 3e-9, 10e-9, 30e-9, 100e-9, 300e-9]


@pytest.mark.parametrize("model", dl.MODELS)
@pytest.mark.parametrize("lam", LAMBDAS)
def test_recovers_sigma_c_noise_free(model, lam):
    h = np.linspace(0.0, 6 * lam, 400)
    F = dl.force(model, h, -2e-4, lam)
    r = fit_stage1(h, F, 1e-14, model=model, lambda_D=lam)
    assert r.status == "fitted"
    assert r.sigma_c == pytest.approx(-2e-4, rel=0.02)
    # lambda free, started 30 % off
    r2 = fit_stage1(h, F, 1e-14, model=model, lambda_D=1.3 * lam, lambda_free=True)
    assert r2.status == "fitted"
    assert r2.sigma_c == pytest.approx(-2e-4, rel=0.02)
    assert r2.lambda_D == pytest.approx(lam, rel=0.02)
    assert "sigma_c|lambda_D" in r2.correlations


def _coverage(n, lambda_free, sigma_noise=10e-12):
    lam = 100e-9
    h = np.linspace(0.0, 400e-9, 300)
    F0 = dl.force_eq20(h, -2e-4, lam)
    hits = 0
    for seed in range(n):
        rng = np.random.default_rng(seed)
        r = fit_stage1(h, F0 + rng.normal(0.0, sigma_noise, h.size), sigma_noise,
                       lambda_D=lam, lambda_free=lambda_free)
        assert r.status == "fitted"
        hits += abs(r.sigma_c + 2e-4) < r.sigma_c_stderr
    return hits / n


@pytest.mark.parametrize("lambda_free", [False, True])
def test_stderr_covers_truth_68_percent(lambda_free):
    frac = _coverage(300, lambda_free)
    assert 0.60 <= frac <= 0.76, frac


def test_wrong_noise_breaks_coverage():
    # the test can fail: if the stated noise is 3x too small, coverage collapses
    lam = 100e-9
    h = np.linspace(0.0, 400e-9, 300)
    F0 = dl.force_eq20(h, -2e-4, lam)
    hits = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        r = fit_stage1(h, F0 + rng.normal(0.0, 30e-12, h.size), 10e-12, lambda_D=lam)
        hits += abs(r.sigma_c + 2e-4) < r.sigma_c_stderr
    assert hits / 100 < 0.45


def test_not_determinable_cacl2():
    lam = 0.55e-9
    h = np.arange(0.0, 300e-9, 1e-9)
    rng = np.random.default_rng(1)
    F = dl.force_eq20(h, -2e-4, lam) + rng.normal(0, 10e-12, h.size)
    r = fit_stage1(h, F, 10e-12, lambda_D=lam)
    assert r.status == "not_determinable"
    assert "sampling step" in r.reason
    # even with fine sampling the force (1.3 pN) is below 3 noise sigma
    h2 = np.arange(0.0, 10e-9, 0.05e-9)
    F2 = dl.force_eq20(h2, -2e-4, lam) + rng.normal(0, 10e-12, h2.size)
    r2 = fit_stage1(h2, F2, 10e-12, lambda_D=lam)
    assert r2.status == "not_determinable" and "below 3 x the noise" in r2.reason


def test_absent_stage_and_contact_uncertainty():
    r = fit_stage1([], [], 1e-11, absent_reason="no Stage I")
    assert r.status == "not_determinable" and r.reason == "no Stage I"
    lam = 100e-9
    h = np.linspace(0, 400e-9, 300)
    F = dl.force_eq20(h, -2e-4, lam)
    a = fit_stage1(h, F, 1e-11, lambda_D=lam)
    b = fit_stage1(h, F, 1e-11, lambda_D=lam, contact_stderr=5e-9)
    assert b.sigma_c_stderr_fit == pytest.approx(a.sigma_c_stderr)
    expect = np.hypot(a.sigma_c_stderr, 2e-4 * 5e-9 / lam)
    assert b.sigma_c_stderr == pytest.approx(expect, rel=1e-6)


def test_validity_warnings_in_result():
    lam = 100e-9
    h = np.linspace(0, 400e-9, 300)
    r = fit_stage1(h, dl.force_eq20(h, -2e-4, lam), 1e-11, lambda_D=lam)
    assert any("low-potential" in w for w in r.warnings)
    entry = r.models_entry()
    assert entry["valid"] is False and entry["equation"] == "Eq. (20)"


def test_joint_baseline_removes_tilt_bias():
    lam = 100e-9
    h = np.linspace(0.0, 1.2e-6, 700)
    rng = np.random.default_rng(7)
    tilt = 2e-11 * (h / 1e-6) - 1.5e-11          # a residual baseline error of ~ +-15 pN
    F = dl.force_eq20(h, -2e-4, lam) + tilt + rng.normal(0, 10e-12, h.size)
    biased = fit_stage1(h, F, 10e-12, lambda_D=lam, baseline="none")
    fixed = fit_stage1(h, F, 10e-12, lambda_D=lam, baseline="linear")
    assert abs(biased.sigma_c + 2e-4) > 3 * biased.sigma_c_stderr      # the bias is real
    assert abs(fixed.sigma_c + 2e-4) < 3 * fixed.sigma_c_stderr
    assert fixed.baseline["tilt"] == pytest.approx(2e-11 / 1e-6, rel=0.3)
    assert "sigma_c|baseline_tilt" in fixed.correlations
    # its level at the contact (h = 0: -15 pN here), which the Stage II/III fit carries on
    # under the contact (a few pN there is 10-50 % of a capsule's force at N ~ 1e24)
    se0 = math.hypot(fixed.baseline["offset_stderr"], 0.6e-6 * fixed.baseline["tilt_stderr"])
    assert fixed.baseline["at_contact"] == pytest.approx(-1.5e-11, abs=max(3 * se0, 2e-12))
    assert biased.baseline["at_contact"] == 0.0


def _plateau_curve(rng, shift=3e-9, sigma=10e-12):
    lam = 100e-9
    h = np.arange(-120e-9, 900e-9, 1.5e-9)          # the plateau after contact, then Stage I
    hh = h - shift                                    # true contact at h = shift
    F = dl.force_eq20(np.clip(hh, 0, None), -2e-4, lam) + 2e-3 * np.clip(-hh, 0, None) ** 2 * 1e7
    return h, F + rng.normal(0, sigma, h.size)


def test_joint_contact_recovers_shift_and_sigma_c():
    h, F = _plateau_curve(np.random.default_rng(0))
    r = fit_stage1(h, F, 10e-12, lambda_D=100e-9, contact_free=True, contact_range=20e-9,
                   baseline="linear")
    assert r.status == "fitted"
    assert r.contact_shift == pytest.approx(3e-9, abs=3 * r.contact_shift_stderr)
    assert abs(r.sigma_c + 2e-4) < 3 * r.sigma_c_stderr
    assert "sigma_c|contact_point" in r.correlations
    assert min(r.h) >= 0.0                            # the reported curve starts at contact


def test_joint_contact_stderr_coverage():
    hits_s = hits_c = 0
    n = 200
    for seed in range(n):
        h, F = _plateau_curve(np.random.default_rng(1000 + seed))
        r = fit_stage1(h, F, 10e-12, lambda_D=100e-9, contact_free=True, contact_range=20e-9)
        hits_s += abs(r.sigma_c + 2e-4) < r.sigma_c_stderr
        hits_c += abs(r.contact_shift - 3e-9) < r.contact_shift_stderr
    assert 0.60 <= hits_s / n <= 0.76, hits_s / n
    assert 0.60 <= hits_c / n <= 0.76, hits_c / n


def _hertz_plateau_curve(rng, shift=3e-9, sigma=10e-12, E=1.3e4, R=20e-9):
    """Stage I (Eq. 20) and, past the contact, Hertz's sphere ``4/3 E sqrt(R) d^1.5``: the
    start of a capsule's force under the tip's spherical cap (the FE capsules of the
    recovery boxes: local exponent 1.3-1.6 over the first 100 nm, 2.5 pN at 10 nm here)."""
    lam = 100e-9
    h = np.arange(-120e-9, 900e-9, 1.5e-9)
    hh = h - shift
    d = np.clip(-hh, 0, None)
    F = dl.force_eq20(np.clip(hh, 0, None), -2e-4, lam) + 4 / 3 * E * math.sqrt(R) * d ** 1.5
    return h, F + rng.normal(0, sigma, h.size)


def _pulls(n, seed0=5000):
    zs, zc = [], []
    for seed in range(n):
        h, F = _hertz_plateau_curve(np.random.default_rng(seed0 + seed))
        r = fit_stage1(h, F, 10e-12, lambda_D=100e-9, contact_free=True, contact_range=20e-9,
                       baseline="linear")
        assert r.status == "fitted"
        zs.append((r.sigma_c + 2e-4) / r.sigma_c_stderr)
        zc.append((r.contact_shift - 3e-9) / r.contact_shift_stderr)
    return np.array(zs), np.array(zc)


def test_joint_contact_pulls_with_a_hertzian_capsule_start():
    """Pull distribution (fit - truth) / stderr of sigma_c and the contact over 200 noise
    draws, the post-contact force a d^1.5 Hertz start (closed form): mean ~0 and std ~1.
    Measured: sigma_c mean +0.07, std 1.04, coverage 68 %; contact +0.04, 1.05, 66 %."""
    zs, zc = _pulls(200)
    for z in (zs, zc):
        assert abs(np.mean(z)) < 0.25, np.mean(z)          # sd of the mean: 0.07
        assert 0.85 <= np.std(z) <= 1.15, np.std(z)
        assert 0.60 <= np.mean(np.abs(z) <= 1) <= 0.76


def test_quadratic_post_contact_term_alone_biases_sigma_c(monkeypatch):
    """The same curves with the post-contact term d^2 only (the model before session 6):
    the d^1.5 start is read as a higher plateau, |sigma_c| too large by ~3.5 standard
    errors, coverage near 0 (on the FE-made high-N curves: -1.3 sd, coverage 52 %)."""
    from afmcell.fitting import stage1
    monkeypatch.setattr(stage1, "POST_CONTACT_POWERS", (2.0,))
    zs, _ = _pulls(60)
    assert np.mean(zs) < -2.0 and np.mean(np.abs(zs) <= 1) < 0.3
