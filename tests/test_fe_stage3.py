"""Stage III: the tip reaches the envelope through the squeezed capsule and goes on.

The capsule is made thin (30 nm) so that the run is short; the mechanics are those of the
paper's cells (docs/fe_solver.md, "Stage III", has the 152 / 320 nm runs). Checks:

- the run converges past the capsule into the envelope (no stall at the capsule base);
- past the onset the force is the envelope's: the Stage III slope equals that of an
  envelope-only run (t_c = 0, an independent scene with no capsule and no film) within 3 %;
- the film thickness (a regularisation of the unresolved last nm of gel) moves the onset by
  its own change and leaves the slope alone (here 1.5 vs 3 nm: slope within 2 %);
- on a rigid base the curve ends, with a warning, where the tip meets the base.
"""
import math

import numpy as np
import pytest

from afmcell.fe.scenes import SceneSpec, simulate
from afmcell.params import MEDIA

T_C = 30e-9
BASE = dict(geometry="sphere", t_c=T_C, c0=MEDIA["cacl2"].c0, mesh="coarse", solver="scipy",
            curvature_tangent=0.0)


def _onset(res):
    ff = np.asarray(res.path["film_force"])
    i = int(np.nonzero(ff > 0)[0][0])
    return float(res.path["depth"][i]), i


def _slope(d, f, lo, hi):
    m = (d >= lo) & (d <= hi)
    assert m.sum() >= 3
    return float(np.polyfit(d[m], f[m], 1)[0])


@pytest.fixture(scope="module")
def runs():
    out = {}
    for film in (1.5e-9, 3e-9):
        out[film] = simulate(SceneSpec(**BASE, film=film, depth=T_C + 15e-9, steps=45))
    out["envelope"] = simulate(SceneSpec(**{**BASE, "t_c": 0.0}, depth=15e-9, steps=30))
    return out


def test_stage3_is_reached_and_is_the_envelope(runs):
    env = runs["envelope"]
    assert env.converged
    k_env = _slope(np.asarray(env.path["depth"]), np.asarray(env.path["force"]), 2e-9, 10e-9)
    for film in (1.5e-9, 3e-9):
        r = runs[film]
        assert r.converged, r.status
        assert r.depth_reached >= T_C + 15e-9 - 1e-12
        d0, i = _onset(r)
        # onset: the tip is within the film of the envelope (+ the envelope's own give)
        assert T_C - film - 2e-9 < d0 < T_C - film + 1e-9
        d, f = np.asarray(r.path["depth"]), np.asarray(r.path["force"])
        assert f[i - 1] < 5e-12 < f[-1] / 100      # pN before, nN after: the stages separate
        k = _slope(d, f, d0 + 2e-9, d0 + 10e-9)
        assert k == pytest.approx(k_env, rel=0.03)
        # Table 1 envelope: 0.3-0.4 N/m near the apex (0.55-0.6 of Vella's thin-shell value)
        assert 0.25 < k < 0.45
        st = r.to_dict()["stages"]                 # the same numbers in the JSON record
        assert st["II_III_onset_m"] == d0 and st["stage3_slope_N_per_m"] == pytest.approx(k)
        assert st["film_thickness_m"] == film
    assert env.to_dict()["stages"]["II_III_onset_m"] is None


def test_film_moves_the_onset_not_the_slope(runs):
    (a, ra), (b, rb) = [(f, runs[f]) for f in (1.5e-9, 3e-9)]
    da, _ = _onset(ra)
    db, _ = _onset(rb)
    assert (da - db) == pytest.approx(b - a, abs=1.0e-9)
    ka = _slope(np.asarray(ra.path["depth"]), np.asarray(ra.path["force"]), da + 2e-9, da + 10e-9)
    kb = _slope(np.asarray(rb.path["depth"]), np.asarray(rb.path["force"]), db + 2e-9, db + 10e-9)
    assert ka == pytest.approx(kb, rel=0.02)


def test_rigid_base_ends_the_curve_with_a_warning():
    r = simulate(SceneSpec(geometry="flat", t_e=0.0, t_c=T_C, c0=MEDIA["cacl2"].c0,
                           mesh="coarse", solver="scipy", film=3e-9, depth=T_C, steps=10))
    assert r.converged
    assert r.depth_reached <= T_C - 3e-9 + 1e-12
    assert any("rigid base" in w for w in r.warnings)
    assert math.isfinite(r.force[-1])


@pytest.mark.slow
@pytest.mark.parametrize("medium,t_c", [("cacl2", 152e-9), ("milliq", 320e-9)])
def test_table1_cells_reach_stage3(medium, t_c):
    """The paper's two cells, default preset (8 nm at the tip): docs/fe_stage3.md."""
    r = simulate(SceneSpec(t_c=t_c, c0=MEDIA[medium].c0, depth=t_c + 20e-9, steps=20))
    assert r.converged, r.status
    d0, i = _onset(r)
    assert t_c - 6e-9 < d0 < t_c - 3e-9
    d, f = np.asarray(r.path["depth"]), np.asarray(r.path["force"])
    assert f[i - 1] < 12e-12                          # Stage II: pN with Table 1's N
    k = _slope(d, f, d0 + 2e-9, d0 + 10e-9)
    assert 0.33 < k < 0.38                            # 0.358 N/m measured; paper 0.074-0.082
