"""Model-based contact (afmcell.fitting.contact_model, docs/segmentation.md)."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from afmcell.fitting import _model_contact
from afmcell.fitting.contact_model import CapsuleFamily, capsule_family, fit_model_contact
from afmcell.fitting.pipeline import fit_curve
from afmcell.fitting.results import FitResult
from afmcell.fitting.settings import FitSettings
from afmcell.fitting.synth import CONDITIONS, synth_curve
from afmcell.params import MEDIA
from afmcell.physics.forward import SeriesCapsuleEnvelope
from afmcell.physics.gel import GelParams

ALPHA = math.radians(15.0)
FAM = CapsuleFamily(E_c=387.1, lambda0=8.300, R_t=20e-9, half_angle=ALPHA, source="test")
#: these tests run on the analytic stand-in's curves: its own capsule family locates them
WINKLER = FitSettings(model_contact_family="capsule-winkler")


def _data(t_c=150e-9, k_e=0.08, x_c=40e-9, noise=0.0, k_spring=None, seed=0, E_c=387.1,
          lambda0=8.300, step=1.5e-9):
    """Approach samples of the forward model (uniform in separation), contact at ``x_c``;
    with ``k_spring`` the force noise also enters the separation (deflection)."""
    m = SeriesCapsuleEnvelope(t_c=t_c, E_c=E_c, lambda0=lambda0, k_e=k_e, R_t=20e-9,
                              half_angle=ALPHA)
    x = np.arange(x_c + 500e-9, x_c - 200e-9, -step)
    rng = np.random.default_rng(seed)
    n = rng.normal(0.0, noise, x.size) if noise else np.zeros_like(x)
    F = m.force(x_c - x) + n
    if k_spring:
        x = x + n / k_spring
    d3 = m.stage3_onset()
    return x, F, x_c - d3, 0.95 * k_e, x_c - d3 + 25e-9


def test_family_from_the_gel_model_reproduces_theory_section_7():
    c0 = 100 * 6.02214076e23          # 100 mM, theory.md §7 (computed with CODATA k_B)
    fam = capsule_family(c0, R_t=20e-9, half_angle=ALPHA,
                         gel=GelParams(k_B=1.380649e-23))
    assert fam.lambda0 == pytest.approx(8.300, abs=6e-4)
    assert fam.E_c == pytest.approx(387.1, abs=0.06)
    assert "N = 2.6e+23" in fam.source and fam.eps_max == pytest.approx(1 - 1 / fam.lambda0)


def test_noise_free_recovery_of_contact_thickness_and_envelope():
    x, F, x3, k3, x_on = _data()
    r = fit_model_contact(x, F, 1e-12, family=FAM, x3=x3, k3=k3, x_on=x_on,
                          sensitivity=False, spring_constant=0.05)
    assert r.status == "fitted", r.reason
    assert r.x_c == pytest.approx(40e-9, abs=0.3e-9)
    assert r.t_c == pytest.approx(150e-9, rel=3e-3)
    assert r.k_e == pytest.approx(0.08, rel=3e-3)
    assert abs(r.offset) < 1e-13
    lo, hi = r.x_c_interval
    assert lo < r.x_c < hi


def test_wrong_E_c_moves_the_contact_and_the_sensitivity_says_so():
    """The contact rests on the capsule model: data made with E_c = 480 Pa, fitted with 387.1
    Pa, give a contact displaced by about what the reported E_c sensitivity predicts."""
    x, F, x3, k3, x_on = _data(E_c=480.0)
    r = fit_model_contact(x, F, 1e-12, family=FAM, x3=x3, k3=k3, x_on=x_on,
                          spring_constant=0.05)
    s_up, s_dn = r.sensitivity[1.25], r.sensitivity[0.8]
    assert s_up < 0 < s_dn                    # stiffer capsule: contact closer to the surface
    shift = r.x_c - 40e-9
    assert shift > 3e-9                       # the fit compensates the soft model: farther out
    assert 0.5 * s_dn < shift < 2.0 * s_dn    # of the order the sensitivity states


def test_large_noise_is_not_claimed():
    x, F, x3, k3, x_on = _data(noise=150e-12, k_spring=0.05)
    r = fit_model_contact(x, F, 150e-12, family=FAM, x3=x3, k3=k3, x_on=x_on,
                          sensitivity=False, spring_constant=0.05)
    if r.status == "fitted":      # the best estimate, but not claimed as resolved
        assert not r.precise and "uncertainty" in r.reason and r.x_c_stderr >= 5e-9
    else:
        assert r.status == "not_determinable" and "flat" in r.reason


def test_stderr_covers_the_truth_over_seeds():
    """Errors in both variables (noise in the deflection enters the separation), 16 seeds:
    about 68 % of |error| < stderr (slow test: 200 seeds)."""
    _coverage(16, lo=0.4, hi=0.95)


@pytest.mark.slow
def test_stderr_coverage_200_seeds():
    _coverage(200, lo=0.6, hi=0.76)


def _coverage(n, lo, hi):
    hits, errs = 0, []
    for seed in range(n):
        x, F, x3, k3, x_on = _data(noise=10e-12, k_spring=0.05, seed=seed, step=2e-9)
        r = fit_model_contact(x, F, 10e-12, family=FAM, x3=x3, k3=k3, x_on=x_on,
                              sensitivity=False, spring_constant=0.05, max_stderr=1.0)
        assert r.x_c_stderr is not None, r.reason
        errs.append(r.x_c - 40e-9)
        hits += abs(r.x_c - 40e-9) < r.x_c_stderr
    assert lo <= hits / n <= hi, (hits / n, np.round(np.array(errs) * 1e9, 2))
    assert abs(np.mean(errs)) < 3 * np.std(errs) / math.sqrt(n) + 0.5e-9


# --- through the pipeline -------------------------------------------------------------------

@pytest.fixture(scope="module")
def cacl2_curve():
    return synth_curve("cacl2", 2, seed=0)


def _true_contact(result, truth):
    return result.parameters["contact_point"].value - truth["contact_tip_position"]["value"]


def test_pipeline_model_contact_and_json(cacl2_curve):
    curve, truth, _ = cacl2_curve
    r = fit_curve(curve, WINKLER)
    assert r.quality["contact_method"] == "model" and r.quality["contact_resolved"]
    assert abs(_true_contact(r, truth)) < 10e-9
    assert r.stage("II").start == 0.0 and r.stage("II").start_method == "model"
    mc = r.quality["model_contact"]
    assert mc["status"] == "fitted" and mc["x_c"] == pytest.approx(0.0, abs=1e-15)
    assert mc["x_c_interval"][0] < 0 < mc["x_c_interval"][1]
    assert r.quality["segmentation_contact"] < -50e-9     # the onset of force: much deeper
    assert r.parameters["t_c"].status in ("fitted", "not_determinable")   # the FE-based fit's
    back = FitResult.from_dict(r.to_dict())
    assert back.stage("II").start_method == "model"
    assert back.to_dict() == r.to_dict()


def test_pipeline_without_the_bath_keeps_the_flagged_onset(cacl2_curve):
    curve, truth, _ = cacl2_curve
    c2 = replace(curve, metadata=replace(curve.metadata, medium=None))
    r = fit_curve(c2, replace(WINKLER, debye_length=MEDIA["cacl2"].debye_length))
    assert r.quality["contact_method"] == "force-threshold"
    assert not r.quality["contact_resolved"]
    assert any("the bath is unknown" in w for w in r.warnings)
    assert r.parameters["t_c"].status == "not_determinable"
    assert _true_contact(r, truth) < -50e-9
    off = fit_curve(curve, FitSettings(model_contact=False))
    assert off.quality["contact_method"] == "force-threshold"
    assert off.stage("II").start_method == "force-threshold"


def test_plugged_in_family_is_used(cacl2_curve):
    """The contact-model family is a plug-in (the FE surrogate will register itself): data
    from a capsule with E_c = 600 Pa are located by a family that knows it, and displaced
    by the default family (whose E_c is that of the gel model for 100 mM)."""
    cond = CONDITIONS["cacl2"]

    def stiff(c, rng, R_t, half_angle):
        return SeriesCapsuleEnvelope(t_c=c["t_c"], E_c=600.0, lambda0=c["lambda0"],
                                     k_e=c["k_e"], R_t=R_t, half_angle=half_angle)
    curve, truth, _ = synth_curve("cacl2", 5, seed=3, contact_factory=stiff)
    _model_contact.register_family(
        "test-stiff", lambda med, R_t, a: CapsuleFamily(E_c=600.0, lambda0=cond["lambda0"],
                                                       R_t=R_t, half_angle=a,
                                                       name="test-stiff"))
    try:
        good = fit_curve(curve, FitSettings(model_contact_family="test-stiff"))
        default = fit_curve(curve, WINKLER)
    finally:
        _model_contact.FAMILIES.pop("test-stiff")
    assert good.quality["model_contact"]["family"]["family"] == "test-stiff"
    assert good.quality["contact_method"] == "model"
    assert abs(_true_contact(good, truth)) < 10e-9
    # t_c itself now comes from the Stage II/III fit; the model contact keeps its own
    assert good.quality["model_contact"]["t_c"] > 0
    assert "Stage II/III" in good.parameters["t_c"].model
    # the default family (E_c 387 Pa, softer than the truth) claims a contact that is too far
    # out by more than its statistical stderr: the model assumption matters, and the reported
    # E_c sensitivity (about 10 nm for 20-25 %) is what warns of it
    assert default.quality["contact_method"] == "model"
    off = _true_contact(default, truth)
    assert off > 10e-9 and off > 5 * default.parameters["contact_point"].stderr
    assert default.quality["model_contact"]["sensitivity_E_c"]["0.8"] > 5e-9
    unknown = fit_curve(curve, FitSettings(model_contact_family="nope"))
    assert unknown.quality["contact_method"] == "force-threshold"
    assert "unknown model_contact_family" in unknown.quality["model_contact"]["reason"]


def test_cli_reports_the_contact_method(capsys):
    from test_fit_cli import run
    from conftest import analytic_curves
    path = analytic_curves() / "cacl2" / "cacl2_002.csv"
    s = path.parent / "winkler.toml"
    s.write_text('model_contact_family = "capsule-winkler"\n')
    code, out, err = run(capsys, "fit", "--json", "--no-plot", "--settings", s, path)
    assert code == 0, err
    d = json.loads(out)
    assert d["quality"]["contact_method"] == "model"
    assert d["stages"][1]["start_method"] == "model"
    # t_c is the Stage II/III fit's (FE tables, not this curve's Winkler stand-in): a value
    # or a verdict with its reason; the model contact's own t_c is in quality.model_contact
    tc = d["parameters"]["t_c"]
    assert tc["status"] in ("fitted", "not_determinable") and (tc["status"] == "fitted"
                                                               or tc["reason"])
    assert d["quality"]["model_contact"]["t_c"] > 0
    code, out, err = run(capsys, "fit", "--json", "--no-plot", "--no-model-contact",
                         "--no-stage23", path)
    assert code == 0, err
    d = json.loads(out)
    assert d["quality"]["contact_method"] == "force-threshold"
    assert d["parameters"]["t_c"]["status"] == "not_determinable"


@pytest.mark.slow
def test_milliq_cross_check_against_the_double_layer_contact():
    """Independent check on the Milli-Q sample curves: the capsule-model contact fitted on the
    data after the double-layer contact only (thicker, softer capsule than in CaCl2) against
    the true contact. Measured (docs/segmentation.md): median |error| 2.9 nm, max 19 nm (a
    2.6-sigma case), |error| < stderr on 13 of 20."""
    from afmcell.fitting import _prep
    from afmcell.fitting.synth import load_truth
    from afmcell.io.readers import iter_curves
    from afmcell.preprocess.segment import SegmentOptions, segment
    from conftest import analytic_curves
    fam = capsule_family(MEDIA["milliq"].c0, R_t=20e-9, half_angle=ALPHA, medium="milliq")
    errs, ses = [], []
    for p in sorted((analytic_curves() / "milliq").glob("*.csv")):
        t = load_truth(p)
        curve = next(iter_curves(p))
        prep = _prep.preprocess(curve, FitSettings())
        seg = segment(prep.separation, prep.force, prep.noise_rms,
                      options=SegmentOptions(debye_length=MEDIA["milliq"].debye_length))
        x3 = seg.stage("III").start.value
        r = fit_model_contact(prep.separation, prep.force, prep.noise_rms, family=fam, x3=x3,
                              k3=seg.stage3_slope, x_on=x3, x_top=seg.contact.value,
                              spring_constant=curve.metadata.spring_constant,
                              sensitivity=False, max_stderr=1.0)
        assert r.x_c_stderr is not None, (p.name, r.reason)
        errs.append(r.x_c - (t["contact_tip_position"]["value"] - prep.contact_reference))
        ses.append(r.x_c_stderr)
    errs, ses = np.abs(errs), np.array(ses)
    assert np.median(errs) < 5e-9 and errs.max() < 25e-9, np.round(errs * 1e9, 1)
    assert 0.45 <= np.mean(errs < ses) <= 0.9


def test_a_curve_of_another_shape_is_not_claimed():
    """Goodness-of-fit gate: a Hertz paraboloid (no capsule, no envelope) fitted with the
    capsule family is refused (chi^2_red / runs test), not turned into a contact."""
    x = np.arange(400e-9, -150e-9, -1.5e-9)
    d = np.clip(40e-9 - x, 0, None)
    rng = np.random.default_rng(1)
    n = rng.normal(0.0, 10e-12, x.size)
    F = 4 / 3 * 200e3 / 0.75 * math.sqrt(20e-9) * d ** 1.5 + n
    x = x + n / 0.05
    r = fit_model_contact(x, F, 10e-12, family=FAM, x3=-100e-9, k3=0.02, x_on=20e-9,
                          sensitivity=False, spring_constant=0.05, max_stderr=1.0)
    assert r.status == "not_determinable"
    assert "does not describe the data" in r.reason
    assert r.redchi > 1.5 or r.runs_z < -4


def test_stage_II_restored_when_the_onset_lay_in_stage_III(cacl2_curve, monkeypatch):
    """If the onset of force lies past the II -> III onset, the segmentation reports no Stage
    II; a claimed model contact restores it (from the contact to the Stage III start)."""
    from afmcell.fitting import pipeline
    from afmcell.preprocess.segment import StageSpan
    real = pipeline.segment

    def no_stage2(*a, **kw):
        seg = real(*a, **kw)
        st = tuple(StageSpan("II", False, reason="test") if s.name == "II" else s
                   for s in seg.stages)
        return replace(seg, stages=st)
    monkeypatch.setattr(pipeline, "segment", no_stage2)
    curve, truth, _ = cacl2_curve
    r = fit_curve(curve, WINKLER)
    assert r.quality["contact_method"] == "model"
    s2, s3 = r.stage("II"), r.stage("III")
    assert s2.present and s2.start == 0.0 and s2.end == s3.start < -100e-9
    assert s2.start_method == "model"


@pytest.mark.bench
def test_bench_model_contact():
    """Time of the model-based contact per CaCl2 sample curve (opt-in: pytest -m bench -s)."""
    import time
    from conftest import analytic_curves
    from afmcell.io.readers import read_curves
    curves = [read_curves(p)[0] for p in sorted((analytic_curves() / "cacl2").glob("*.csv"))]
    out = {}
    for on in (False, True):
        st = replace(WINKLER, model_contact=on)
        t0 = time.perf_counter()
        for c in curves:
            fit_curve(c, st)
        out[on] = (time.perf_counter() - t0) / len(curves)
    print(f"\nfit_curve on {len(curves)} CaCl2 curves: {out[False] * 1e3:.0f} ms/curve without, "
          f"{out[True] * 1e3:.0f} ms/curve with the model-based contact")


def test_profile_side_ends_open_where_a_refit_leaves_the_range():
    """contact_model._profile: a refit that overflows or leaves the family's range (a high-N
    box curve: exp of a runaway log t_c) ends that side of the walk open; the other side's
    crossing is still found, at the closed form's (chi^2 = (x_c / 4 nm)^2 + ...)."""
    import math as _m
    from afmcell.fitting.contact_model import _crossing, _profile

    class Prob:
        S = 10e-9

        def res(self, q):
            x = q[0] * self.S
            if x > 6e-9:
                raise OverflowError("math range error")
            return np.array([x / 4e-9, q[1] - 1.0, q[2] + 2.0, q[3]])
    q0 = np.array([0.0, 1.0, -2.0, 0.0])
    pts = _profile(Prob(), q0, 0.0, 2e-9, max_steps=10, target=4.0)
    assert max(p[0] for p in pts) <= 6e-9          # the walk stopped at the overflow
    assert _crossing(pts, 1, 4.0) is None           # that side open (never reached 2 sigma)
    assert _crossing(pts, -1, 1.0) == pytest.approx(-4e-9, rel=1e-6)
    assert not _m.isnan(pts[0][1])


def test_adaptive_profile_walk_finds_the_closed_form_width_in_few_refits():
    """contact_model._profile with ``reach``: on a profile known in closed form (chi^2 =
    (x_c / 30 nm)^2 with the nuisance parameters on a line that moves with x_c: the refit must
    follow it), a first step of 2 nm grows to the profile's width: each side crosses
    Delta chi^2 = 1 at 30 nm (interpolated in sqrt(Delta chi^2): exact for a quadratic) and
    stops past 4 within 8 refits, where 2 nm steps took 31; the old fixed walk (no reach)
    is unchanged."""
    from afmcell.fitting.contact_model import _crossing, _profile

    class Prob:
        S = 10e-9

        def res(self, q):
            x = q[0] * self.S
            # the nuisance optimum moves with x_c: q1 = 1 + x/10nm, q2 = -2 + (x/20nm)^2
            return np.array([x / 30e-9, q[1] - 1.0 - x / 10e-9,
                             q[2] + 2.0 - (x / 20e-9) ** 2, q[3]])
    q0 = np.array([0.0, 1.0, -2.0, 0.0])
    pts = _profile(Prob(), q0, 0.0, 2e-9, max_steps=40, target=4.0, reach=80e-9, level=1.0)
    for side in (-1, 1):
        assert _crossing(pts, side, 1.0) == pytest.approx(side * 30e-9, rel=1e-4)
        n_side = sum(1 for x, _ in pts if x * side > 0)
        assert n_side <= 8
        assert max(d for x, d in pts if x * side > 0) > 4.0
    fixed = _profile(Prob(), q0, 0.0, 2e-9, max_steps=40, target=4.0)
    assert sum(1 for x, _ in fixed if x > 0) == 31            # 2 nm steps to past 60 nm
    assert _crossing(fixed, 1, 1.0) == pytest.approx(30e-9, rel=1e-4)
