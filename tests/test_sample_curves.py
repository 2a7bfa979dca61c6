"""Acceptance of the curve pipeline on the analytic stand-in's synthetic curves (issue 2,
acceptance 2), and the layout of the bundled (FE-made) sample curves.

The pipeline tests run on the analytic generator's 40 curves (``afmcell generate -n 20 --seed
0``, the bundled set before the FE-made one; conftest.analytic_curves), with the model-based
contact of the same stand-in (``model_contact_family = capsule-winkler``): their truth is the
stand-in's. The bundled FE-made set is tested in tests/test_sample_curves_fe.py.
"""
import json

import numpy as np
import pytest

from afmcell.fitting.settings import FitSettings
from afmcell.fitting.synth import load_truth
from afmcell.io.readers import find_curve_files

from conftest import SAMPLE_CURVES, analytic_curves, fit_first_curves

WINKLER = FitSettings(model_contact_family="capsule-winkler")


def _files(cond):
    files = sorted((analytic_curves() / cond).glob("*.csv"))
    assert len(files) >= 20
    return files


@pytest.fixture(scope="module")
def fitted():
    """Every analytic curve fitted once (fit_file, capsule-winkler contact), on two cores."""
    cases = [(cond, p) for cond in ("milliq", "cacl2") for p in _files(cond)]
    results = fit_first_curves((p, WINKLER) for _, p in cases)
    out = {"milliq": [], "cacl2": []}
    for (cond, p), r in zip(cases, results):
        out[cond].append((p, load_truth(p), r))
    return out


def _tip(result, truth, name, which):
    """A boundary in the file's tip-position axis: found and true."""
    st = result.stage(name)
    tt = next(s for s in truth["stages"] if s["name"] == name)
    cp = result.parameters["contact_point"].value
    ct = truth["contact_tip_position"]["value"]
    return cp + getattr(st, which), ct + tt[which]


def test_layout_and_sidecars():
    files = find_curve_files(SAMPLE_CURVES)
    assert len(files) >= 40
    kinds = set()
    for p in files:
        t = load_truth(p)
        assert t["synthetic"] is True and "stand_in" in t
        assert t["file"]["name"] == p.name
        kinds.add(t["kind"])
        assert p.stat().st_size < 100_000
    assert kinds == {"raw", "table", "sepforce"}
    assert "SYNTHETIC" in (SAMPLE_CURVES / "README.md").read_text().upper()


def test_milliq_sigma_c_within_5_percent(fitted):
    errs = []
    for p, t, r in fitted["milliq"]:
        sc = r.parameters["sigma_c"]
        assert sc.status == "fitted", (p.name, sc.reason)
        true = t["parameters"]["sigma_c"]["value"]
        errs.append(abs(sc.value - true) / abs(true))
        assert r.models["stage1"]["equation"] == "Eq. (20)"
    assert max(errs) < 0.05, errs


def test_milliq_boundaries_within_10nm(fitted):
    for p, t, r in fitted["milliq"]:
        assert [s.present for s in r.stages] == [True, True, True], p.name
        for name, which in (("I", "start"), ("I", "end"), ("II", "end"), ("III", "start"),
                            ("III", "end")):
            found, true = _tip(r, t, name, which)
            assert abs(found - true) < 10e-9, (p.name, name, which, (found - true) * 1e9)


def test_cacl2_sigma_c_not_determinable(fitted):
    for p, t, r in fitted["cacl2"]:
        sc = r.parameters["sigma_c"]
        assert sc.status == "not_determinable" and sc.reason, p.name
        assert not r.stage("I").present and r.stage("I").reason
        d = r.to_dict()["parameters"]["sigma_c"]
        assert d["value"] is None and d["status"] == "not_determinable" and d["reason"]


def test_cacl2_envelope_boundary_within_10nm(fitted):
    for p, t, r in fitted["cacl2"]:
        for name, which in (("III", "start"), ("III", "end"), ("II", "end")):
            found, true = _tip(r, t, name, which)
            assert abs(found - true) < 10e-9, (p.name, name, which, (found - true) * 1e9)


def test_cacl2_contact_within_10nm_where_resolution_is_claimed(fitted):
    """No Stage I: the force alone does not show the contact (the first ~100 nm of a soft
    capsule push back below the noise). The model-based contact (docs/segmentation.md) gives
    the best estimate wherever the capsule model fits the data and its profile closes; it must
    then be within 10 nm. It is claimed as *resolved* only where its stderr is below
    model_contact_max_stderr; elsewhere the onset of force is kept, flagged, and lies after the
    contact."""
    modelled, claimed, errs, se = 0, 0, [], []
    for p, t, r in fitted["cacl2"]:
        found, true = _tip(r, t, "II", "start")
        method = r.quality["contact_method"]
        assert r.stage("II").start_method == method
        if method == "model":
            modelled += 1
            assert abs(found - true) < 10e-9, (p.name, (found - true) * 1e9)
            assert any("capsule-model fit" in w and "assumes" in w for w in r.warnings)
            errs.append(found - true)
            se.append(r.parameters["contact_point"].stderr)
            if r.quality["contact_resolved"]:
                claimed += 1
                assert r.parameters["contact_point"].stderr < 5e-9
            else:
                assert r.parameters["contact_point"].stderr >= 5e-9
                assert any("not claimed as resolved" in w for w in r.warnings), p.name
        else:
            assert method == "force-threshold", p.name
            assert not r.quality["contact_resolved"]
            assert any("contact not resolved" in w and "model-based contact not used" in w
                       for w in r.warnings), p.name
            assert r.quality["model_contact"]["reason"]
            assert found < true, p.name
    # the method must do its job on most curves (all 20 modelled, 17 claimed with the files)
    assert modelled >= 18 and claimed >= 15, (modelled, claimed)
    cover = np.mean(np.abs(errs) < np.array(se))
    assert 0.4 <= cover <= 0.95, cover      # stderr neither far too small nor far too large


def test_cacl2_t_c_reported_only_with_the_model_contact(fitted):
    for p, t, r in fitted["cacl2"]:
        tc = r.parameters["t_c"]
        true = t["contact_model"]["t_c"]
        mc = r.quality["model_contact"]
        if r.quality["contact_method"] == "model":
            assert mc["status"] == "fitted" and mc["t_c_stderr"] > 0
            assert abs(mc["t_c"] - true) < 4 * mc["t_c_stderr"] and \
                abs(mc["t_c"] - true) < 15e-9, (p.name, (mc["t_c"] - true) * 1e9)
        # the reported t_c is the Stage II/III fit's (FE tables: not the generator's Winkler
        # capsule and linear spring); on these curves it is a value or a stated verdict
        assert tc.unit == "m" and (tc.status == "fitted") == (tc.value is not None), p.name


def test_milliq_contact_from_the_double_layer(fitted):
    for p, t, r in fitted["milliq"]:
        assert r.quality["contact_method"] == "double-layer"
        assert r.quality["contact_resolved"] is True
        assert r.stage("I").end_method == r.stage("II").start_method == "double-layer"
        # t_c from the Stage II/III fit (no model-based contact needed here)
        assert "Stage II/III" in (r.parameters["t_c"].model or "")


def test_results_are_valid_json_contract(fitted):
    p, t, r = fitted["milliq"][0]
    d = json.loads(r.to_json())
    assert d["input"]["sha256"] == t["file"]["sha256"]
    assert set(d["parameters"]) >= {"sigma_c", "lambda_D", "contact_point", "E_hertz"}
    assert len(d["curves"]["approach"]["x"]) <= 2000
    assert {s["name"] for s in d["stages"]} == {"I", "II", "III"}


def test_analytic_generator_is_reproducible(tmp_path):
    from afmcell.fitting.synth import generate
    generate(tmp_path, n=2, seed=0, conditions=("milliq",))
    for name in ("milliq_000.csv", "milliq_001.csv"):
        assert (tmp_path / "milliq" / name).read_bytes() == \
            (analytic_curves() / "milliq" / name).read_bytes()


def test_contact_is_the_zero_of_separation(fitted):
    for cond in ("milliq", "cacl2"):
        for p, t, r in fitted[cond]:
            assert r.stage("II").start == 0.0
            if r.stage("I").present:
                assert r.stage("I").end == 0.0
                assert r.stage("I").end_stderr == r.parameters["contact_point"].stderr
