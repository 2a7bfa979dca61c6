"""Sample curves from the FE model (afmcell.fitting.synth_fe, `afmcell generate --forward fe`)."""
import json

import numpy as np
import pytest

from afmcell.fitting import synth, synth_fe


def _fake_run(t_c=150e-9, k=0.35, d3=146e-9):
    d = np.linspace(1e-9, t_c + 25e-9, 200)
    f = np.where(d < d3, 1e-12 * (d / 1e-8) ** 1.5, 1e-12 * (d3 / 1e-8) ** 1.5 + k * (d - d3))
    return {"depth": d, "force": f, "film_force": np.where(d >= d3, f, 0.0),
            "spec": {"t_c": t_c, "R": 3.3e-7, "p": 8e4, "E_e": 1.15e8, "film_thickness": 4e-9,
                     "mesh": "coarse"}, "mesh": {"elements": 10}, "increments": 200,
            "newton_iterations": 900, "wall_time": 1.0, "status": "ok"}


def test_fe_contact_interpolates_the_path_and_continues_it_linearly():
    run = _fake_run()
    c = synth_fe.FECurveContact(run, {"R": 3.3e-7}, "cacl2")
    d = np.array([-1e-9, 0.0, 50e-9, 160e-9])
    np.testing.assert_allclose(c.force(d), [0, 0, *np.interp(d[2:], run["depth"], run["force"])])
    # beyond the run: the last 10 nm's slope (0.35 N/m here)
    f1, f2 = c.force(np.array([200e-9, 210e-9]))
    assert (f2 - f1) / 10e-9 == pytest.approx(0.35, rel=1e-6)
    assert c.stage3_onset() == pytest.approx(run["depth"][run["depth"] >= 146e-9][0])
    assert c.cell_radius == 3.3e-7
    desc = c.describe()
    assert desc["model"] == "fe" and desc["t_c"] == 150e-9 and desc["stage3_slope_end"] > 0


def test_cells_are_drawn_reproducibly_and_recorded(tmp_path, monkeypatch):
    """The FE runs are replaced by a fake (the draws, the files and the sidecars are real)."""
    seen = []

    def fake_run_fe(spec):
        seen.append(spec)
        return _fake_run(t_c=spec.t_c, d3=spec.t_c - 4e-9)

    monkeypatch.setattr(synth_fe, "run_fe", fake_run_fe)
    paths = synth_fe.generate_fe(tmp_path, n=2, conditions=("cacl2",), n_approach=300,
                                 n_retract=100)
    assert len(paths) == 2 and len(seen) == 2
    t = json.loads(paths[0].with_name(paths[0].stem + ".truth.json").read_text())
    cell = synth_fe.draw_cell(synth.CONDITIONS["cacl2"],
                              np.random.default_rng([0, synth.CONDITIONS["cacl2"]["index"], 0]))
    assert t["contact_model"]["t_c"] == pytest.approx(cell["t_c"])
    assert seen[0].p == pytest.approx(cell["p"]) and seen[0].E_e == pytest.approx(cell["E_e"])
    assert t["parameters"]["R"]["value"] == pytest.approx(cell["R"])
    assert "FE model" in t["stand_in"]
    assert t["stages"][2]["present"] and t["stages"][2]["start"] == pytest.approx(
        -t["contact_model"]["stage3_onset"])


@pytest.mark.slow
def test_one_real_fe_sample_curve(tmp_path):
    paths = synth_fe.generate_fe(tmp_path, n=1, conditions=("cacl2",))
    t = json.loads(paths[0].with_name(paths[0].stem + ".truth.json").read_text())
    cm = t["contact_model"]
    assert cm["model"] == "fe"
    assert cm["t_c"] - 6e-9 < cm["stage3_onset"] < cm["t_c"]
    assert 0.1 < cm["stage3_slope_end"] < 0.5


def test_curves_are_rewritten_from_stored_runs(tmp_path, monkeypatch):
    """The FE runs saved beside the curves rewrite the same files without the FE; a stored
    set from another seed is refused."""
    monkeypatch.setattr(synth_fe, "run_fe", lambda spec: _fake_run(t_c=spec.t_c,
                                                                   d3=spec.t_c - 4e-9))
    kw = dict(n=2, conditions=("cacl2",), n_approach=300, n_retract=100)
    runs = tmp_path / "runs.npz"
    first = synth_fe.generate_fe(tmp_path / "a", runs_file=runs, **kw)
    monkeypatch.setattr(synth_fe, "run_fe", None)          # no FE from here on
    again = synth_fe.generate_fe(tmp_path / "b", from_runs=runs, **kw)
    for p, q in zip(first, again):
        assert p.read_bytes() == q.read_bytes()
        assert p.with_suffix(".truth.json").name == q.with_suffix(".truth.json").name
    with pytest.raises(Exception, match="no stored FE run"):
        synth_fe.generate_fe(tmp_path / "c", from_runs=runs, seed=5, **kw)


def test_box_cells_stay_inside_the_box_and_the_strain_limit():
    rng = np.random.default_rng(3)
    for _ in range(200):
        c = synth_fe.draw_box_cell(rng)
        for k, (lo, hi, _) in synth_fe.BOX.items():
            assert lo <= c[k] <= hi
        assert c["p"] * c["R"] / (c["E_e"] * 26e-9) <= synth_fe.BOX_STRAIN_MAX


def test_a_file_that_is_no_runs_file_is_a_clear_error(tmp_path):
    from afmcell.errors import InputError
    from afmcell.fitting.cell_model import capsule_table_path
    with pytest.raises(InputError, match="not an afmcell FE-runs file"):
        synth_fe.load_runs(capsule_table_path())
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not an afmcell FE-runs file"):
        synth_fe.load_runs(tmp_path / "x.npz")


def test_named_boxes_and_the_high_n_box():
    """BOX stays the recovery box (the stored fe_box_runs.npz is drawn from it); 'high-n' is
    the same box with N in 1e24-1e25; an unknown name is a clear error."""
    from afmcell.errors import ParameterError
    assert synth_fe.BOXES["recovery"] is synth_fe.BOX
    hi = synth_fe.BOXES["high-n"]
    assert hi["N"] == (1e24, 1e25, "log")
    assert {k: v for k, v in hi.items() if k != "N"} == {k: v for k, v in synth_fe.BOX.items()
                                                        if k != "N"}
    rng = np.random.default_rng(4)
    cells = [synth_fe.draw_box_cell(rng, "high-n") for _ in range(300)]
    logN = np.log10([c["N"] for c in cells])
    assert 24.0 <= logN.min() < 24.1 and 24.9 < logN.max() <= 25.0
    assert abs(np.median(logN) - 24.5) < 0.1                      # log-uniform
    # the default draws are those of BOX, so the stored recovery runs stay reproducible
    a, b = np.random.default_rng(9), np.random.default_rng(9)
    assert synth_fe.draw_box_cell(a) == synth_fe.draw_box_cell(b, True)
    with pytest.raises(ParameterError, match="unknown recovery box"):
        synth_fe.draw_box_cell(rng, "huge")


def test_generate_cli_box_name(tmp_path, monkeypatch, capsys):
    """`afmcell generate --forward fe --box-name high-n` draws the cells from the high-N box
    (the FE replaced by a fake); --box-name without --forward fe is a usage error."""
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    seen = []

    def fake_run_fe(spec):
        seen.append(spec)
        return _fake_run(t_c=spec.t_c, d3=spec.t_c - 4e-9)

    monkeypatch.setattr(synth_fe, "run_fe", fake_run_fe)
    assert run_guarded(cli, ["generate", str(tmp_path / "g"), "--forward", "fe", "--box-name",
                             "high-n", "-n", "2", "--condition", "cacl2", "--points", "300"]) == 0
    assert len(seen) == 2 and all(1e24 <= s.N <= 1e25 for s in seen)
    stored = synth_fe.load_runs(tmp_path / "g" / "fe_runs.npz")
    assert sorted(stored) == [("cacl2", 0), ("cacl2", 1)]
    capsys.readouterr()
    assert run_guarded(cli, ["generate", str(tmp_path / "h"), "--box-name", "high-n"]) != 0
    assert "need --forward fe" in capsys.readouterr().err


@pytest.mark.parametrize("name, runs, n, seed, lo, hi", [
    ("dense", "fe_box_runs_n25_27.npz", 5, 4, 1e25, 1e27),
    ("dense-n26", "fe_box_runs_n26.npz", 3, 3, 3e25, 3e26)])
def test_dense_boxes_rewrite_the_stored_dense_runs(tmp_path, name, runs, n, seed, lo, hi):
    """`afmcell generate --forward fe --box-name dense|dense-n26 --from-runs` rewrites the 15
    stored dense FE cells (N 1.4e25-4.8e26: the study of docs/inversion.md, "FE-made curves
    above 1e25") without the FE: the named box draws the very cells the runs were made for."""
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    from pathlib import Path
    path = Path(__file__).parent / "data" / runs
    if not path.exists():
        pytest.skip(f"tests/data/{runs} is not present")
    out = tmp_path / name
    assert run_guarded(cli, ["generate", str(out), "--forward", "fe", "--box-name", name,
                             "-n", str(n), "--seed", str(seed), "--from-runs", str(path),
                             "--noise-seed", str(100 * seed + 1)]) == 0
    truths = [json.loads(p.read_text()) for p in sorted(out.rglob("*.truth.json"))]
    assert len(truths) == len([1 for v in synth_fe.load_runs(path).values()
                               if not isinstance(v[1], str)])
    for t in truths:
        N = t["contact_model"]["N"]
        assert lo <= N <= hi and t["noise_seed"] == 100 * seed + 1
