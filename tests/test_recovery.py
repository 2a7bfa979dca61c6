"""The recovery study machinery (afmcell.fitting.recovery, `afmcell bench recovery`) and the
surrogate-vs-FE benchmark (`afmcell bench surrogate`) on the stored FE runs of the samples."""
import json

import math

import numpy as np
import pytest

from afmcell.fitting import recovery

from conftest import SAMPLE_CURVES


def _row(t_c, se, true=100e-9, status="fitted"):
    p = {"status": status, "value": t_c, "stderr": se}
    if status == "fitted":
        p.update(rel_error=(t_c - true) / true, covered=abs(t_c - true) <= se)
    return {"file": "x", "truth": {"t_c": true}, "params": {"t_c": p}}


def test_summary_counts_medians_and_coverage():
    rows = [_row(101e-9, 2e-9), _row(97e-9, 2e-9), _row(110e-9, 20e-9), _row(104e-9, 1e-9),
            _row(None, None, status="not_determinable")]
    s = recovery.summarise(rows)["params"]["t_c"]
    assert s["n_fitted"] == 4 and s["n_not_determinable"] == 1
    assert s["median_abs_error"] == pytest.approx(np.median([0.01, 0.03, 0.10, 0.04]))
    assert s["worst_abs_error"] == pytest.approx(0.10)
    assert s["coverage_68"] == pytest.approx(0.5)          # 101 and 110 are covered
    assert s["median_ok"] is True and s["coverage_ok"] is False
    text = recovery.format_summary(recovery.summarise(rows))
    assert "t_c" in text and "MISSED" in text


def test_bench_recovery_cli_on_two_curves(tmp_path, capsys):
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    from afmcell.fitting.synth import generate
    generate(tmp_path / "c", n=1, seed=0)
    rc = run_guarded(cli, ["bench", "recovery", str(tmp_path / "c"), "--json",
                           "-o", str(tmp_path / "rows.json")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    summary = json.loads(out.out)
    assert summary["n_curves"] == 2 and set(summary["params"]) >= {"sigma_c", "t_c", "N"}
    rows = json.loads((tmp_path / "rows.json").read_text())["rows"]
    assert {r["file"] for r in rows} == {"milliq_000.csv", "cacl2_000.csv"}


def test_bench_surrogate_on_the_stored_sample_runs():
    """The cell surrogate against the 40 stored full FE runs of the sample curves: the rows of
    the error-vs-time table exist for both stages, errors are finite, times positive."""
    from afmcell.fitting.surrogate_bench import bench_cell_model
    res = bench_cell_model(SAMPLE_CURVES / "fe_runs.npz", ladder=(("cubic", 400),))
    stages = {r["stage"]: r for r in res["rows"]}
    assert set(stages) == {"II", "III"} and res["n_runs"] == 40
    for r in stages.values():
        assert 0 <= r["median"] <= r["median_of_worst"] <= r["worst"]
        assert r["median_of_worst"] < 0.2 and r["time_per_curve_s"] > 0


BOX_RUNS = SAMPLE_CURVES.parent / "tests" / "data" / "fe_box_runs.npz"
#: 26 full FE runs with N 1e24-1e25 (synth_fe.BOX_HIGH_N; `afmcell generate --forward fe
#: --box-name high-n -n 13 --seed 2`): the recovery of N where Stage II stands above the noise
HIGH_N_RUNS = BOX_RUNS.with_name("fe_box_runs_highN.npz")


def test_cell_model_against_full_fe_runs_with_high_n():
    """The composition (capsule table with its 1e25 row, in series with the envelope table)
    against the 26 full capsule-on-envelope FE runs with N 1e24-1e25, at their own parameters.
    Measured (docs/inversion_history.md, session 5), cubic, n = 400: Stage II median of run medians
    0.89 %, median of run worsts 3.4 %, worst 17 %; Stage III 1.1 %, 7.8 %, 23 %. The worst
    points are the last 3-6 nm before the film contact of thick capsules at N >= 2e24, where
    the FE force rises above the table's (the table's depth grid, 0.027 of t_c - h_f apart
    there, and its 40-step runs do not resolve that rise)."""
    from afmcell.fitting.surrogate_bench import bench_cell_model
    res = bench_cell_model(HIGH_N_RUNS, ladder=(("cubic", 400),))
    assert res["n_runs"] == 26 and not res["skipped"] and not res["failed_runs"]
    st = {r["stage"]: r for r in res["rows"]}
    assert st["II"]["n_runs"] == 26 and st["III"]["n_runs"] == 26
    assert st["II"]["median"] < 0.015 and st["III"]["median"] < 0.02
    assert st["II"]["median_of_worst"] < 0.05 and st["III"]["median_of_worst"] < 0.10
    assert st["II"]["worst"] < 0.25 and st["III"]["worst"] < 0.30
    # where the Stage II force is hundreds of pN (N >= 2e24) the typical error stays at 1-2 %
    hi = [e for e in res["detail"].values() if e["cell"]["N"] >= 2e24]
    assert len(hi) == 14
    assert np.median([e["II"]["median"] for e in hi]) < 0.02


def _stage3_against_fe(path, stage3):
    """Per stored run: the cell model's Stage III slope against the full FE's (linear fits
    from the FE's II -> III onset + 5 nm; relative, signed) and the run's worst Stage III
    point (composition_errors, from the onset + 3 nm)."""
    from afmcell.fitting.cell_model import CellModel, composition_errors, run_params
    from afmcell.fitting.synth_fe import load_runs
    from afmcell.params import medium
    slopes, worst = [], []
    for (cond, _), (cell, run) in sorted(load_runs(path).items()):
        if isinstance(run, str):
            continue
        m = CellModel(c0=medium(cond).c0, R_t=20e-9, half_angle=math.radians(15),
                      stage3=stage3)
        D, F = np.asarray(run["depth"]), np.asarray(run["force"])
        sel = D > D[np.nonzero(np.asarray(run["film_force"]) > 0)[0][0]] + 5e-9
        fm = m(run_params(cell, run.get("spec", {})), D)
        slopes.append(np.polyfit(D[sel], fm[sel], 1)[0] / np.polyfit(D[sel], F[sel], 1)[0] - 1)
        worst.append(composition_errors(run, cell, medium(cond).c0, model=m)["III"]["worst"])
    return np.array(slopes), np.array(worst)


def test_stage3_correction_holds_on_the_held_out_high_n_runs():
    """cell_model.STAGE3_DELAY / STAGE3_DECAY and the decay's law were fitted on the 50 box-1
    runs alone (session 13). On the 26 high-N runs, held out: the Stage III slope's deficit
    against the full FE, -1.40 % (median) without the correction, is within 1.1 % with it
    (measured -0.90 %; -0.63 % with session 12's constant decay), and the median over runs of
    the worst Stage III point falls to a third (7.1 -> 1.8 %; 3.6 % in session 12)."""
    s0, w0 = _stage3_against_fe(HIGH_N_RUNS, (0.0, 0.0))
    s1, w1 = _stage3_against_fe(HIGH_N_RUNS, None)
    assert len(s1) == 26
    assert np.median(s0) < -0.012                       # the deficit is there without it
    assert abs(np.median(s1)) < 0.011, np.median(s1)
    assert np.median(w1) < 0.35 * np.median(w0), (np.median(w0), np.median(w1))


def test_stage3_correction_holds_on_the_sample_runs():
    """The 40 sample-curve runs (the paper's two cells, sample_curves/fe_runs.npz), held out:
    the median run's worst Stage III point 11.0 % without the correction, 1.5 % with it
    (2.0 % in session 12); the worst of all 2.8 % (3.8 %); 3 runs of 40 with a point beyond
    2 % (21)."""
    _, w0 = _stage3_against_fe(SAMPLE_CURVES / "fe_runs.npz", (0.0, 0.0))
    _, w1 = _stage3_against_fe(SAMPLE_CURVES / "fe_runs.npz", None)
    assert len(w1) == 40 and np.median(w0) > 0.08
    assert np.median(w1) < 0.018 and w1.max() < 0.03, (np.median(w1), w1.max())
    assert (w1 > 0.02).sum() <= 4


def test_stage3_decay_and_the_plain_series():
    """The correction: beyond the capsule's compaction the model's force comes later (the
    compacted capsule's yield, up to STAGE3_DELAY) and rejoins the uncorrected one a few
    decay lengths deeper; Stage II is untouched. The decay length grows as t_c^0.41 and
    shrinks by e for every STAGE3_DECAY_K3 of K_III - 1: on a dense capsule's wall the
    correction is gone. The plain series (coupling=False) does not carry it."""
    from afmcell.fitting.cell_model import (CellModel, STAGE3_DECAY, STAGE3_DECAY_K3,
                                            STAGE3_DELAY, stage3_decay)
    from afmcell.params import medium
    assert stage3_decay(200e-9, 1.0) == pytest.approx(STAGE3_DECAY, rel=1e-12)
    assert stage3_decay(400e-9, 1.0) / STAGE3_DECAY == pytest.approx(2 ** 0.41, rel=1e-12)
    assert stage3_decay(200e-9, 1 + STAGE3_DECAY_K3) == pytest.approx(STAGE3_DECAY / math.e)
    cell = {"t_c": 200e-9, "N": 2e23, "p": 1e5, "E_e": 1e8, "R": 350e-9}
    d = np.linspace(1e-9, 300e-9, 600)
    kw = dict(c0=medium("cacl2").c0, R_t=20e-9, half_angle=math.radians(15))
    on, off = CellModel(**kw)(cell, d), CellModel(stage3=(0.0, 0.0), **kw)(cell, d)
    i3 = int(np.argmax(off > 0.3e-9))                   # early Stage III
    slope = (off[i3 + 1] - off[i3 - 1]) / (d[i3 + 1] - d[i3 - 1])
    lag = (off[i3] - on[i3]) / slope                     # the depth by which it is later
    assert 0.5 * STAGE3_DELAY < lag < 1.05 * STAGE3_DELAY, lag
    deep = d > d[i3] + 8 * STAGE3_DECAY
    assert deep.sum() > 10 and np.max(np.abs(on[deep] / off[deep] - 1)) < 0.002
    assert np.allclose(on[: i3 - 40], off[: i3 - 40], rtol=1e-12)     # Stage II untouched
    dense = dict(cell, N=3e25)                           # K_III 1.087: L 10 fm
    assert CellModel(**kw).wall(dense)["K_III"] > 1.08
    assert np.allclose(CellModel(**kw)(dense, d), CellModel(stage3=(0.0, 0.0), **kw)(dense, d),
                       rtol=1e-9)
    from afmcell.errors import ParameterError
    for bad in ((0.7e-9,), (0.7e-9, -1e-9), (math.nan, 8e-9)):
        with pytest.raises(ParameterError, match="stage3"):
            CellModel(stage3=bad, **kw)
    plain = dict(kw, coupling=False)
    assert np.allclose(CellModel(**plain)(cell, d),
                       CellModel(stage3=(0.0, 0.0), **plain)(cell, d), rtol=1e-12)


def test_bench_recovery_fix_truth_scores_p_with_E_e_known(tmp_path, capsys):
    """`afmcell bench recovery --fix-truth E_e`: E_e is fixed at each curve's truth, so it is
    reported fixed (never scored), and the run records what was fixed."""
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    from afmcell.fitting import synth_fe
    if not BOX_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs.npz is not present")
    synth_fe.generate_fe(tmp_path / "c", n=2, seed=1, box=True, from_runs=BOX_RUNS,
                         conditions=("cacl2",))
    rc = run_guarded(cli, ["bench", "recovery", str(tmp_path / "c"), "--json",
                           "--fix-truth", "E_e", "-o", str(tmp_path / "rows.json")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    res = json.loads((tmp_path / "rows.json").read_text())
    assert res["fix_truth"] == ["E_e"]
    for r in res["rows"]:
        e = r["params"]["E_e"]
        assert e["status"] == "fixed" and e["value"] == pytest.approx(r["truth"]["E_e"])
    assert json.loads(out.out)["params"]["E_e"]["n_fitted"] == 0
    rc = run_guarded(cli, ["bench", "recovery", str(tmp_path / "c"), "--fix-truth", "R"])
    assert rc == 2


@pytest.mark.slow
def test_recovery_on_fe_made_curves_over_the_box(tmp_path):
    """Issue 6, acceptance 1: 50 cells drawn over the recovery box (synth_fe.BOX: t_c, N, p,
    E_e, R; two baths), their FE runs stored in tests/data (`afmcell generate --forward fe
    --box -n 25 --seed 1`), rewritten as noisy curves (5-20 pN, tilt, double layer) and
    fitted. Where a parameter is reported its median error meets the issue's targets, and no
    parameter is reported wrong by more than 5 standard errors in more than 10 % of the
    curves; what is not determined says so (docs/inversion_history.md has the measured table)."""
    from afmcell.fitting import synth_fe
    if not BOX_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs.npz is not present")
    synth_fe.generate_fe(tmp_path, n=25, seed=1, box=True, from_runs=BOX_RUNS)
    res = recovery.run_recovery(tmp_path)
    s = res["summary"]["params"]
    assert res["summary"]["n_curves"] == 50 and res["summary"]["n_errors"] == 0
    # measured (docs/inversion_history.md): sigma_c 0.44 %, t_c 0.66 %, E_e 7.1 % median error where
    # fitted; N never (Stage II within the noise up to 1e24 m^-3), p in 2 of 50
    assert s["sigma_c"]["n_fitted"] >= 20 and s["sigma_c"]["median_abs_error"] < 0.05
    assert s["t_c"]["n_fitted"] >= 20 and s["t_c"]["median_abs_error"] < 0.05
    # 68 % coverage (session 6, post-contact term d^1.5 + d^2 in the Stage I fit): sigma_c
    # 60 % (15 of 25), t_c 68 % (17 of 25); over 200 curves (4 noise seeds of the same runs)
    # 62 % and 72 %, pull std 1.04 and 0.92 (docs/inversion_history.md, "Interval coverage")
    assert _covers(s["sigma_c"]) and _covers(s["t_c"])
    # Stage III on all 50 (the segmentation's short-Stage-III pass): E_e fitted on 40, 6.7 %,
    # coverage 75 % (session 6: the 10 others have p at the box's 500 kPa bound, which E_e
    # compensates, and are flagged; on them E_e had been 3-20 % low with wide intervals).
    # Where |r(p, E_e)| > 0.99 the Jacobian's linear marginal over the curved p-E_e valley is
    # too wide (89 %, pull std 0.54 there over 189 curves); the profile covers 68 %
    assert s["E_e"]["n_fitted"] >= 35 and s["E_e"]["median_abs_error"] < 0.10
    # 0.91 of 22 in session 12 (E_e 5.2 % off at the median; the five noise seeds of this box
    # 59-91 %, pooled 75 %, docs/inversion.md): one seed's binomial error is about 0.1
    assert 0.6 <= s["E_e"]["coverage_68"] <= 0.95
    assert s["N"]["n_fitted"] + s["N"]["n_not_determinable"] == 50
    for n in recovery.TARGETS:
        z = [r["params"][n].get("z") for r in res["rows"] if n in r.get("params", {})
             and r["params"][n]["status"] == "fitted" and r["params"][n].get("z") is not None]
        assert np.mean(np.abs(z) > 5) <= 0.1 if z else True, (n, z)


@pytest.fixture(scope="module")
def high_n_recovery(tmp_path_factory):
    from afmcell.fitting import synth_fe
    if not HIGH_N_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_highN.npz is not present")
    out = tmp_path_factory.mktemp("high_n")
    synth_fe.generate_fe(out, n=13, seed=2, box="high-n", from_runs=HIGH_N_RUNS)
    return recovery.run_recovery(out)


def _z(res, name):
    return [r["params"][name]["z"] for r in res["rows"] if name in r.get("params", {})
            and r["params"][name]["status"] == "fitted" and r["params"][name].get("z") is not None]


@pytest.mark.slow
def test_recovery_of_n_where_stage2_stands_above_the_noise(high_n_recovery):
    """Issue 6, acceptance 1, for N: the 26 high-N cells (N 1e24-1e25, both baths) rewritten
    as noisy curves (5-20 pN, tilt, double layer) and fitted, the cell radius given. Measured
    (docs/inversion_history.md, session 5, with the Stage I residual baseline carried under the
    contact): N fitted in 17 of 26 (the 9 others flagged: Stage II peaks at 0.6-2.4x the
    noise, or N's error is over 50 %), median error 1.5 %, worst 52 %, coverage 65 %;
    t_c 1.1 % (22), E_e 6.6 % (23), sigma_c 1.0 % (12: Stage I found on 12 of 13 Milli-Q).
    Session 6 (the double layer free where Stage I is not segmented; a p/E_e bound-hitter
    blocks its partner; the Stage I post-contact term d^1.5 + d^2): see the asserts and
    docs/inversion_history.md, "Interval coverage" and "milliq_001"; no |z| > 5 left."""
    res = high_n_recovery
    s = res["summary"]["params"]
    assert res["summary"]["n_curves"] == 26 and res["summary"]["n_errors"] == 0
    # N: the issue's target (median error < 20 %) where N is reported
    assert s["N"]["n_fitted"] >= 15 and s["N"]["median_abs_error"] < 0.20
    assert s["N"]["n_fitted"] + s["N"]["n_not_determinable"] == 26
    # every N not reported is flagged with a reason
    for r in res["rows"]:
        pN = r["params"]["N"]
        assert pN["status"] == "fitted" or pN.get("reason"), r["file"]
    assert s["t_c"]["n_fitted"] >= 20 and s["t_c"]["median_abs_error"] < 0.05
    assert _covers(s["t_c"])
    # E_e (session 6, after the merges): 18 fitted, 4.9 %, coverage 67 %; the 8 others are
    # flagged: p at the box's 500 kPa bound (6; E_e compensates it) or |r(p, E_e)| > 0.99 (2)
    assert s["E_e"]["n_fitted"] >= 15 and s["E_e"]["median_abs_error"] < 0.10
    # 0.91 of 22 in session 12 (E_e 5.2 % off at the median; the five noise seeds of this box
    # 59-91 %, pooled 75 %, docs/inversion.md): one seed's binomial error is about 0.1
    assert 0.6 <= s["E_e"]["coverage_68"] <= 0.95
    assert s["sigma_c"]["n_fitted"] >= 10 and s["sigma_c"]["median_abs_error"] < 0.05
    # session 6: 75 % (9 of 12; 64 % over 64 curves, 5 noise seeds), was 50 %: the Stage I
    # fit's post-contact term d^2 alone read the capsule's d^1.5 start as a higher plateau
    assert _covers(s["sigma_c"])
    # no t_c reported wrong by more than 5 standard errors (before session 6 milliq_001, N
    # 9.7e24 with no Stage I found, gave t_c +119 % at z = 70: its double-layer tail read as
    # capsule; test_double_layer_tail_merged_with_stage2_is_not_read_as_capsule)
    assert sum(abs(z) > 5 for z in _z(res, "t_c")) == 0


def _covers(stats, target=0.68) -> bool:
    """A 68 % interval's coverage on these curves is consistent with 68 %: within two binomial
    standard deviations for the number of fitted curves (13-25 here, so +-0.19-0.26; a bound
    of 60-76 % on 22 curves admits 14-16 covered only, and one noise seed of the same cells
    moves it by 2-4 curves). The issue's 60-76 % is measured over 200 + 130 curves (5 and 4
    noise seeds, docs/inversion_history.md, session 7): that is where it is held to."""
    n, c = stats["n_fitted"], stats["coverage_68"]
    return n > 0 and abs(c - target) <= 2.0 * np.sqrt(target * (1 - target) / n)


@pytest.mark.slow
def test_n_intervals_cover_the_truth_as_the_issue_asks(high_n_recovery):
    """N's 68 % intervals cover the truth in 60-76 % of the fitted cases (measured: 11 of 17,
    65 %), and at most 10 % are off by more than 5 standard errors (measured: 1 of 17,
    milliq_001). Before the Stage I residual baseline was carried under the contact every
    Milli-Q N came out 4-24 % low (0 of 8 covered, 41 % overall): that baseline, a few pN at
    the contact, is 10-50 % of the capsule's force at N ~ 1e24."""
    s = high_n_recovery["summary"]["params"]["N"]
    assert _covers(s)
    assert np.mean(np.abs(_z(high_n_recovery, "N")) > 5) <= 0.1


def _stored_fe_fits(tmp_path, runs, condition, names, *, n, seed, box):
    """Curves made from stored full FE runs (``synth_fe.generate_fe(..., from_runs=runs)``,
    one bath) and fitted with their cell radius: ``{name: (result, truth)}``; skipped where the
    runs file is absent."""
    from afmcell.fitting import synth_fe
    from afmcell.fitting.pipeline import fit_file
    from afmcell.fitting.settings import FitSettings
    from afmcell.fitting.synth import load_truth
    if not runs.exists():
        pytest.skip(f"tests/data/{runs.name} is not present")
    synth_fe.generate_fe(tmp_path, n=n, seed=seed, box=box, from_runs=runs,
                         conditions=(condition,))
    out = {}
    for name in names:
        path = tmp_path / condition / f"{name}.csv"
        truth = load_truth(path)
        out[name] = (next(fit_file(path, FitSettings(cell_radius=truth["contact_model"]["R"]))),
                     truth)
    return out


def test_double_layer_tail_merged_with_stage2_is_not_read_as_capsule(tmp_path):
    """The high-N box's milliq_001 (N 9.7e24, t_c 227 nm, Eq. 20 231 pN at contact with a
    100 nm Debye length, noise 19 pN): the double layer's tail and the stiff capsule make one
    rise, so the segmentation finds no Stage I and takes the contact at the onset of force,
    133 nm early. Before session 6 the fit read the tail as capsule: t_c 495 +- 4 nm. With the
    double layer free in the Stage II/III fit (it ran without one), the tail is found: Stage I
    present, sigma_c within 10 %, the contact within 10 nm, t_c within 3 standard errors and
    5 %. N (9.7e24) was at the box's 1e25 bound and flagged until session 10; with the box to
    1e27 it is fitted: 1.002e25 +- 2.1e23 (+3.0 %, z = 1.4)."""
    res, truth = _stored_fe_fits(tmp_path, HIGH_N_RUNS, "milliq", ["milliq_001"], n=2, seed=2,
                                 box="high-n")["milliq_001"]
    cm = truth["contact_model"]
    assert res.quality["contact_method"] == "double-layer-joint"
    assert res.stage("I").present
    j = res.models["gel"]["double_layer_joint"]
    assert j["force_at_contact"] > 5 * j["stderr"]
    sc = res.parameters["sigma_c"]
    assert sc.status == "fitted" and "joint" in sc.model
    assert sc.value == pytest.approx(truth["parameters"]["sigma_c"]["value"], rel=0.10)
    cp = res.parameters["contact_point"]
    assert abs(cp.value - truth["contact_tip_position"]["value"]) < 10e-9
    tc = res.parameters["t_c"]
    assert tc.status == "fitted"
    assert abs(tc.value - cm["t_c"]) < min(3 * tc.stderr, 0.05 * cm["t_c"])
    n = res.parameters["N"]
    assert n.status == "fitted"
    assert abs(n.value - cm["N"]) < min(3 * n.stderr, 0.05 * cm["N"])


def test_noise_seed_rewrites_the_same_fe_cells_with_new_noise(tmp_path):
    """synth_fe.generate_fe(noise_seed=): the cells (and so the stored FE runs) from ``seed``,
    the noise, tilt, instrument and sigma_c from ``noise_seed`` (the interval-coverage study of
    docs/inversion.md on 330 curves from 76 stored runs); ``noise_seed = seed`` writes the
    same files; the truth records both seeds."""
    from afmcell.fitting import synth_fe
    from afmcell.fitting.synth import load_truth
    if not HIGH_N_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_highN.npz is not present")
    kw = dict(n=2, seed=2, box="high-n", from_runs=HIGH_N_RUNS, conditions=("milliq",))
    a = synth_fe.generate_fe(tmp_path / "a", **kw)
    b = synth_fe.generate_fe(tmp_path / "b", noise_seed=2, **kw)
    c = synth_fe.generate_fe(tmp_path / "c", noise_seed=7, **kw)
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    for pa, pc in zip(a, c):
        ta, tc = load_truth(pa), load_truth(pc)
        assert ta["contact_model"] == tc["contact_model"]          # the same FE cell and run
        assert tc["cell_seed"] == 2 and tc["noise_seed"] == 7 and "noise_seed" not in ta
        na, nc = (t["parameters"]["noise_rms"]["value"] for t in (ta, tc))
        assert na != nc and pa.read_bytes() != pc.read_bytes()


N25_27_RUNS = BOX_RUNS.with_name("fe_box_runs_n25_27.npz")


def test_wall_validity_flags_a_stiffening_capsule_and_leaves_the_others():
    """_verdicts._wall_validity: a fitted cell whose capsule stiffens the wall beyond
    K_II_VALID reports no t_c, N, p, E_e (a fixed one stays fixed), and the stiffening is
    recorded; below it nothing changes."""
    from types import SimpleNamespace
    from afmcell.fitting._validity import K_II_VALID
    from afmcell.fitting._verdicts import _wall_validity
    from afmcell.fitting.results import ParamResult
    params = {n: ParamResult(n, 1.0, "", "fitted", stderr=0.1) for n in ("t_c", "N", "p")}
    params["E_e"] = ParamResult("E_e", 1e8, "Pa", "fixed")
    for k2, flagged in ((K_II_VALID * 1.5, True), (K_II_VALID / 1.5, False)):
        model = SimpleNamespace(wall=lambda best, k2=k2: {"K_II": k2, "K_III": 1.2, "E_c": 3e5})
        gel, warnings = {}, []
        out = _wall_validity(params, model, {}, gel, warnings)
        assert gel["wall"]["K_II"] == k2 and gel["wall"]["K_II_valid_max"] == K_II_VALID
        assert out["E_e"].status == "fixed"
        for n in ("t_c", "N", "p"):
            assert (out[n].status == "not_determinable") is flagged
            if flagged:
                assert "stiffens the wall" in out[n].reason and "0.3 MPa" in out[n].reason
        assert bool(warnings) is flagged


def test_wall_validity_counts_the_error_of_k_ii():
    """_wall_validity flags a fit whose K_II is within two standard errors of K_II_VALID, the
    error from the fitted parameters' relative errors and correlations (linearised in the
    logarithms): a wall K_II = 2.5 (E_e / 1e8)^-1/2 (t_c / 100 nm)^1/2 has dK/dln = -+1.25;
    with both errors 12 % it is flagged when the two are anticorrelated (sigma_K 0.3, K + 2
    sigma 3.1), not when they are independent (0.21: 2.92) or move together (0); K_II and
    its error are recorded."""
    from types import SimpleNamespace
    from afmcell.fitting._validity import K_II_VALID
    from afmcell.fitting._verdicts import _wall_validity
    from afmcell.fitting.results import ParamResult

    def wall(best):
        return {"K_II": 2.5 * (best["E_e"] / 1e8) ** -0.5 * (best["t_c"] / 1e-7) ** 0.5,
                "K_III": 1.1, "E_c": 3e5}
    model = SimpleNamespace(wall=wall)
    best = {"t_c": 1e-7, "N": 1e25, "p": 5e4, "E_e": 1e8}
    params = {n: ParamResult(n, best[n], "", "fitted", stderr=0.2 * best[n]) for n in best}
    ident = {n: {"relative_stderr": 0.12} for n in ("t_c", "E_e")}
    for rho, flagged in ((-1.0, True), (1.0, False), (0.0, False)):
        gel, warnings = {"identifiability": ident}, []
        out = _wall_validity(params, model, best, gel, warnings, {"t_c|E_e": rho})
        se = gel["wall"]["K_II_stderr"]
        assert gel["wall"]["K_II"] == pytest.approx(2.5)
        assert se == pytest.approx(1.25 * 0.12 * math.sqrt(2 - 2 * rho), abs=1e-3)
        assert (out["t_c"].status == "not_determinable") is flagged, (rho, se)
        if flagged:
            assert "within two standard errors" in out["t_c"].reason
            assert f"the {K_II_VALID:g}x" in out["t_c"].reason


def test_strain_validity_flags_a_fit_beyond_the_validated_turgor_strain():
    """_strain_validity: a fitted cell whose turgor strain p R/(E_e t_e) exceeds S_VALID (0.15,
    where the composed model stops being validated against the full FE) reports no t_c, N, p,
    E_e (a fixed one stays fixed), with the strain in the reason and in gel["turgor_strain"];
    below it nothing changes. The 6 dense Milli-Q mimics of docs/inversion.md sit at 0.30."""
    from types import SimpleNamespace
    from afmcell.fitting._validity import S_VALID
    from afmcell.fitting._verdicts import _strain_validity
    from afmcell.fitting.results import ParamResult
    model = SimpleNamespace(base={"t_e": 26e-9})
    params = {n: ParamResult(n, 1.0, "", "fitted", stderr=0.1) for n in ("t_c", "N", "p")}
    params["E_e"] = ParamResult("E_e", 1e7, "Pa", "fixed")
    for E_e, flagged in ((1e7, True), (1e8, False)):
        best = {"t_c": 2e-7, "N": 5e24, "p": 2e5, "E_e": E_e, "R": 4e-7}
        gel, warnings = {}, []
        out = _strain_validity(params, model, best, gel, warnings)
        s = 2e5 * 4e-7 / (E_e * 26e-9)
        assert gel["turgor_strain"]["value"] == pytest.approx(s)
        assert gel["turgor_strain"]["valid_max"] == S_VALID
        assert out["E_e"].status == "fixed" and bool(warnings) is flagged
        for n in ("t_c", "N", "p"):
            assert (out[n].status == "not_determinable") is flagged
        if flagged:
            assert f"{s:.3g}" in out["t_c"].reason and "turgor strain" in out["t_c"].reason


def test_dense_capsules_above_1e25_recovered_or_flagged(tmp_path):
    """The fit's box reaches N = 1e27 (session 10). Two stored full FE cells of
    tests/data/fe_box_runs_n25_27.npz (seed 4), Milli-Q: milliq_001 (N 1.4e25, t_c 155 nm,
    its wall stiffened K_II = 1.14 by the capsule, inside the validated model) comes back,
    t_c within 5 % and N within 10 % (with the 1e25 box: t_c +131 %, N -54 %, z 32 and -49);
    milliq_000 (N 1.1e26, t_c 382 nm, K_II 6.9: the composition is 50 % off the FE there)
    reports t_c, N, p, E_e not determinable, with the wall's stiffening as the reason."""
    from afmcell.fitting import synth_fe
    fits = _stored_fe_fits(tmp_path, N25_27_RUNS, "milliq", ["milliq_001", "milliq_000"], n=5,
                           seed=4, box={**synth_fe.BOX, "N": (1e25, 1e27, "log")})
    res, truth = fits["milliq_001"]
    cm = truth["contact_model"]
    assert res.models["gel"]["wall"]["K_II"] < 1.5
    for n, tol in (("t_c", 0.05), ("N", 0.10)):
        p = res.parameters[n]
        assert p.status == "fitted" and abs(p.value / cm[n] - 1) < tol, (n, p)
    res = fits["milliq_000"][0]
    assert res.models["gel"]["wall"]["K_II"] > 3
    for n in ("t_c", "N", "p", "E_e"):
        p = res.parameters[n]
        assert p.status == "not_determinable" and "stiffens the wall" in p.reason, (n, p)


def test_no_stage3_carries_the_held_p_and_E_e_into_t_c(tmp_path, monkeypatch):
    """No Stage III (n25_27 cacl2_004, seed 4: N 3.0e25, t_c 266.5 nm, E_e 241 MPa, p 181
    kPa): p and E_e are held at Table 1's 115 MPa and 80 kPa, which moves t_c by -0.9 % (with
    the true p and E_e fixed: 264.0 nm; held: 261.6 nm). Their prior error
    (_stage23_fit.HELD_SIGMA_LN, a factor 10 at 2 sigma) is carried by t_c: the truth within
    3 of its errors (measured z -2.9), where the held values taken as exact put it at z -3.5
    (session 11's 'wrong inside the wall')."""
    from afmcell.fitting import _stage23_fit, synth_fe
    z, shipped = {}, _stage23_fit.HELD_SIGMA_LN
    for sigma in (shipped, 0.0):
        monkeypatch.setattr(_stage23_fit, "HELD_SIGMA_LN", sigma)
        fits = _stored_fe_fits(tmp_path / str(sigma), N25_27_RUNS, "cacl2", ["cacl2_004"], n=5,
                               seed=4, box={**synth_fe.BOX, "N": (1e25, 1e27, "log")})
        res, truth = fits["cacl2_004"]
        assert not {s.name: s.present for s in res.stages}["III"]
        t = res.parameters["t_c"]
        assert t.status == "fitted"
        z[sigma] = (t.value - truth["contact_model"]["t_c"]) / t.stderr
        if sigma:
            held = res.models["gel"]["systematic"]
            assert held["E_e"]["held_at"] == 115e6 and held["p"]["held_at"] == 80e3
    assert abs(z[shipped]) < 3.0 < abs(z[0.0]), z


def test_joint_double_layer_fit_tries_one_start_more(tmp_path):
    """n25_27 milliq_001 with noise seed 402 (N 1.4e25, t_c 155 nm, sigma_c -2.0e-4): its
    double layer's tail merges with Stage II, so the double layer is fitted jointly. With 3
    starts every start ended on a thick capsule under a small double layer (t_c 357 nm,
    sigma_c -2.7e-5, chi-square 556 against 459, z 33 to 65); with the joint double layer's
    extra start (_stage23_fit.JOINT_DL_EXTRA_STARTS) the fit finds the cell."""
    from afmcell.fitting import synth_fe
    from afmcell.fitting.pipeline import fit_file
    from afmcell.fitting.settings import FitSettings
    from afmcell.fitting.synth import load_truth
    if not N25_27_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_n25_27.npz is not present")
    synth_fe.generate_fe(tmp_path, n=5, seed=4, box={**synth_fe.BOX, "N": (1e25, 1e27, "log")},
                         from_runs=N25_27_RUNS, conditions=("milliq",), noise_seed=402)
    path = tmp_path / "milliq" / "milliq_001.csv"
    cm = load_truth(path)["contact_model"]
    res = next(fit_file(path, FitSettings(cell_radius=cm["R"])))
    assert len(res.models["gel"]["starts"]) == 4
    for n, tol in (("t_c", 0.03), ("N", 0.05)):
        p = res.parameters[n]
        assert p.status == "fitted" and abs(p.value / cm[n] - 1) < tol, (n, p)


def test_contact_placed_by_the_stage23_fit_where_no_measurement_places_it(tmp_path):
    """A high-N CaCl2 cell (no Stage I: 0.55 nm Debye length), cacl2_006 of the stored high-N
    runs (N 2.4e24, t_c 305 nm): the onset of measurable force lies 77 nm after the true
    contact, and until session 10 that onset was reported as the contact point with a 6 nm
    error. The Stage II/III fit's t_c places the contact: it is reported from there
    (contact_method "stage23-fit"), within 3 standard errors and 15 nm of the truth, and the
    stages and curves are relative to it."""
    res, truth = _stored_fe_fits(tmp_path, HIGH_N_RUNS, "cacl2", ["cacl2_006"], n=7, seed=2,
                                 box="high-n")["cacl2_006"]
    assert res.parameters["t_c"].status == "fitted"
    assert res.quality["contact_method"] == "stage23-fit" and res.quality["contact_resolved"]
    cp = res.parameters["contact_point"]
    off = cp.value - truth["contact_tip_position"]["value"]
    assert abs(off) < min(3 * cp.stderr, 15e-9), (off, cp.stderr)
    assert res.stage("II").start == 0.0 and res.stage("II").start_method == "stage23-fit"
    assert res.quality["segmentation_contact"] < -50e-9     # the onset of force, much deeper
    assert any("places it" in w and "before the onset" in w for w in res.warnings)


def test_cacl2_double_layer_under_the_contact_is_not_read_as_capsule(tmp_path):
    """The double layer's force at contact goes on under the contact (the paper's
    superposition; 1.2-1.4 pN with a 0.55 nm Debye length and Table 1's charges), below
    anything Stage I can resolve. Left out of the Stage II/III fit, it read as a thicker,
    softer capsule touching earlier: on the 13 high-N CaCl2 cells (stored FE runs, noise seed
    2) t_c's mean pull was +0.65 and N's -0.47, +0.41 to +0.78 for t_c over five noise seeds
    (t_c coverage 43 % over 44 curves). Now a nuisance with a Gaussian prior (Eq. 20 at contact
    with Table 1's sigma_c, +-100 %): mean pulls -0.11 and +0.02 on this seed (-0.24 to +0.10
    for t_c over five; coverage 73 %, docs/inversion.md). sigma_c keeps Stage I's reason."""
    from afmcell.fitting import synth_fe
    from afmcell.fitting._stage23_fit import DL_UNDER_CONTACT
    from afmcell.fitting.pipeline import fit_file
    from afmcell.fitting.settings import FitSettings
    from afmcell.physics import double_layer
    if not HIGH_N_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_highN.npz is not present")
    synth_fe.generate_fe(tmp_path, n=13, seed=2, box="high-n", from_runs=HIGH_N_RUNS,
                         conditions=("cacl2",))
    res = recovery.run_recovery(tmp_path)
    assert res["summary"]["n_curves"] == 13 and res["summary"]["n_errors"] == 0
    z_t, z_n = _z(res, "t_c"), _z(res, "N")
    assert len(z_t) >= 8 and len(z_n) >= 8
    assert abs(np.mean(z_t)) < 0.35 and abs(np.mean(z_n)) < 0.35, (z_t, z_n)
    for r in res["rows"]:
        assert r["params"]["sigma_c"]["status"] == "not_determinable"
        assert "no long-range repulsion" in r["params"]["sigma_c"]["reason"]
    # the nuisance as the JSON carries it: its prior is Eq. 20 at contact, Table 1's sigma_c
    path = sorted(tmp_path.rglob("*.csv"))[0]
    gel = next(fit_file(path, FitSettings())).models["gel"]
    j = gel[DL_UNDER_CONTACT]
    a0 = float(double_layer.force_eq20(0.0, -2e-4, 0.555e-9))
    assert j["prior_mean"] == pytest.approx(a0, rel=0.02) and j["prior_sigma"] == j["prior_mean"]
    assert 0.5e-12 < a0 < 2e-12 and "double_layer_joint" not in gel
    assert 0.0 <= j["force_at_contact"] <= j["box"][1]


def test_composition_is_validated_to_the_turgor_strain_s_valid():
    """The measurement behind _validity.S_VALID (docs/inversion.md, session 11): 19 full FE
    runs with soft envelopes (E_e 5-50 MPa, tests/data/fe_box_runs_soft.npz, `afmcell generate
    --forward fe --box-name soft -n 10 --seed 11`), the cell model at each run's own cell.
    With K_II <= 3: every run at s = p R/(E_e t_e) <= S_VALID within 3.5 % (median, Stage II
    and III; measured at most 3.4 %), and at least two of those beyond it 9 % or more off in
    Stage III (measured 9.2, 11.9, 14.2 and 4.3 %). The 76 recovery-box runs all have
    s <= 0.105."""
    from afmcell.fitting._validity import K_II_VALID, S_VALID
    from afmcell.fitting.cell_model import CellModel, composition_errors
    from afmcell.fitting.synth_fe import load_runs
    from afmcell.params import medium
    path = BOX_RUNS.with_name("fe_box_runs_soft.npz")
    if not path.exists():
        pytest.skip("tests/data/fe_box_runs_soft.npz is not present")
    models = {b: CellModel(c0=medium(b).c0, R_t=20e-9, half_angle=math.radians(15))
              for b in ("milliq", "cacl2")}
    inside, beyond, n = [], [], 0
    for (cond, _), (cell, run) in load_runs(path).items():
        if isinstance(run, str):
            continue
        n += 1
        m = models[cond]
        if m.wall(cell)["K_II"] > K_II_VALID:
            continue
        e = composition_errors(run, cell, medium(cond).c0, model=m)
        s = cell["p"] * cell["R"] / (cell["E_e"] * 26e-9)
        meds = [e[k]["median"] for k in ("II", "III") if e[k]]
        (inside if s <= S_VALID else beyond).append((max(meds), e["III"]["median"]))
    assert n == 19 and len(inside) >= 8 and len(beyond) >= 3
    assert max(a for a, _ in inside) < 0.035, inside
    assert sum(b >= 0.09 for _, b in beyond) >= 2, beyond
    s_box = [c["p"] * c["R"] / (c["E_e"] * 26e-9)
             for c, r in load_runs(BOX_RUNS).values() if not isinstance(r, str)]
    assert max(s_box) < 0.105


def test_joint_double_layer_of_a_dense_capsule_carries_the_residual_baseline(tmp_path):
    """A dense Milli-Q capsule (n26:milliq_000 of the stored runs: N 5.2e25, t_c 107 nm, K_II
    1.18, inside the validated wall) whose double-layer tail merges with Stage II, so sigma_c
    comes from the joint fit. The preprocessing's baseline window ends inside the 100 nm tail
    and leaves 3-10 pN of offset and tilt under it; without them as free terms the joint
    amplitude came out 15 % low (195 +- 4 pN against 229, sigma_c z 7.6; all 12 such curves
    with N >= 5e25 at z 2.9-8.1, session 11). With them: sigma_c, t_c and N within 3 standard
    errors, sigma_c within 3 %, and the residual baseline recorded."""
    res, truth = _stored_fe_fits(tmp_path, BOX_RUNS.with_name("fe_box_runs_n26.npz"), "milliq",
                                 ["milliq_000"], n=3, seed=3, box="dense-n26")["milliq_000"]
    assert res.quality["contact_method"] == "double-layer-joint"
    j = res.models["gel"]["double_layer_joint"]
    assert set(j["baseline"]) >= {"at_contact", "tilt", "at_contact_stderr", "tilt_stderr"}
    sc = res.parameters["sigma_c"]
    true_sc = truth["parameters"]["sigma_c"]["value"]
    assert sc.status == "fitted" and abs(sc.value - true_sc) < 3 * sc.stderr
    assert abs(sc.value / true_sc - 1) < 0.03
    cm = truth["contact_model"]
    for n in ("t_c", "N"):
        p = res.parameters[n]
        assert p.status == "fitted" and abs(p.value - cm[n]) < 3 * p.stderr, (n, p)


@pytest.mark.slow
def test_t_c_errors_hold_where_the_contact_is_not_measured(tmp_path):
    """High-N CaCl2 (no Stage I: the contact is the onset of force, a uniform range behind it),
    E_e known, four noise draws of the 13 stored cells. t_c lies on a valley with the contact
    shift and its profile is skewed where Stage II stands a few noise rms high; its error is
    the valley profile's half-width (valley.t_c_error). Measured (docs/inversion.md,
    "Uncertainty", session 14; the 330-curve draws): pull standard deviation 1.39 / 1.42 with
    the Jacobian's error, 1.02 / 0.96 with the profile's. Here: 38 fitted, pull standard
    deviation 1.03, 79 % covered, one beyond 3 errors (the Jacobian's error: 1.54)."""
    from afmcell.fitting import synth_fe
    if not HIGH_N_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_highN.npz is not present")
    z = []
    for ns in (2, 201, 202, 212):
        out = tmp_path / f"n{ns}"
        synth_fe.generate_fe(out, n=13, seed=2, box="high-n", from_runs=HIGH_N_RUNS,
                             conditions=("cacl2",), noise_seed=ns)
        res = recovery.run_recovery(out, fix_truth=("E_e",))
        z += _z(res, "t_c")
        for r in res["rows"]:
            gel = r.get("gel") or {}
            if r["params"]["t_c"]["status"] == "fitted":
                prof = gel.get("profiles", {}).get("t_c")
                assert prof is None or prof["method"] == "valley"
                if prof:
                    assert r["params"]["t_c"]["stderr"] >= prof["jacobian_stderr"]
    z = np.asarray(z)
    assert z.size >= 35
    assert np.std(z) < 1.2
    assert _covers({"n_fitted": z.size, "coverage_68": float(np.mean(np.abs(z) < 1))})
    assert np.sum(np.abs(z) > 4) <= 1


@pytest.mark.slow
def test_p_errors_with_E_e_known_are_the_scatter(tmp_path):
    """p with E_e known (--fix-truth E_e) on the stored cells of both boxes, two noise draws
    each (box 1 seeds 1, 101; high N 2, 201; 152 curves). p's statistical part is the noise's
    alone (the sandwich; the fit's weights hold the model error, which p carries once as its
    own term). Measured (docs/inversion.md, limitation 3, session 15): 45 fitted, pull
    standard deviation 1.00, 80 % covered; with the weights' error (session 14) 36 fitted,
    0.63, 89 %: that fails here. Over the 330-curve draws and 240 held-out curves: 277
    fitted, 69 % covered."""
    from afmcell.fitting import synth_fe
    if not HIGH_N_RUNS.exists():
        pytest.skip("tests/data/fe_box_runs_highN.npz is not present")
    z, errs = [], []
    for box, n, seed, runs, noise_seeds in ((True, 25, 1, BOX_RUNS, (1, 101)),
                                            ("high-n", 13, 2, HIGH_N_RUNS, (2, 201))):
        for ns in noise_seeds:
            out = tmp_path / f"{seed}_{ns}"
            synth_fe.generate_fe(out, n=n, seed=seed, box=box, from_runs=runs, noise_seed=ns)
            res = recovery.run_recovery(out, fix_truth=("E_e",))
            z += _z(res, "p")
            errs += [abs(r["params"]["p"]["rel_error"]) for r in res["rows"]
                     if r["params"].get("p", {}).get("status") == "fitted"]
    z = np.asarray(z)
    assert z.size >= 38, z.size
    assert 0.8 < np.std(z) < 1.25, np.std(z)
    assert np.median(errs) < 0.10
    assert np.sum(np.abs(z) > 3) <= 1
