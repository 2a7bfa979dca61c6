import math

import numpy as np
import pytest

from afmcell.errors import InputError, NoContactError
from afmcell.physics.forward import ForwardCurve, SeriesCapsuleEnvelope, indentation_for_force
from afmcell.preprocess.segment import SegmentOptions, segment


def _curve(cond, seed, sigma=10e-12, f_max=4e-9, n=1200):
    rng = np.random.default_rng(seed)
    if cond == "milliq":
        fc = ForwardCurve(lambda_D=100e-9, contact=SeriesCapsuleEnvelope(
            t_c=rng.normal(320e-9, 15e-9), lambda0=13.7, k_e=0.074))
    else:
        fc = ForwardCurve(lambda_D=0.55e-9, contact=SeriesCapsuleEnvelope(
            t_c=rng.normal(152e-9, 8e-9), lambda0=8.3, k_e=0.082))
    x_min = indentation_for_force(fc, f_max)
    x = np.linspace(1000e-9, x_min, n)
    F = fc.force(x) + rng.normal(0.0, sigma, x.size)
    return x, F, fc.stage_boundaries(sigma, x_min)


@pytest.mark.parametrize("seed", range(8))
def test_milliq_boundaries_within_10nm(seed):
    sigma = 5e-12 + 15e-12 * seed / 7
    x, F, truth = _curve("milliq", seed, sigma)
    # Debye length known (fixed, as the pipeline does by default)
    s = segment(x, F, sigma, options=SegmentOptions(debye_length=100e-9))
    assert s.contact_resolved
    assert [st.present for st in s.stages] == [True, True, True]
    assert abs(s.contact.value - 0.0) < 10e-9
    assert abs(s.stage("I").start.value - truth["I"]["start"]) < 10e-9
    # Debye length unknown: lambda free in the contact fit, less precise Stage I start
    s2 = segment(x, F, sigma)
    assert abs(s2.contact.value) < 10e-9
    e1 = s2.stage("I").start
    assert abs(e1.value - truth["I"]["start"]) < max(10e-9, 3 * e1.stderr)
    assert abs(s.stage("III").start.value - truth["III"]["start"]) < 10e-9
    assert s.stage("III").end.value == pytest.approx(x.min(), abs=2e-9)
    # every boundary has a finite, positive uncertainty
    for st in s.stages:
        for b in (st.start, st.end):
            assert b.stderr is not None and 0 < b.stderr < 20e-9


@pytest.mark.parametrize("seed", range(4))
def test_cacl2_no_stage1_and_stage3_found(seed):
    x, F, truth = _curve("cacl2", seed)
    s = segment(x, F, 10e-12)
    assert not s.stage("I").present and "no long-range repulsion" in s.stage("I").reason
    assert not s.contact_resolved
    # contact from the force onset is an upper bound on the separation of the true contact
    assert s.contact.value < 0.0
    assert abs(s.stage("III").start.value - truth["III"]["start"]) < 10e-9


def test_stage3_absent_when_tip_stops_in_the_capsule():
    rng = np.random.default_rng(3)
    fc = ForwardCurve(lambda_D=100e-9, contact=SeriesCapsuleEnvelope(t_c=320e-9, k_e=0.074))
    d3 = fc.contact.stage3_onset()
    x_min = -(d3 - 40e-9)            # stop 40 nm before the envelope takes over
    x = np.linspace(1000e-9, x_min, 1200)
    F = fc.force(x) + rng.normal(0, 5e-12, x.size)
    s = segment(x, F, 5e-12)
    assert not s.stage("III").present
    assert s.stage("II").present and s.stage("II").end.value == pytest.approx(x_min, abs=2e-9)


def test_no_contact_raises():
    rng = np.random.default_rng(0)
    x = np.linspace(1e-6, 0, 800)
    with pytest.raises(NoContactError):
        segment(x, rng.normal(0, 1e-11, x.size), 1e-11)


def test_bad_arrays():
    x = np.linspace(1e-6, 0, 100)
    F = np.zeros(100)
    F[3] = np.nan
    with pytest.raises(InputError):
        segment(x, F, 1e-11)
    with pytest.raises(InputError):
        segment(x, np.zeros(99), 1e-11)
    with pytest.raises(InputError):
        segment(x, np.zeros(100), 0.0)
    with pytest.raises(InputError):
        segment(x[:5], np.zeros(5), 1e-11)


def test_order_of_points_does_not_matter():
    x, F, _ = _curve("milliq", 1)
    a = segment(x, F, 10e-12)
    perm = np.random.default_rng(5).permutation(x.size)
    b = segment(x[perm], F[perm], 10e-12)
    assert b.contact.value == pytest.approx(a.contact.value, abs=1e-12)


def _step_curve(length, k3=0.3, seed=0, sigma=10e-12, t_c=150e-9):
    """FE-like (docs/fe_stage3.md): a Stage II of a few pN, then the tip meets the envelope
    through the capsule film and the force rises at k3 for ``length`` nm."""
    rng = np.random.default_rng(seed)
    x = np.linspace(600e-9, -(t_c + length), 1500)
    d = np.clip(-x, 0.0, None)
    w = 1e-9
    ramp = w * np.logaddexp(0.0, (d - t_c) / w)
    F = 5e-12 * d / t_c + k3 * ramp
    return x, F + rng.normal(0.0, sigma, x.size)


@pytest.mark.parametrize("seed", range(3))
def test_short_steep_stage3_is_found(seed):
    """A 10 nm Stage III after a pN Stage II (the FE's shape) is shorter than the 20 nm
    minimum but a steep step: found, with its onset and slope."""
    x, F = _step_curve(10e-9, seed=seed)
    s = segment(x, F, 10e-12)
    s3 = s.stage("III")
    assert s3.present
    assert abs(s3.start.value - (-150e-9)) < 4e-9
    assert s.stage3_slope == pytest.approx(0.3, rel=0.1)


def test_too_short_step_is_not_stage3():
    x, F = _step_curve(4e-9)
    s = segment(x, F, 10e-12)
    assert not s.stage("III").present


def _cantilever_curve(k3, length, *, k_c=0.08, curvature=0.0, seed=0, sigma=10e-12,
                      t_c=150e-9, dz=1.5e-9):
    """A curve as a cantilever records it: uniform steps ``dz`` of the base height ``z``, the
    separation ``x = z + F/k_c`` (the deflection takes most of the height once the tip is on
    the envelope) and deflection noise in both. Stage II: a few pN; Stage III from ``x = -t_c``
    with slope ``k3`` (growing by ``curvature`` x k3 over ``length``) to ``k3 length``."""
    rng = np.random.default_rng(seed)
    xf = np.linspace(600e-9, -(t_c + length), 200001)
    d = np.clip(-xf - t_c, 0.0, None)
    w = 0.2e-9
    ramp = w * np.logaddexp(0.0, d / w) if curvature == 0 else d
    F_true = 5e-12 * np.clip(-xf, 0, None) / t_c + k3 * (ramp + 0.5 * curvature * d ** 2
                                                          / length)
    z_true = xf - F_true / k_c
    z = np.arange(z_true[0], z_true[-1], -dz)
    F = np.interp(-z, -z_true, F_true) + rng.normal(0.0, sigma, z.size)
    return z + F / k_c, F


@pytest.mark.parametrize("seed", range(3))
def test_short_stage3_found_on_the_raw_points(seed):
    """A stiff cell: 4 nm of Stage III at 0.8 N/m hold ~40 cantilever points but only 2-3 cells
    of the grid of the median spacing; the raw-point pass finds it, its onset within 0.5 nm
    and its slope within 5 % (the raw-point pass is what finds it: the grid alone does not)."""
    x, F = _cantilever_curve(0.8, 4e-9, seed=seed)
    s = segment(x, F, 10e-12)
    s3 = s.stage("III")
    assert s3.present, s.notes
    assert "raw points" in s.notes[0]
    assert abs(s3.start.value - (-150e-9)) < 0.5e-9
    assert s.stage3_slope == pytest.approx(0.8, rel=0.05)
    assert 0 < s.stage3_slope_stderr < 0.05 * 0.8
    assert abs(s.stage3_slope - 0.8) < 4 * s.stage3_slope_stderr


def test_short_curving_deep_part_is_not_stage3():
    """The same short deep part whose slope doubles over it: not a linear envelope response."""
    x, F = _cantilever_curve(0.5, 4e-9, curvature=1.5, sigma=2e-12)
    s = segment(x, F, 2e-12)
    assert not s.stage("III").present
    assert "curving" in s.stage("III").reason


def test_raw_point_pass_rejects_a_shallow_hertz_indentation():
    """A smooth, shallow Hertz indentation (a stiff sample under a sharp tip, slope ~
    sqrt(depth), 20 nm deep, 3.5 nN) with the same dense deep sampling: the raw-point pass
    finds no straight steep step in it (the slope grows across the deep part)."""
    from afmcell.preprocess.segment import _stage3_short
    rng = np.random.default_rng(3)
    k_c, E, R = 0.08, 6e6, 20e-9
    xf = np.linspace(300e-9, -20e-9, 100001)
    d = np.clip(-xf, 0.0, None)
    F_true = 4 / 3 * E / (1 - 0.25) * math.sqrt(R) * d ** 1.5
    z_true = xf - F_true / k_c
    z = np.arange(z_true[0], z_true[-1], -1.5e-9)
    F = np.interp(-z, -z_true, F_true) + rng.normal(0.0, 10e-12, z.size)
    assert F.max() > 3e-9
    present, *_, why = _stage3_short(z + F / k_c, F, 10e-12, SegmentOptions())
    assert not present and "curving" in why
