"""Stages II/III in `afmcell fit`: the shipped FE envelope table, the cell model, the fit.

- the envelope table (fe-envelope-t1) against fresh envelope-only FE runs at held-out points
  (one fast point; three more with -m slow), its metadata, its reduction;
- the fit on a synthetic curve made from an envelope-only FE run in series with the gel
  capsule (an independent composition: root-finding on the exact Winkler force and on the FE
  curve), with noise: the Stage III stiffness k and t_c recovered; p / E_e flagged when one
  slope cannot separate them; p recovered with E_e fixed;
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
from scipy.optimize import brentq

from afmcell.errors import ParameterError
from afmcell.fitting import surrogate_cell as cell
from afmcell.fitting.cell_model import CAPSULE_LABEL, CellModel, load_envelope_table
from afmcell.fitting.contact_model import capsule_family
from afmcell.fitting.settings import FitSettings
from afmcell.fitting.stage23 import fit_stage23
from afmcell.fitting.surrogate_store import ENVELOPE_T1_SETTINGS
from afmcell.params import MEDIA
from afmcell.physics.forward import winkler_force
from afmcell.physics.gel import GelParams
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

TRUTH = dict(t_c=200e-9, N=1e24, p=2.5e5, E_e=40e6, R=350e-9)


def _series_truth(params, depth, f_env_curve):
    """Independent composition: for each force, the exact Winkler capsule depth (brentq on
    the closed form) plus the FE envelope's depth (brentq on its monotone curve)."""
    fam = capsule_family(MEDIA["milliq"].c0, R_t=20e-9, half_angle=HALF,
                         gel=GelParams(N=params["N"]))
    em, t_c = fam.eps_max, params["t_c"]
    kw = dict(t_c=t_c, E_c=fam.E_c, eps_max=em, R_t=20e-9, half_angle=HALF)
    d_fe, f_fe = f_env_curve
    Fs = np.geomspace(1e-14, f_fe[-1] * 0.999, 400)
    dc = [brentq(lambda x: winkler_force(x, **kw)[0] - F, 0.0, em * t_c * (1 - 1e-12),
                 xtol=1e-16) for F in Fs]
    de = np.interp(Fs, f_fe, d_fe)
    tot = np.asarray(dc) + de
    return np.interp(depth, tot, Fs, left=0.0)


@pytest.fixture(scope="module")
def fe_curve():
    """Envelope-only FE run (the table's settings, fewer steps) at TRUTH's p, E_e, R."""
    env = load_envelope_table()
    p = dict(env.base_params, p=TRUTH["p"], E_e=TRUTH["E_e"], R=TRUTH["R"])
    d = np.linspace(0.5e-9, 60e-9, 200)
    return d, _fe(p, d, steps=10)


@pytest.fixture(scope="module")
def synthetic(fe_curve):
    """300 points through Stage II into Stage III (below the FE run's deepest force),
    10 pN of white noise."""
    d = np.linspace(1e-9, 0.99 * TRUTH["t_c"] + 10e-9, 300)
    F = _series_truth(TRUTH, d, fe_curve)
    keep = F < fe_curve[1][-1] * 0.95
    d, F = d[keep], F[keep]
    noise = 10e-12
    return d, F, F + np.random.default_rng(4).normal(0, noise, F.size), noise


@pytest.fixture(scope="module")
def model():
    return CellModel(c0=MEDIA["milliq"].c0, R_t=20e-9, half_angle=HALF)


def _k_true(d, F, tc_model):
    sel = d > tc_model
    return np.polyfit(d[sel], F[sel], 1)[0]


def test_cell_model_reproduces_the_independent_composition(synthetic, model):
    d, F, _, _ = synthetic
    m = model(TRUTH, d)
    big = F > 50e-12
    # the table error (< 1 % at held-out points; up to 2 % against this 10-step FE run, whose
    # own depth increments differ), the gel spline (1e-4) and the composition grid (0.25 %)
    assert np.max(np.abs(m[big] / F[big] - 1)) < 0.025


def test_fit_recovers_k_and_t_c_and_flags_p_E_e(synthetic, model):
    d, F, Fn, noise = synthetic
    res = fit_stage23(d, Fn, model, noise=noise, starts=3, seed=1, other_params={"R": 350e-9},
                      model_rel_error=0.006)
    tc = res.parameters["t_c"]
    assert tc.status == "fitted" and abs(tc.value / TRUTH["t_c"] - 1) < 0.05
    k3 = res.models["gel"]["combinations"]["stage3_stiffness"]
    k_true = _k_true(d, F, res.best["t_c"])
    assert abs(k3["value"] / k_true - 1) < 0.05
    for n in ("p", "E_e"):
        p = res.parameters[n]
        if p.status == "not_determinable":
            assert "--fix E_e=115MPa" in p.reason
        else:       # separated by the curvature: then it must be right within its error
            assert abs(p.value - TRUTH[n]) < 4 * p.stderr + 0.1 * TRUTH[n]


def test_fit_recovers_p_with_E_e_fixed(synthetic, model):
    d, F, Fn, noise = synthetic
    res = fit_stage23(d, Fn, model, noise=noise, starts=2, seed=2, fix={"E_e": TRUTH["E_e"]},
                      other_params={"R": 350e-9}, model_rel_error=0.006)
    p = res.parameters["p"]
    assert res.parameters["E_e"].status == "fixed"
    assert p.status == "fitted" and abs(p.value / TRUTH["p"] - 1) < 0.15


def test_a_short_stage3_does_not_separate_p_and_E_e(fe_curve, model):
    """Stage III up to 1 nN only: the slope fixes one combination; p is flagged (the reason
    names the option that fixes it), never reported as precise."""
    d = np.linspace(1e-9, 210e-9, 2000)
    F = _series_truth(TRUTH, d, fe_curve)
    keep = F < 1e-9
    idx = np.linspace(0, keep.sum() - 1, 300).astype(int)
    d, F = d[keep][idx], F[keep][idx]
    Fn = F + np.random.default_rng(7).normal(0, 10e-12, F.size)
    res = fit_stage23(d, Fn, model, noise=10e-12, starts=3, seed=3, other_params={"R": 350e-9},
                      model_rel_error=0.006)
    p = res.parameters["p"]
    assert p.status == "not_determinable" and "--fix" in p.reason
    assert res.parameters["t_c"].status == "fitted"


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


def test_real_curves_never_give_a_determined_p_or_E_e(real_curves):
    from afmcell.errors import MetadataError, NoContactError
    from afmcell.fitting.pipeline import fit_file
    n = 0
    for path in sorted(Path(real_curves).glob("fmt-*")):
        try:
            try:
                results = list(fit_file(path, FitSettings()))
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
    """Time of one forward evaluation (300 depths) and of fit_curve on a sample curve
    (after start-up: the table and the gel material are loaded once per process)."""
    import time
    from afmcell.fitting.pipeline import fit_file
    d = np.linspace(1e-9, 330e-9, 300)
    model(TRUTH, d)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(50):
            model(TRUTH, d)
        best = min(best, (time.perf_counter() - t0) / 50)
    path = ROOT / "sample_curves" / "milliq" / "milliq_001.csv"
    next(fit_file(path, FitSettings()))
    t0 = time.perf_counter()
    r = next(fit_file(path, FitSettings()))
    t_fit = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\ncell model: {best * 1e3:.3f} ms per 300-point curve; fit_curve "
              f"{t_fit:.2f} s ({r.models['gel']['nfev']} model evaluations, 3 starts)")
