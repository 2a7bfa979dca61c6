"""The bundled sample curves, made by the FE model (issue 4: "regenerate the synthetic
sample_curves/ from it"), and what `afmcell fit` reports on them (issue 6, acceptance 2 and 5).

- layout: 2 x 20 curves with their sidecars and the stored FE runs (``fe_runs.npz``);
- reproducible without the FE: the curves are rewritten byte for byte from the stored runs;
  with ``-m slow`` one stored run is recomputed by the FE;
- the fit on every curve reports sigma_c, t_c, N, p, E_e with an error or a verdict with its
  reason; the paper's two conditions give back what the data determine (docs/inversion.md).
"""
import json

import numpy as np
import pytest

from afmcell.fitting.settings import FitSettings
from afmcell.fitting.synth import load_truth
from afmcell.fitting import synth_fe

from conftest import SAMPLE_CURVES, fit_first_curves

RUNS = SAMPLE_CURVES / "fe_runs.npz"


def _files(cond):
    return sorted((SAMPLE_CURVES / cond).glob("*.csv"))


def test_layout_runs_and_sidecars():
    stored = synth_fe.load_runs(RUNS)
    assert len(stored) == 40
    for cond in ("milliq", "cacl2"):
        files = _files(cond)
        assert len(files) == 20
        for p in files:
            t = load_truth(p)
            cm = t["contact_model"]
            assert cm["model"] == "fe" and "FE model" in t["stand_in"]
            cell, run = stored[(cond, int(p.stem.split("_")[1]))]
            assert cm["t_c"] == pytest.approx(cell["t_c"]) and run["status"] == "ok"


def test_curves_are_rewritten_from_the_stored_runs(tmp_path):
    paths = synth_fe.generate_fe(tmp_path, n=2, seed=0, conditions=("milliq", "cacl2"),
                                 from_runs=RUNS)
    assert len(paths) == 4
    for p in paths:
        q = SAMPLE_CURVES / p.parent.name / p.name
        assert p.read_bytes() == q.read_bytes(), p.name
        side = p.with_name(p.stem + ".truth.json")
        assert json.loads(side.read_text()) == json.loads(
            q.with_name(q.stem + ".truth.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("driver", ["session3", "current"])
def test_one_stored_run_is_what_the_fe_computes(driver):
    """The stored path of cacl2_000 against a fresh FE run of its spec (same mesh). With the
    driver it was made with (``scenes.DRIVER_SESSION3``) the path is reproduced increment by
    increment, forces within 1e-6 above 1 pN; with the current driver (session 4: other
    increments) at the depths both paths share, within 1e-4 above 1 pN (measured 5.3e-5:
    the Newton floor of 1e-16 N on forces of pN)."""
    from afmcell.fe.scenes import DRIVER_SESSION3, SceneSpec
    stored = synth_fe.load_runs(RUNS)
    cell, run = stored[("cacl2", 0)]
    spec = dict(run["spec"])
    keep = set(SceneSpec.__dataclass_fields__)
    kw = {k: v for k, v in spec.items() if k in keep}
    if driver == "session3":
        kw["extra"] = dict(kw.get("extra") or {}, indent=dict(DRIVER_SESSION3))
    fresh = synth_fe.run_fe(SceneSpec(**kw))
    d0, f0 = np.asarray(run["depth"]), np.asarray(run["force"])
    d1, f1 = np.asarray(fresh["depth"]), np.asarray(fresh["force"])
    assert d1[-1] == pytest.approx(d0[-1], rel=1e-12)
    if driver == "session3":
        assert f0.shape == f1.shape
        big = f0 > 1e-12
        assert np.max(np.abs(f1[big] / f0[big] - 1)) < 1e-6
    else:
        i0, i1 = np.nonzero(np.isclose(d0[:, None], d1[None, :], rtol=1e-12, atol=0))
        assert i0.size >= 20                       # the output depths at least
        big = f0[i0] > 1e-12
        assert np.max(np.abs(f1[i1][big] / f0[i0][big] - 1)) < 1e-4


@pytest.fixture(scope="module")
def fitted():
    """Every bundled curve fitted once (fit_file, the cell radius given), on two cores."""
    cases = [(cond, p, load_truth(p)) for cond in ("milliq", "cacl2") for p in _files(cond)]
    results = fit_first_curves((p, FitSettings(cell_radius=t["contact_model"]["R"]))
                               for _, p, t in cases)
    out = {"milliq": [], "cacl2": []}
    for (cond, p, t), r in zip(cases, results):
        out[cond].append((p, t, r))
    return out


def test_every_curve_reports_the_five_parameters(fitted):
    for cond in fitted:
        for p, t, r in fitted[cond]:
            for n in ("sigma_c", "t_c", "N", "p", "E_e"):
                pr = r.parameters[n]
                if pr.status == "fitted":
                    assert pr.value is not None and pr.stderr is not None and pr.stderr > 0
                else:
                    assert pr.status == "not_determinable" and pr.reason, (p.name, n)
            d = json.loads(r.to_json())
            assert d["parameters"]["t_c"]["unit"] == "m"


def test_milliq_sigma_c_and_t_c(fitted):
    """Milli-Q: Stage I resolves the contact, so t_c follows from where Stage III begins;
    sigma_c within 5 %, t_c within 5 % (the FE's capsule film, 4 nm, is in the model)."""
    err_s, err_t, cover = [], [], []
    for p, t, r in fitted["milliq"]:
        sc, tc = r.parameters["sigma_c"], r.parameters["t_c"]
        assert sc.status == "fitted" and tc.status == "fitted", (p.name, tc.reason)
        err_s.append(abs(sc.value / t["parameters"]["sigma_c"]["value"] - 1))
        true = t["contact_model"]["t_c"]
        err_t.append(abs(tc.value / true - 1))
        cover.append(abs(tc.value - true) <= 2 * tc.stderr)
    assert max(err_s) < 0.05 and np.median(err_t) < 0.05 and max(err_t) < 0.08, err_t
    assert np.mean(cover) >= 0.6


def test_cacl2_t_c_is_not_invented(fitted):
    """100 mM CaCl2, Table 1's N: no Stage I and a Stage II of a few pN under 5-20 pN of noise:
    nothing shows where the capsule begins, so t_c is not determinable (the reason names the
    Stage III onset the data do determine), or, where reported, right within its error."""
    for p, t, r in fitted["cacl2"]:
        tc = r.parameters["t_c"]
        true = t["contact_model"]["t_c"]
        if tc.status == "fitted":
            assert abs(tc.value - true) < 3 * tc.stderr + 0.05 * true, (p.name, tc)
        else:
            assert "contact" in tc.reason, (p.name, tc.reason)


def test_table1_N_is_within_the_noise(fitted):
    for cond in fitted:
        for p, t, r in fitted[cond]:
            pr = r.parameters["N"]
            assert pr.status == "not_determinable" and pr.reason, (p.name, pr)


def test_p_and_E_e_never_precise_and_wrong(fitted):
    """One Stage III slope: p and E_e are flagged with the determined stiffness, or, where
    reported, within 3 standard errors + 10 % of the truth."""
    for cond in fitted:
        for p, t, r in fitted[cond]:
            for n in ("p", "E_e"):
                pr = r.parameters[n]
                if pr.status == "fitted":
                    true = t["contact_model"][n]
                    assert abs(pr.value - true) < 3 * pr.stderr + 0.1 * true, (p.name, n, pr)
                else:
                    assert "--fix" in pr.reason, (p.name, n, pr.reason)
