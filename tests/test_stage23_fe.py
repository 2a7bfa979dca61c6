"""Stages II/III in `afmcell fit`: the shipped FE envelope table, the cell model, the fit.

- the envelope table (fe-envelope-t1) against fresh envelope-only FE runs at held-out points
  (one fast point; three more with -m slow), its metadata, its reduction;
- the cell model (FE capsule table in series with the FE envelope table) against the stored
  full capsule-on-envelope FE runs of the sample curves (sample_curves/fe_runs.npz);
- the fit on a synthetic curve made from one of those full FE runs, with noise: t_c and the
  Stage III stiffness k recovered, N flagged (Stage II within the noise); p / E_e flagged when
  one slope cannot separate them; p recovered with E_e fixed; `--refine fe` wiring;
- no Stage III: p and E_e not determinable with the reason;
- `afmcell fit --json` on a sample curve carries sigma_c, t_c, N, p, E_e;
- the real curves (cells and gels, no bacterium) never give a determined p or E_e.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.fitting import surrogate_cell as cell
from afmcell.fitting.cell_model import CAPSULE_LABEL, CellModel, load_envelope_table
from afmcell.fitting.settings import FitSettings
from afmcell.fitting.stage23 import fit_stage23
from afmcell.fitting.surrogate_store import ENVELOPE_T1_SETTINGS
from afmcell.params import MEDIA
from afmcell.physics.shell import vella_stiffness

ROOT = Path(__file__).resolve().parents[1]
HALF = math.radians(15.0)
#: measured (docs/inversion.md): the table vs fresh FE, midpoints of the depth grid
TABLE_TOL = 0.01


def _fe(params, depth, steps=ENVELOPE_T1_SETTINGS["steps"]):
    kw = dict(ENVELOPE_T1_SETTINGS, steps=steps)
    return cell.fe_forward(params, depth, **kw)


def _held_out(w, rho):
    env = load_envelope_table()
    return env, env.reduction.expand({"w": w, "rho": rho}, env.base_params)


# --------------------------------------------------------------------------- the table

def test_envelope_table_is_shipped_with_its_metadata():
    env = load_envelope_table()
    m = env.meta
    assert m["forward"] == "fe-envelope-t1"
    assert m["forward_settings"]["mesh"] == "coarse"
    assert m["build"]["n_failed"] == 0
    assert m["afmcell_version"] and m["sha256"] and m["created"]
    assert [a.name for a in env.axes] == ["w", "rho"]
    assert env.base_params["t_e"] == 26e-9 and env.base_params["R_t"] == 20e-9


def test_reduction_round_trip_and_exact_scaling():
    red = cell.EnvelopeStrainReduction()
    base = {"E_e": 115e6, "t_e": 26e-9, "nu": 0.3}
    p = red.expand({"w": 0.2, "rho": 14.0}, base)
    z, fs, ds = red.reduce(p)
    assert z["w"] == pytest.approx(0.2, rel=1e-12) and z["rho"] == pytest.approx(14.0)
    assert fs == pytest.approx(float(vella_stiffness(p["p"], 115e6, 26e-9, p["R"], 0.3)) * 26e-9,
                               rel=1e-13)
    # E_e scales out: other E_e, same coordinates -> same table point
    q = red.expand({"w": 0.2, "rho": 14.0}, dict(base, E_e=20e6))
    assert red.reduce(q)[0]["w"] == pytest.approx(0.2) and q["p"] == pytest.approx(
        p["p"] * 20e6 / 115e6)


def _table_error(w, rho):
    env, p = _held_out(w, rho)
    d, _ = env.check_depths(p)
    f_fe = _fe(p, d)
    return float(np.max(np.abs(env.force(p, d) / f_fe - 1)))


def test_table_matches_fresh_fe_at_a_held_out_point():
    # between the nodes of both axes (w nodes 0.0498 apart, rho log-spaced)
    assert _table_error(0.29, 9.0) < TABLE_TOL


@pytest.mark.slow
@pytest.mark.parametrize("w,rho", [(0.085, 12.0), (0.36, 20.0), (0.52, 27.0)])
def test_table_matches_fresh_fe_slow(w, rho):
    assert _table_error(w, rho) < TABLE_TOL


def test_outside_the_table_is_refused():
    env, p = _held_out(0.3, 9.0)
    with pytest.raises(ParameterError):
        env.force(dict(p, p=2e7), np.array([10e-9]))      # s = p R/(E t) = 1.6 > 0.3


# --------------------------------------------------------------------------- the fit

#: the stored full capsule-on-envelope FE runs behind the bundled sample curves (the paper's
#: two cells, sample_curves/fe_runs.npz, `afmcell generate --forward fe`)
FE_RUNS = ROOT / "sample_curves" / "fe_runs.npz"
#: measured (docs/inversion_history.md, "The cell model against full FE runs"), over the 40
#: stored runs, with the capsule's thinning by turgor: Stage II median of the run worsts
#: 2.0 %, Stage III median of the run medians 1.4 % (without the thinning: 4.3 % and 0.3-1.9
#: nm late); with the Stage III correction (session 12) the II -> III onset, read on a 0.01 nm
#: grid, within 0.25 nm of the FE's (rms 0.11 nm; without it 0.49 nm early, up to 0.62 nm)
STAGE2_TOL, STAGE3_TOL, ONSET_TOL = 0.04, 0.03, 0.4e-9


@pytest.fixture(scope="module")
def stored():
    from afmcell.fitting.synth_fe import load_runs
    return load_runs(FE_RUNS)


def test_cell_model_against_the_stored_full_fe_runs(stored):
    """The two FE tables in series against the full FE of the cell (capsule bonded on the
    pressurised envelope), at the runs' own parameters: Stage III within STAGE3_TOL, the
    II -> III onset within ONSET_TOL."""
    from afmcell.fitting.cell_model import composition_errors
    worst2, med3, shifts = [], [], []
    for (cond, i), (cell_, run) in sorted(stored.items()):
        e = composition_errors(run, cell_, float(run["spec"]["c0"]))
        worst2.append(e["II"]["worst"])
        med3.append(e["III"]["median"])
        shifts.append(e["onset_model"] - e["onset_fe"])
    assert len(med3) == 40
    assert np.median(worst2) < STAGE2_TOL and np.median(med3) < STAGE3_TOL
    assert np.max(np.abs(shifts)) < ONSET_TOL


def _from_run(run, noise=10e-12, seed=4, n=300, f_max=None):
    """Synthetic data from a stored FE run: its path interpolated on ``n`` depths up to
    ``f_max`` (default: 95 % of its last force), white noise."""
    d_fe, f_fe = np.asarray(run["depth"]), np.asarray(run["force"])
    top = f_fe[-1] * 0.95 if f_max is None else f_max
    d_end = float(np.interp(top, f_fe, d_fe))
    d = np.linspace(1e-9, d_end, n)
    F = np.interp(d, np.concatenate([[0], d_fe]), np.concatenate([[0], f_fe]))
    return d, F, F + np.random.default_rng(seed).normal(0, noise, n), noise


def _onset(run):
    """Start value for t_c as the pipeline gives it: the observed II -> III onset + the film."""
    return float(run["depth"][np.nonzero(run["film_force"] > 0)[0][0]]) + 4e-9


@pytest.fixture(scope="module")
def cacl2(stored):
    cell_, run = stored[("cacl2", 0)]
    return cell_, run, CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)


def test_fit_recovers_t_c_and_k_and_flags_p_E_e(cacl2):
    """A full-FE CaCl2 cell (Table 1's N: Stage II of a few pN, below the 10 pN noise), the
    contact known: t_c within 5 %, the Stage III stiffness within 5 %, N flagged as within the
    noise, p / E_e either flagged with the option that fixes one or right within errors."""
    cell_, run, model = cacl2
    d, F, Fn, noise = _from_run(run)
    res = fit_stage23(d, Fn, model, noise=noise, starts=3, seed=1,
                      other_params={"R": cell_["R"]}, model_rel_error=0.04,
                      onset=_onset(run))
    tc = res.parameters["t_c"]
    assert tc.status == "fitted" and abs(tc.value / cell_["t_c"] - 1) < 0.05
    k3 = res.models["gel"]["combinations"]["stage3_stiffness"]
    sel = d > run["depth"][np.nonzero(run["film_force"] > 0)[0][0]] + 2e-9
    k_true = np.polyfit(d[sel], F[sel], 1)[0]
    assert abs(k3["value"] / k_true - 1) < 0.05
    assert res.parameters["N"].status == "not_determinable"
    for n in ("p", "E_e"):
        p = res.parameters[n]
        if p.status == "not_determinable":
            assert "--fix" in p.reason
        else:
            assert abs(p.value - cell_[n]) < 4 * p.stderr + 0.1 * cell_[n]


def test_p_with_E_e_fixed_carries_the_stage3_model_error(cacl2):
    """E_e fixed at the truth. Before session 9 p came out 107 +- 10 kPa for 72 kPa (3.5
    sigma, a strict xfail): at Table 1's turgor strain Stage III hardly depends on p, and the
    cell model's Stage III error was not in p's error. That error, stated as
    E_E_MODEL_REL_ERROR of E_e, is carried to p by d ln p / d ln E_e (about 8 here): p is
    flagged (over the 15 % to which it is reported), and its best value lies within 2 of its
    widened errors of the truth. Carried as P_MODEL_REL_ERROR alone, 2-3 of 60 fits of the
    stored runs had p 27-34 % off at z > 3 (session 12)."""
    from afmcell.fitting.valley import E_E_MODEL_REL_ERROR
    cell_, run, model = cacl2
    d, F, Fn, noise = _from_run(run, seed=5)
    res = fit_stage23(d, Fn, model, noise=noise, starts=2, seed=2, fix={"E_e": cell_["E_e"]},
                      other_params={"R": cell_["R"]}, model_rel_error=0.04,
                      onset=_onset(run))
    p = res.parameters["p"]
    assert res.parameters["E_e"].status == "fixed"
    pe = res.models["gel"]["p_model_error"]
    assert 2.0 < pe["ratio_dlnp_dlnE_e"] < 15.0, pe
    rel = res.verdicts["p"].relative_stderr
    assert rel > abs(pe["ratio_dlnp_dlnE_e"]) * E_E_MODEL_REL_ERROR * 0.999
    assert p.status == "not_determinable" and "exceeds" in p.reason and "--fix" in p.reason
    assert abs(res.best["p"] / cell_["p"] - 1) < 2 * rel


def test_t_c_on_the_p_E_e_valley_gets_its_profile_error(tmp_path):
    """A box-1 Milli-Q cell rewritten from its stored full FE run (seed 1, milliq_021: t_c 160
    nm, N 4.6e22, E_e 175 MPa, p 289 kPa), E_e free: |r(t_c, E_e)| 0.95, so t_c's error is its
    profile along the valley (valley.t_c_e_e_error). That interval, [159.06, 160.62] nm,
    agrees with lmfit's profile (every other parameter re-fitted by lmfit, an independent
    implementation) to 0.05 nm; the Jacobian's linear marginal said +-2.40 nm. The truth,
    160.34 nm, lies inside."""
    from afmcell.fitting import synth_fe
    from afmcell.fitting.pipeline import fit_file
    from afmcell.fitting.synth import load_truth
    synth_fe.generate_fe(tmp_path, n=25, seed=1, box=True, conditions=("milliq",),
                         from_runs=ROOT / "tests" / "data" / "fe_box_runs.npz")
    f = tmp_path / "milliq" / "milliq_021.csv"
    truth = load_truth(f)
    st = FitSettings().with_(cell_radius=truth["parameters"]["R"]["value"])
    r = next(fit_file(f, st))
    tc, entry = r.parameters["t_c"], r.models["gel"]["profiles"]["t_c"]
    assert tc.status == "fitted" and entry["method"] == "valley"
    assert abs(r.correlations["t_c|E_e"]) > 0.9
    assert tc.stderr < 0.5 * entry["jacobian_stderr"]
    ref = next(fit_file(f, st.with_(stage23_profile=True)))
    prof = ref.models["gel"]["profiles"]["t_c"]
    assert "method" not in prof and prof["status"] == "ok"      # lmfit's, not the walk's
    half = 0.5 * (prof["upper"] - prof["lower"])
    assert abs(entry["lower"] - prof["lower"]) < 0.15 * half
    assert abs(entry["upper"] - prof["upper"]) < 0.15 * half
    assert abs(tc.value - truth["contact_model"]["t_c"]) < 2 * tc.stderr


def test_p_statistical_error_with_E_e_fixed_is_the_noise_scatter():
    """The fit's weights hold the model error (4 % of the force) in quadrature with the noise,
    and p carries that error again as its own term (p_model_error). Its statistical part is
    therefore the sandwich's, the weighted estimate's scatter under the noise alone: on 60
    noise draws of an exact cell-model curve (10 pN, Stage III to 12 nN, E_e fixed) ln p
    scatters by 0.0065 and the stated part is 0.0061; the weights' own error, used before
    session 15, was 0.049, 7.5 times the scatter, and fails here."""
    model = CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)
    tr = dict(t_c=250e-9, N=3e24, p=1.0e5, E_e=100e6, R=350e-9)
    d = np.linspace(1e-9, 300e-9, 300)
    F = np.asarray(model(tr, d))
    ln_p, stat, weighted = [], [], []
    for s in range(60):
        Fn = F + np.random.default_rng(100 + s).normal(0, 10e-12, d.size)
        res = fit_stage23(d, Fn, model, noise=10e-12, starts=1, seed=1,
                          fix={"E_e": tr["E_e"]}, other_params={"R": tr["R"]},
                          model_rel_error=0.04, onset=tr["t_c"] - 20e-9, compare=False)
        pe = res.models["gel"]["p_model_error"]
        rel = res.verdicts["p"].relative_stderr
        part = math.sqrt(rel ** 2 - (math.log(10) * pe["model_stderr_log10"]) ** 2)
        ln_p.append(math.log(res.best["p"]))
        stat.append(part)
        weighted.append(part / math.sqrt(pe["noise_only_variance_factor"]))
    scatter = float(np.std(ln_p, ddof=1))
    assert 0.75 < scatter / np.median(stat) < 1.33, (scatter, np.median(stat))
    assert np.median(weighted) > 3 * scatter
    assert abs(np.mean(ln_p) - math.log(tr["p"])) < 3 * scatter / math.sqrt(60) + 0.01


@pytest.mark.slow
def test_p_model_rel_error_is_the_measured_error_of_p_with_E_e_fixed():
    """valley.P_MODEL_REL_ERROR against p fitted with E_e fixed at the truth on the 76 stored
    full FE runs of the two boxes (10 pN white noise, seed 5). With the Stage III correction
    (cell_model.STAGE3_DELAY, session 12) the 68th percentile of the reported p's |error| is
    3.4 % (42 fitted; median 2.5 %, rms 6.8 %: a tail the E_e error carried to p covers),
    below the 4 % the model error states, and the intervals cover 93 % (89 % of 46 since
    session 15, p's statistical part the noise's alone). Without the
    correction: 12.9 %, coverage 26 % (46 fitted), and this fails; so does a p that is fitted
    on fewer than a quarter of the runs."""
    from afmcell.fitting.valley import P_MODEL_REL_ERROR
    from afmcell.fitting.synth_fe import load_runs
    errs, covered = [], []
    for name in ("fe_box_runs.npz", "fe_box_runs_highN.npz"):
        for (cond, i), (cell_, run) in sorted(load_runs(ROOT / "tests" / "data" / name).items()):
            model = CellModel(c0=float(run["spec"]["c0"]), R_t=20e-9, half_angle=HALF)
            d, F, Fn, noise = _from_run(run, seed=5)
            res = fit_stage23(d, Fn, model, noise=noise, starts=2, seed=2,
                              fix={"E_e": cell_["E_e"]}, other_params={"R": cell_["R"]},
                              model_rel_error=0.04, onset=_onset(run))
            p = res.parameters["p"]
            if p.status == "fitted":
                errs.append(p.value / cell_["p"] - 1)
                covered.append(abs(p.value - cell_["p"]) < p.stderr)
    print(f"\np with E_e fixed: {len(errs)} fitted, rms error {math.sqrt(np.mean(np.square(errs))):.4f}, "
          f"coverage {np.mean(covered):.2f}")
    assert len(errs) >= 19, len(errs)
    p68 = float(np.percentile(np.abs(errs), 68))
    assert p68 < P_MODEL_REL_ERROR, p68
    assert np.mean(covered) >= 0.68, np.mean(covered)


def test_a_short_stage3_does_not_separate_p_and_E_e(cacl2):
    """Stage III up to 1 nN only: the slope fixes one combination; p is flagged (the reason
    names the option that fixes it), never reported as precise."""
    cell_, run, model = cacl2
    d, F, Fn, noise = _from_run(run, seed=7, f_max=1e-9)
    res = fit_stage23(d, Fn, model, noise=noise, starts=3, seed=3,
                      other_params={"R": cell_["R"]}, model_rel_error=0.04,
                      onset=_onset(run))
    p = res.parameters["p"]
    assert p.status == "not_determinable" and "--fix" in p.reason
    assert res.parameters["t_c"].status == "fitted"


def test_refine_fe_reports_the_change(cacl2, monkeypatch):
    """``--refine fe`` wiring: with the "FE" replaced by the cell model itself the polish
    changes nothing (beyond the optimiser's tolerance) and says so in models.refine."""
    from afmcell.fitting import _stage23_fit
    from afmcell.fitting.stage23 import fit_stage23 as fit
    cell_, run, model = cacl2
    d, F, Fn, noise = _from_run(run, seed=8)
    first = fit(d, Fn, model, noise=noise, starts=2, seed=1, fix={"E_e": cell_["E_e"]},
                other_params={"R": cell_["R"]}, model_rel_error=0.04, onset=_onset(run))
    warnings = []
    out = _stage23_fit._refine(first, d, Fn, model, noise=noise, fix={"E_e": cell_["E_e"]},
                               other_params={"R": cell_["R"]}, warnings=warnings,
                               max_nfev=20, forward=model, model_rel_error=0.04)
    ref = out.models["refine"]
    assert not warnings and ref["nfev"] <= 20
    for n in ("t_c", "p"):
        assert abs(ref["delta"][n]["relative_change"]) < 0.01
    assert set(ref["refined_best"]) == {"t_c", "N", "p", "E_e"}
    # what the surrogate fit did not determine is held at its optimum (not polished into
    # noise), the fixed E_e stays fixed, and the two models agree at the optimum (same model)
    not_fitted = {n for n in ("t_c", "N", "p") if first.parameters[n].status != "fitted"}
    assert not_fitted and not_fitted <= set(ref["held"]) and "E_e" not in ref["held"]
    assert ref["delta"]["E_e"]["held"] and ref["delta"]["E_e"]["refined"] == cell_["E_e"]
    for n in ref["held"]:
        assert ref["delta"][n]["refined"] == pytest.approx(ref["delta"][n]["surrogate"])
    cmp_ = ref["surrogate_vs_full_at_optimum"]
    assert cmp_["max_rel"] < 1e-12 and cmp_["n_points"] > 10


def test_refine_fe_skipped_with_a_warning_when_t_c_is_not_determined():
    """A CaCl2 sample curve (no Stage I, Stage II in the noise: t_c not determined): ``--refine
    fe`` has no optimum to polish; it says so instead of running (or silently skipping) the FE."""
    from afmcell.fitting.pipeline import fit_file
    from conftest import SAMPLE_CURVES
    r = next(fit_file(SAMPLE_CURVES / "cacl2" / "cacl2_000.csv", FitSettings(refine="fe")))
    assert r.parameters["t_c"].status == "not_determinable"
    assert "refine" not in r.models
    assert any("--refine fe not run" in w for w in r.warnings)


# --------------------------------------------------------------------------- pipeline / CLI

def test_fix_and_prior_settings_parse_units():
    st = FitSettings.from_dict({"fix": {"E_e": "115MPa"}, "priors": {"p": "50kPa:150kPa"},
                                "R": "400nm"})
    assert st.fix == {"E_e": 115e6} and st.priors == {"p": (50e3, 150e3)}
    assert st.cell_radius == pytest.approx(400e-9)
    assert FitSettings.from_dict({"E_e": "115MPa"}).fix == {"E_e": 115e6}   # manifest column
    with pytest.raises(ParameterError):
        FitSettings(fix={"k": 1.0})
    with pytest.raises(ParameterError):
        FitSettings(priors={"p": (2e5, 1e5)})
    with pytest.raises(ParameterError, match="LO:HI"):
        FitSettings(priors={"p": "50kPa"})


def _stage23_fields_ok(params):
    for n in ("sigma_c", "t_c", "N", "p", "E_e"):
        p = params[n]
        assert p["unit"]
        if p["status"] in ("fitted", "fixed"):
            assert p["value"] is not None
            if p["status"] == "fitted":
                assert p["stderr"] is not None
        else:
            assert p["status"] == "not_determinable" and p["reason"]


def _cli(capsys, *args):
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    rc = run_guarded(cli, ["fit", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_json_carries_the_five_parameters(capsys):
    path = ROOT / "sample_curves" / "milliq" / "milliq_001.csv"
    rc, out, err = _cli(capsys, str(path), "--json")
    assert rc == 0, err
    doc = json.loads(out)
    _stage23_fields_ok(doc["parameters"])
    gel = doc["models"]["gel"]
    assert gel["capsule"] == CAPSULE_LABEL and "FE table" in gel["envelope"]
    # the sample curves' Stage III is a linear spring (a stand-in): one slope
    assert doc["parameters"]["p"]["status"] == "not_determinable"
    assert "k = " in doc["parameters"]["p"]["reason"]


def test_cli_fix_E_e(capsys):
    path = ROOT / "sample_curves" / "cacl2" / "cacl2_001.csv"
    rc, out, err = _cli(capsys, str(path), "--json", "--fix", "E_e=115MPa")
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["parameters"]["E_e"]["status"] == "fixed"
    assert doc["parameters"]["E_e"]["value"] == pytest.approx(115e6)
    assert doc["parameters"]["p"]["status"] != "fixed"
    rc, out, err = _cli(capsys, str(path), "--json", "--fix", "E_e")
    assert rc != 0 and "NAME=VALUE" in err and "Traceback" not in err


TRUTH = dict(t_c=200e-9, N=1e24, p=2.5e5, E_e=40e6, R=350e-9)


@pytest.fixture(scope="module")
def model():
    return CellModel(c0=MEDIA["milliq"].c0, R_t=20e-9, half_angle=HALF)


def test_no_stage3_leaves_p_and_E_e_undetermined(model):
    from afmcell.fitting import _stage23_fit
    from afmcell.fitting.results import StageResult
    from afmcell.io.curve import Curve, CurveMetadata
    tr = dict(TRUTH, t_c=400e-9)
    d = np.linspace(1e-9, 250e-9, 200)            # capsule only: the envelope is not reached
    F = model(tr, d) + np.random.default_rng(6).normal(0, 5e-12, d.size)
    stages = (StageResult("I", False, reason="none"), StageResult("II", True, 0.0, -250e-9),
              StageResult("III", False, reason="no steep linear part"))

    class _Fit1:
        status, force_at_contact = "failed", None
    curve = Curve(np.zeros(3), np.zeros(3), np.zeros(3, dtype=np.int8),
                  CurveMetadata(medium="milliq"))
    params, models, *_ = _stage23_fit.run(curve=curve, settings=FitSettings(medium="milliq"),
                                          stages=stages, xr=-d, F=F, noise=5e-12, R_t=20e-9,
                                          half_angle=HALF, fit1=_Fit1())
    for n in ("p", "E_e"):
        assert params[n].status == "not_determinable" and "no Stage III" in params[n].reason
    assert models["gel"]["held_at_table1"] == {"p": 80e3, "E_e": 115e6}


def test_real_curves_never_give_a_determined_p_or_E_e(real_curves, real_fits):
    from afmcell.errors import MetadataError, NoContactError
    from afmcell.fitting.pipeline import fit_file
    n = 0
    for path in sorted(Path(real_curves).glob("fmt-*")):
        try:
            try:
                results, err = real_fits(path.name)    # fit_file(path, FitSettings()), shared
                if err is not None:
                    raise err
            except MetadataError:
                # files without a spring constant / sensitivity: assumed 0.05 N/m, 50 nm/V
                results = list(fit_file(path, FitSettings(), spring_constant=0.05,
                                        sensitivity=50e-9))
        except NoContactError:
            continue            # no contact at all: nothing to invent
        for r in results:
            n += 1
            for name in ("p", "E_e"):
                assert r.parameters[name].status != "fitted", (path.name, r.parameters[name])
    assert n >= 3


@pytest.mark.bench
def test_bench_cell_model_and_fit(model, capsys):
    """Time of one forward evaluation (300 depths), the baseline, and of fit_curve on every
    sample curve after start-up (the tables and the gel material loaded once per process):
    CPU (process time) and wall per curve, median and worst per bath, and as a multiple of the
    forward evaluation measured in the same process (the issue's target: under 1 s a curve)."""
    import time
    from afmcell.fitting.pipeline import fit_file
    d = np.linspace(1e-9, 330e-9, 300)
    model(TRUTH, d)
    # 50 distinct cells (the model keeps the last few curves: a repeated point is a lookup)
    cells = [{**TRUTH, "t_c": TRUTH["t_c"] * (1 + 1e-3 * i), "p": TRUTH["p"] * (1 + 1e-3 * i)}
             for i in range(50)]
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for c in cells:
            model(c, d)
        best = min(best, (time.perf_counter() - t0) / len(cells))
    next(fit_file(ROOT / "sample_curves" / "milliq" / "milliq_001.csv", FitSettings()))
    lines = []
    for bath in ("milliq", "cacl2"):
        cpu, wall = [], []
        for path in sorted((ROOT / "sample_curves" / bath).glob("*.csv")):
            t0, c0 = time.perf_counter(), time.process_time()
            next(fit_file(path, FitSettings()))
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        assert cpu, bath
        lines.append(f"{bath}: {len(cpu)} curves, CPU median {np.median(cpu):.2f} s, worst "
                     f"{max(cpu):.2f} s; wall median {np.median(wall):.2f} s, worst "
                     f"{max(wall):.2f} s; median = {np.median(wall) / best:.0f} forward "
                     "evaluations")
    with capsys.disabled():
        print(f"\ncell model: {best * 1e3:.3f} ms per 300-point curve (the baseline)")
        for line in lines:
            print("fit_curve " + line)
