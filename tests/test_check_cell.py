"""`afmcell surrogate check-cell`: the fit's cell model against full FE runs of drawn cells
(fitting.surrogate_bench.check_cell_model)."""
import json
from pathlib import Path

import pytest

from afmcell.cli import cli
from afmcell.cli._common import run_guarded
from afmcell.errors import ParameterError
from afmcell.fitting.surrogate_bench import bench_cell_model, check_cell_model

BOX_RUNS = Path(__file__).parent / "data" / "fe_box_runs.npz"
KEYS = ("method", "n", "stage", "median", "median_of_worst", "worst", "n_runs",
        "onset_shift_median_m", "onset_shift_worst_m")


def _rows(res):
    return [{k: r[k] for k in KEYS} for r in res["rows"]]


def test_check_cell_draws_the_cells_generate_draws():
    """Seed 1 of the recovery box, 25 cells per bath, are the cells of the stored box runs
    (`afmcell generate --forward fe --box -n 25 --seed 1`): the check on them is the bench's
    measure of those runs, and it says that they are not held out. Their worst Stage III
    point (12.3 %, the strained box-1 cacl2_006, docs/inversion.md) fails the 2 % target."""
    res = check_cell_model(25, 1, from_runs=BOX_RUNS)
    assert _rows(res) == _rows(bench_cell_model(BOX_RUNS, ladder=(("cubic", 400),)))
    assert res["n_runs"] == 50 and not res["held_out"] and "fe_box_runs.npz" in res["note"]
    assert 0.1 < res["worst_by_stage"]["III"] < 0.15 and not res["passes"]
    assert res["worst_by_stage"]["II"] < 0.06
    with pytest.raises(ParameterError, match="unknown recovery box 'nope'"):
        check_cell_model(1, 1, box="nope")


def test_check_cell_scores_only_what_the_fit_reports():
    """The stored dense runs (`--box-name dense -n 5 --seed 4`): the 5 whose true capsule
    stiffens the wall beyond K_II_VALID (6.9-18) are listed, not scored (the fit reports no
    t_c, N, p, E_e there); the 4 inside are (their Stage III 2.6 % median, docs/inversion.md);
    the failed FE run is recorded."""
    res = check_cell_model(5, 4, box="dense", from_runs=BOX_RUNS.with_name(
        "fe_box_runs_n25_27.npz"))
    beyond = {b["run"]: b["reason"] for b in res["beyond_validated"]}
    assert len(beyond) == 5 and all(r.startswith("K_II = ") for r in beyond.values())
    assert res["n_runs"] == 4 and len(res["failed_runs"]) == 1
    iii = next(r for r in res["rows"] if r["stage"] == "III")
    assert iii["n_runs"] == 4 and 0.015 < iii["median"] < 0.04


def test_check_cell_cli(capsys):
    args = ["surrogate", "check-cell", "-n", "25", "--seed", "1", "--from-runs", str(BOX_RUNS)]
    assert run_guarded(cli, args + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)            # stdout is JSON only
    assert out["box"] == "recovery" and out["passes"] is False and out["tolerance"] == 0.02
    assert run_guarded(cli, args + ["--tolerance", "0.2", "--strict"]) == 0
    text = capsys.readouterr().out
    assert "not held out" in text and "within 20 %" in text and "| cubic | 400 | III |" in text
    assert run_guarded(cli, args + ["--strict"]) == 1
    err = capsys.readouterr().err
    assert "exceeds 2 %" in err and "Traceback" not in err
    # cells that are not the stored file's: a one-line error, not a silent mismatch
    assert run_guarded(cli, ["surrogate", "check-cell", "-n", "3", "--seed", "5",
                             "--from-runs", str(BOX_RUNS)]) != 0
    err = capsys.readouterr().err
    assert "no stored FE run for milliq_000" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_check_cell_runs_fresh_fe(tmp_path):
    """Two fresh full FE runs (one cell per bath, seed 13, never used to fit anything): the
    cell model's Stage III within 2 % at the median of each run (the shipped model's median
    over the 40 sample runs is 0.33 %), progress reported per run, and the kept runs give the
    same check again."""
    runs, calls = tmp_path / "runs.npz", []
    res = check_cell_model(1, 13, runs_file=runs, progress=lambda *a: calls.append(a))
    assert res["held_out"] and res["n_runs"] == 2 and not res["failed_runs"]
    assert calls == [(1, 2), (2, 2)]
    iii = next(r for r in res["rows"] if r["stage"] == "III")
    assert iii["n_runs"] == 2 and iii["median"] < 0.02, iii
    assert _rows(check_cell_model(1, 13, from_runs=runs)) == _rows(res)


def test_cli_box_names_are_the_boxes():
    """The CLI spells the box names without importing the fitting layer: the same as
    synth_fe.BOXES."""
    from afmcell.cli._common import BOX_NAMES
    from afmcell.fitting.synth_fe import BOXES
    assert BOX_NAMES == tuple(BOXES)
