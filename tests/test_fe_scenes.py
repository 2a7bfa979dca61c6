"""Scene builder: parameter checks, what is meshed, supports, helpers."""
import math

import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.fe import mesh as M
from afmcell.fe.scenes import (SceneSpec, build_mesh, contact_radius, double_layer_eq20,
                               element_J, fixed_dofs, mesh_options, turgor_applies)


def test_defaults_are_table1_and_half_angle_is_stated():
    s = SceneSpec()
    assert (s.t_c, s.t_e, s.R, s.E_e, s.p) == (320e-9, 26e-9, 350e-9, 115e6, 80e3)
    d = s.as_dict()
    assert d["half_angle_deg"] == pytest.approx(15.0) and "half-angle" in d["angle_convention"]


@pytest.mark.parametrize("kw", [dict(geometry="cube"), dict(t_c=-1e-9), dict(mesh="huge"),
                                dict(t_e=0.0), dict(depth=0.0), dict(steps=0),
                                dict(geometry="flat", t_c=0.0, t_e=0.0), dict(max_step=-1.0)])
def test_bad_parameters_are_parameter_errors(kw):
    with pytest.raises(ParameterError):
        SceneSpec(**kw)


def test_parts_not_needed_are_not_meshed():
    env_only = build_mesh(SceneSpec(t_c=0.0, mesh="coarse", depth=20e-9))
    assert set(np.unique(env_only.mat)) == {M.MAT_ENVELOPE}
    on_base = build_mesh(SceneSpec(geometry="flat", t_e=0.0, mesh="coarse", depth=50e-9))
    assert set(np.unique(on_base.mat)) == {M.MAT_CAPSULE}
    assert not turgor_applies(SceneSpec(geometry="flat"), on_base)
    assert not turgor_applies(SceneSpec(p=0.0, mesh="coarse"), env_only)
    assert turgor_applies(SceneSpec(mesh="coarse"), env_only)


def test_fine_zone_follows_the_depth_and_presets_order():
    a = contact_radius(370e-9, 20e-9, math.radians(15))
    assert a == pytest.approx(20e-9 * math.cos(math.radians(15))
                              + (370e-9 - 20e-9 * (1 - math.sin(math.radians(15))))
                              * math.tan(math.radians(15)))
    h_cap = 20e-9 * (1 - math.sin(math.radians(15)))
    assert contact_radius(h_cap * (1 - 1e-9), 20e-9, math.radians(15)) == pytest.approx(
        contact_radius(h_cap * (1 + 1e-9), 20e-9, math.radians(15)), rel=1e-6)
    assert mesh_options(SceneSpec(depth=370e-9))["near"] == pytest.approx(1.2 * a + 40e-9)
    sizes = [build_mesh(SceneSpec(mesh=m, depth=100e-9)).n_elems
             for m in ("coarse", "default", "fine")]
    assert sizes[0] < sizes[1] < sizes[2]
    m = build_mesh(SceneSpec(mesh=2e-9, depth=100e-9))
    assert m.meta["h_near"] == 2e-9


def test_fixed_dofs_and_J():
    m = build_mesh(SceneSpec(mesh="coarse", depth=50e-9, support="equator"))
    f = fixed_dofs(m)
    assert np.all(np.isin(2 * m.node_sets["axis"], f))
    assert np.all(np.isin(2 * m.node_sets["sym_z"] + 1, f))
    assert not np.any(np.isin(2 * m.node_sets["sym_z"][1:], f))       # u_r free on the plane
    assert np.allclose(element_J(m, np.zeros(m.n_dofs)), 1.0)
    assert np.allclose(element_J(m, 0.02 * m.nodes.ravel()), 1.02 ** 3, rtol=1e-12)


def test_double_layer_eq20_value_at_contact():
    # theory.md §7: F_e(h = 0) = 2.314e-10 N with Table 1 and eps_r = 78.5
    assert double_layer_eq20(0.0) == pytest.approx(2.314e-10, rel=1e-3)
    assert double_layer_eq20(100e-9) == pytest.approx(2.314e-10 / math.e, rel=1e-3)


def test_turgor_beyond_the_inflation_limit_is_named():
    from afmcell.errors import NoEquilibriumError
    from afmcell.fe.scenes import simulate
    with pytest.raises(NoEquilibriumError, match="inflation limit"):
        simulate(SceneSpec(E_e=1e6, t_c=0.0, mesh="coarse", depth=5e-9, steps=1,
                           support="equator"))


def test_tail_steps_add_output_depths_over_the_last_fraction():
    """``tail_steps`` adds uniform output depths over the last TAIL_FRACTION of the depth
    (the capsule's compaction), keeps the uniform ones, and leaves a tail-less scene's cache
    key unchanged (a table built before the field re-runs nothing)."""
    from afmcell.fe.scenes import TAIL_FRACTION, _depth_targets
    from afmcell.fitting.surrogate_cell import _spec_key
    plain = SceneSpec(depth=100e-9, steps=10)
    np.testing.assert_allclose(_depth_targets(plain), 1e-8 * np.arange(1, 11), rtol=1e-12)
    tailed = plain.with_(tail_steps=6)
    d = _depth_targets(tailed)
    assert np.all(np.diff(d) > 0) and d[-1] == pytest.approx(100e-9, rel=1e-12)
    assert set(np.round(_depth_targets(plain) * 1e9, 6)) <= set(np.round(d * 1e9, 6))
    tail = d[d > 100e-9 * (1 - TAIL_FRACTION) * (1 + 1e-9)]
    # 6 tail depths spaced 2.5 nm, with the uniform 90 and 100 nm among them: 85 < d <= 100
    np.testing.assert_allclose(tail * 1e9, [87.5, 90.0, 92.5, 95.0, 97.5, 100.0], rtol=1e-9)
    assert _spec_key(plain) != _spec_key(tailed)
    key = dict(plain.as_dict())
    key.pop("tail_steps")
    assert _spec_key(plain) == _spec_key(key)
    with pytest.raises(ParameterError, match="tail_steps"):
        SceneSpec(tail_steps=-1)
