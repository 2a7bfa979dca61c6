"""`afmcell surrogate build|check` (the click group; the lead wires it at merge)."""
import json

import pytest

from afmcell.cli import cli
from afmcell.cli._common import run_guarded


def test_build_and_check_closed_form(tmp_path, capsys):
    out = tmp_path / "t.npz"
    assert run_guarded(cli, ["surrogate", "build", "--forward", "test-closed-form", "-o", str(out),
                             "--nodes", "9", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_points"] == 81 and summary["n_failed"] == 0 and out.exists()
    assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "12", "--json",
                             "--strict"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["passes"] and set(rep["stages"]) == {"II", "III"}
    assert rep["sha256"] == summary["sha256"]
    assert rep["stages"]["II"]["worst"] < 0.02
    # a too-strict tolerance fails with --strict, exit 1, one line on stderr
    assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "5",
                             "--tolerance", "1e-9", "--strict"]) == 1
    err = capsys.readouterr().err
    assert "exceeds" in err and "Traceback" not in err


def test_fe_missing_is_one_line_error(tmp_path, capsys):
    import importlib.util
    if importlib.util.find_spec("afmcell.fe.scenes") is not None:
        pytest.skip("this build has the FE scenes module")
    assert run_guarded(cli, ["surrogate", "build", "-o", str(tmp_path / "fe.npz")]) == 1
    err = capsys.readouterr().err
    assert "FE forward model is not available" in err and "Traceback" not in err


def test_corrupt_table_is_input_error(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a table")
    assert run_guarded(cli, ["surrogate", "check", str(bad)]) == 1
    assert "not a readable afmcell surrogate" in capsys.readouterr().err


def test_check_draws_held_out_points_in_a_range(tmp_path, capsys):
    """--range AXIS=LO:HI narrows the held-out points to a part of the table's box (the
    default draws are unchanged); a range outside the table or a bad spec is a one-line error."""
    from afmcell.fitting import surrogate_store as st
    out = tmp_path / "t.npz"
    assert run_guarded(cli, ["surrogate", "build", "--forward", "test-closed-form", "-o", str(out),
                             "--nodes", "9", "--json"]) == 0
    capsys.readouterr()
    sur = st.load(out)
    pts = sur.random_coords(200, 3, {"rho": (0.1, 0.2)})
    rho = [p["rho"] for p in pts]
    assert 0.1 <= min(rho) < 0.11 and 0.19 < max(rho) <= 0.2
    assert all(0.01 <= p["K"] <= 100.0 for p in pts)
    assert sur.random_coords(5, 3) == sur.random_coords(5, 3, {})
    assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "6", "--json",
                             "--range", "rho=0.1:0.2", "--range", "K=1:10"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["ranges"] == {"rho": [0.1, 0.2], "K": [1.0, 10.0]}
    wp = rep["worst_point"]["params"]
    assert 0.1 <= wp["R_t"] / wp["h"] <= 0.2
    for bad, msg in ((["--range", "rho=0.01:0.2"], "not inside"),
                     (["--range", "x=0.1:0.2"], "no table axis"),
                     (["--range", "rho0.1"], "AXIS=LO:HI")):
        assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "2", *bad]) != 0
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err


def test_check_min_force_leaves_out_unresolvable_forces(tmp_path, capsys):
    """--min-force FORCE checks only the depths where the fresh run's force reaches FORCE:
    the worst error there is at most the unfloored one, a floor above every force leaves no
    depth to check (the stage is not counted, and the check does not pass), the JSON carries
    the floor in N, and a floor without a unit is a one-line error."""
    out = tmp_path / "t.npz"
    assert run_guarded(cli, ["surrogate", "build", "--forward", "test-closed-form", "-o", str(out),
                             "--nodes", "4", "--json"]) == 0
    capsys.readouterr()
    reps = {}
    for floor in ("0pN", "100pN", "1kN"):
        assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "8", "--json",
                                 "--min-force", floor]) == 0
        reps[floor] = json.loads(capsys.readouterr().out)
    low = reps["100pN"]
    assert low["min_force"] == pytest.approx(1e-10) and low["min_force_unit"] == "N"
    for s in ("II", "III"):
        assert 0 < low["stages"][s]["n_points"] < reps["0pN"]["stages"][s]["n_points"]
        assert low["stages"][s]["worst"] <= reps["0pN"]["stages"][s]["worst"]
        assert reps["1kN"]["stages"][s]["n_points"] == 0
    assert not reps["1kN"]["passes"]
    assert run_guarded(cli, ["surrogate", "check", str(out), "--min-force", "1"]) != 0
    err = capsys.readouterr().err
    assert "no unit" in err and "Traceback" not in err


def test_check_u_range_and_depths_options(tmp_path, capsys):
    """--u-range LO:HI checks only part of the normalised depth (fewer points, a worst error no
    larger, recorded in the JSON); --depths outputs needs an FE table; malformed ranges are
    one-line errors."""
    out = tmp_path / "t.npz"
    assert run_guarded(cli, ["surrogate", "build", "--forward", "test-closed-form", "-o", str(out),
                             "--nodes", "4", "--json"]) == 0
    capsys.readouterr()
    reps = {}
    for extra in ((), ("--u-range", "0:0.5"), ("--depths", "nodes"), ("--u-range", "0.5:inf")):
        assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "6", "--json",
                                 *extra]) == 0
        reps[extra] = json.loads(capsys.readouterr().out)
    part, full = reps[("--u-range", "0:0.5")], reps[()]
    assert part["u_range"] == [0.0, 0.5] and full["u_range"] is None
    assert reps[("--u-range", "0.5:inf")]["u_range"] == [0.5, None]     # open above: null
    assert full["depths"] == "midpoints" and reps[("--depths", "nodes")]["depths"] == "nodes"
    checked = [s for s in part["stages"] if part["stages"][s]["n_points"]]
    assert checked and all(part["stages"][s]["worst"] <= full["stages"][s]["worst"]
                           for s in checked)
    for bad, msg in ((["--u-range", "0.5:0.2"], "LO < HI"), (["--u-range", "x"], "LO:HI"),
                     (["--depths", "outputs"], "need an FE table")):
        assert run_guarded(cli, ["surrogate", "check", str(out), "--n-points", "2", *bad]) != 0
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err
