"""`afmcell simulate`: outputs, units, statuses and exit codes (small flat runs)."""
import json
import subprocess
import sys

import pytest

from afmcell.cli import cli
from afmcell.cli._common import run_guarded

ARGS = ["simulate", "--geometry", "flat", "--te", "0nm", "--tc", "150nm", "--mesh", "coarse"]


class _Out:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _run(args, capsys):
    """In-process (one numba load for the whole module); a subprocess test checks the exits."""
    capsys.readouterr()
    rc = run_guarded(cli, ARGS + args)
    cap = capsys.readouterr()
    return _Out(rc, cap.out, cap.err)


def test_flat_run_writes_csv_json_and_plots(tmp_path, capsys):
    out = tmp_path / "c.csv"
    r = _run(["--depth", "20nm", "--steps", "4", "-o", str(out), "--plot",
              "--with-double-layer"], capsys)
    assert r.returncode == 0, r.stderr
    assert "half-angle" in r.stdout
    lines = out.read_text().splitlines()
    assert any("half-angle" in ln for ln in lines if ln.startswith("#"))
    hdr = [ln for ln in lines if not ln.startswith("#")][0]
    assert hdr == "depth_nm,force_contact_nN,force_double_layer_nN,force_total_nN"
    rows = [list(map(float, ln.split(","))) for ln in lines if ln[0].isdigit() or ln[0] == "-"]
    depth = [r_[0] for r_ in rows]
    assert depth[-1] == pytest.approx(20.0) and min(depth) == pytest.approx(-300.0)
    fc = [r_[1] for r_ in rows if r_[0] > 0]
    assert all(b > a > 0 for a, b in zip(fc, fc[1:]))          # monotone repulsive
    # Eq. (20) at contact: 0.2314 nN (theory.md §7)
    at0 = [r_ for r_ in rows if r_[0] == 0.0][0]
    assert at0[2] == pytest.approx(0.2314, rel=2e-3)
    rec = json.loads((tmp_path / "c.json").read_text())
    assert rec["status"] == "ok" and rec["converged"] is True
    for key in ("dofs", "elements", "increments", "newton_iterations", "wall_time_s",
                "parameters", "timings_s"):
        assert key in rec
    assert rec["parameters"]["half_angle_deg"] == pytest.approx(15.0)
    assert (tmp_path / "c_force.png").stat().st_size > 1000
    assert (tmp_path / "c_mesh.png").stat().st_size > 1000


def test_bad_input_is_usage_error_without_traceback():
    base = [sys.executable, "-m", "afmcell"] + ARGS
    for bad, word in ((["--tc", "-3nm"], "tc"), (["--mesh", "huge"], "--mesh")):
        r = subprocess.run(base + bad, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr and word in r.stderr


def test_stopped_run_exits_nonzero_with_depth_reached(tmp_path, capsys):
    out = tmp_path / "s.csv"
    r = _run(["--depth", "100nm", "--steps", "50", "--wall-limit", "0.5s", "-o", str(out)],
             capsys)
    assert r.returncode == 1
    assert "wall-time" in r.stderr and "depth reached" in r.stderr
    assert "Traceback" not in r.stderr
    rec = json.loads((tmp_path / "s.json").read_text())
    assert rec["converged"] is False and rec["depth_reached_m"] < 100e-9


def test_json_stdout_is_only_json_with_jit_apart_and_none_in_a_second_run(capsys):
    recs = []
    for _ in range(2):
        r = _run(["--depth", "6nm", "--steps", "2", "--json"], capsys)
        assert r.returncode == 0, r.stderr
        recs.append(json.loads(r.stdout))
    for rec in recs:
        assert rec["curve"]["depth_m"][-1] == pytest.approx(6e-9)
        t = rec["timings_s"]
        for key in ("jit", "jit_compile", "jit_cache_load", "solve"):
            assert t[key] >= 0.0
        assert t["jit"] == pytest.approx(t["jit_compile"] + t["jit_cache_load"])
        assert rec["jit_s"] == t["jit"] and rec["wall_time_s"] == t["solve"]
        assert rec["wall_time_total_s"] == pytest.approx(rec["wall_time_s"] + rec["jit_s"])
    # the same scene again in this process: every kernel is loaded, no JIT at all
    assert recs[1]["jit_s"] == 0.0 and recs[1]["jit_compiled_signatures"] == 0
    assert recs[1]["wall_time_total_s"] == recs[1]["wall_time_s"]


def test_jit_timer_sees_a_new_signature_once():
    """A signature this process has not used (float32) is compiled or loaded from the cache
    inside the first timer and costs nothing in the second."""
    import numpy as np

    from afmcell.fe import kernels as K
    J = np.linspace(1.5, 3.0, 4, dtype=np.float32)
    out = [np.zeros(4, np.float32), np.zeros(4, np.float32)]
    with K.jit_timer() as first:
        K.gel_pi_batch(J, J - 1, 0.2, 3.96e-3, 1.8e-3, *out)
    with K.jit_timer() as second:
        K.gel_pi_batch(J, J - 1, 0.2, 3.96e-3, 1.8e-3, *out)
    assert first.total > 0.0 and first.compile + first.cache_load == pytest.approx(first.total)
    assert second.total == 0.0 and second.compiled == 0
