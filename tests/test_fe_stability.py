"""Stability matrix: every case converges or stops with a named reason (never NaN/hang)."""
import math

import numpy as np
import pytest

from afmcell.fe.stability import CASES, Case, run_case, run_matrix, table_markdown


def _check(rec):
    assert isinstance(rec["status"], str) and rec["status"]
    assert rec["converged"] == (rec["status"] == "ok")
    assert np.isfinite(rec["depth_reached_nm"])
    if rec["converged"]:
        assert rec["depth_reached_nm"] == pytest.approx(rec["depth_target_nm"], rel=1e-9)
        assert np.isfinite(rec["force_nN"]) and rec["force_nN"] > 0
        assert 0 < rec["min_J"] < 1.5
    else:                                   # a named reason and where it stopped
        assert len(rec["status"]) > 5 and "nan" not in rec["status"].lower()


@pytest.mark.parametrize("case", [c for c in CASES if c.fast], ids=lambda c: c.name)
def test_fast_subset_converges(case):
    rec = run_case(case, wall_limit=60.0)
    _check(rec)
    assert rec["converged"], rec["status"]


def test_wall_time_limit_stops_with_a_status():
    case = Case("deep, tiny limit", "wall", dict(geometry="flat", t_e=0.0, t_c=100e-9,
                                                 mesh="coarse", steps=20), 90e-9)
    rec = run_case(case, wall_limit=0.3)
    _check(rec)
    assert not rec["converged"] and "wall-time" in rec["status"]
    assert rec["depth_reached_nm"] < 90.0
    assert rec["wall_time"] < 30.0


def test_bad_case_becomes_a_status_not_an_exception():
    rec = run_case(Case("negative t_c", "x", dict(geometry="flat", t_c=-1e-9), 1e-9))
    assert not rec["converged"] and "ParameterError" in rec["status"]
    assert "negative t_c" in table_markdown([rec])


@pytest.mark.slow
def test_full_stability_matrix():
    recs = run_matrix(wall_limit=120.0)
    print(table_markdown(recs))
    for r in recs:
        _check(r)
        assert r["wall_time"] < 120.0 + 60.0            # never a hang
    assert math.isfinite(sum(r["wall_time"] for r in recs))


def _problem():
    from afmcell.fe import scenes
    from afmcell.fe.indent import Problem
    from afmcell.params import MEDIA
    spec = scenes.SceneSpec(t_c=152e-9, c0=MEDIA["cacl2"].c0, depth=50e-9, mesh="coarse")
    m = scenes.build_mesh(spec)
    return Problem(m, scenes.build_materials(spec), scenes.build_tip(spec)), m


def test_a_stall_on_a_stable_state_is_called_a_solver_stall():
    """The unloaded cell (no contact) is stable: the stop says so, not 'unstable'."""
    from afmcell.fe import indent
    pb, m = _problem()
    u = np.zeros(pb.asm.ndof)
    msg = indent._stall_diagnosis(pb, u, float(m.nodes[:, 1].max()) + 1e-6, 0.0)
    assert "positive definite" in msg and "unstable" not in msg


def test_a_stall_on_an_unstable_state_names_the_instability(monkeypatch):
    from afmcell.fe import indent
    pb, m = _problem()
    monkeypatch.setattr(indent, "smallest_eigenvalues",
                        lambda problem, ev, k=4: (np.array([-3e-7, 1e-5]), ""))
    msg = indent._stall_diagnosis(pb, np.zeros(pb.asm.ndof), float(m.nodes[:, 1].max()), 1e-7)
    assert "negative eigenvalue" in msg and "unstable" in msg and "1e-07 m" in msg


@pytest.mark.slow
def test_the_fine_milliq_mesh_stops_at_an_unstable_state_and_says_so():
    """Session 5 (docs/fe_bench.md): on a 6 nm capsule mesh the Milli-Q run stops near
    105 nm; the tangent of its last converged state has a negative eigenvalue whose mode sits
    on a few nodes where the cap meets the cone, and the status says so."""
    from afmcell.fe import scenes
    from afmcell.params import MEDIA
    spec = scenes.SceneSpec(t_c=320e-9, c0=MEDIA["milliq"].c0, depth=370e-9, mesh=6e-9,
                            wall_limit=300.0)
    res = scenes.simulate(spec, keep_u=False)
    assert not res.converged and res.depth_reached < 200e-9
    assert "negative eigenvalue" in res.status and "unstable" in res.status
