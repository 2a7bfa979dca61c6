"""The FE plug-in path, exercised with a stand-in ``afmcell.fe.scenes`` that has the scene API
(SceneSpec / simulate / SimResult fields) of issue 4 and a closed-form curve."""
import types

import numpy as np
import pytest

from afmcell.errors import ConvergenceError
from afmcell.fitting import surrogate as S
from afmcell.fitting import surrogate_store as st


def _curve(spec, d):
    # a smooth two-stage stand-in: capsule ~ N d^2 then a spring ~ E_e beyond t_c, the
    # transition width scaling with t_c (as the FE's does, in u = d / t_c)
    w = 0.05 * spec.t_c
    ramp = w * np.logaddexp(0.0, (d - spec.t_c) / w)
    return 1e-12 * spec.N / 1e24 * (d / spec.t_c) ** 2 + 1e-9 * spec.E_e * ramp * (1 + spec.p / 1e6)


@pytest.fixture
def fake_scenes(fake_fe_scenes):
    calls = []

    def simulate(spec, *, progress=None, keep_u=True):
        calls.append(spec)
        d = spec.depth * np.arange(1, spec.steps + 1) / spec.steps
        stop = len(d) // 2 if spec.N > 3e26 else len(d)
        status = "ok" if stop == len(d) else f"line search failed at depth {d[stop - 1]:.3g} m"
        return types.SimpleNamespace(depth=d[:stop], force=_curve(spec, d[:stop]), status=status,
                                     depth_reached=float(d[stop - 1]))

    mod = fake_fe_scenes(simulate)
    mod.calls = calls
    return mod


def test_fe_forward_maps_parameters_and_interpolates(fake_scenes):
    fm = st.get_forward_model("fe")
    assert fm.name == "fe" and fm.settings["mesh"] == "coarse"
    params = dict(fm.base_params, t_c=300e-9, N=1e24, p=80e3, E_e=115e6, c0=1e23)
    d = np.linspace(5e-9, 420e-9, 57)
    f = fm.forward(params, d)
    spec = fake_scenes.calls[-1]
    assert spec.depth == pytest.approx(420e-9) and spec.mesh == "coarse" and spec.steps == 40
    assert spec.N == 1e24 and spec.c0 == 1e23 and spec.R_t == 20e-9
    assert np.allclose(f, _curve(spec, d), rtol=2e-2)          # pchip over 40 FE steps
    with pytest.raises(ConvergenceError, match="FE run stopped"):
        fm.forward(dict(params, N=5e26), d)


def test_fe_table_builds_checks_and_records_failures(fake_scenes):
    fm = st.get_forward_model("fe")
    axes = [S.Axis("t_c", 150e-9, 450e-9, 4, "lin"), S.Axis("N", 1e23, 1e27, 5, "log")]
    base = dict(fm.base_params, p=80e3, E_e=115e6, c0=1e23)
    red = S.Reduction([a.name for a in axes], depth_scale="t_c")
    sur = S.build(fm.forward, axes, fm.u_axis, reduction=red, base_params=base,
                  stages=fm.stages, forward_name="fe", forward_settings=fm.settings,
                  max_failed_fraction=0.5)
    assert sur.meta["build"]["n_failed"] == 4          # the N = 1e27 row stops half-way
    assert all("FE run stopped" in e["reason"] for e in sur.meta["build"]["failures"])
    ok = S.Surrogate(axes[:1] + [S.Axis("N", 1e23, 1e26, 4, "log")], sur.u_axis,
                     sur.table[:, :4], red, base, "log", "cubic", sur.stages, sur.meta)
    rep = st.check(ok, fm.forward, 8, seed=2)
    assert rep.n_failed == 0 and set(rep.stages) == {"II", "III"}
    assert max(s["worst"] for s in rep.stages.values()) < 0.1, rep.stages   # a 4 x 4 table


def test_check_at_the_fe_runs_own_output_depths(fake_scenes):
    """``depths="outputs"`` compares an FE table at the fresh run's own output depths (a run to
    the deepest midpoint, the forward settings' steps and tail), so the reference is not an
    interpolation between its steps; ``u_range`` keeps only part of the normalised depth;
    a table whose forward model has no FE steps cannot be checked that way."""
    from afmcell.errors import ParameterError
    from afmcell.fe.steps import TAIL_FRACTION, output_fractions
    f = output_fractions(40, 15)
    # the tail 0.86-1.00 by 0.01 and the uniform steps 0.875-1 by 0.025 share 0.9, 0.95 and 1
    assert f.size == 40 + 15 - 3 and f[-1] == 1.0 and f[0] == pytest.approx(1 / 40)
    assert np.sum(f > 1 - TAIL_FRACTION) == 15 + 6 - 3
    fm = st.get_forward_model("fe")
    axes = [S.Axis("t_c", 150e-9, 450e-9, 4, "lin"), S.Axis("N", 1e23, 1e26, 4, "log")]
    base = dict(fm.base_params, p=80e3, E_e=115e6, c0=1e23)
    red = S.Reduction([a.name for a in axes], depth_scale="t_c")
    sur = S.build(fm.forward, axes, fm.u_axis, reduction=red, base_params=base,
                  stages=fm.stages, forward_name="fe", forward_settings=fm.settings)
    p = sur.random_params(1, 3)[0]
    d, u = sur.check_depths(p, "outputs")
    mid = sur.check_depths(p, "midpoints")[1]
    assert u[-1] == pytest.approx(mid[-1]) and d.size == fm.settings["steps"]
    fake_scenes.calls.clear()
    rep = st.check(sur, fm.forward, 3, seed=3, depths="outputs")
    for spec in fake_scenes.calls:                     # each run is asked for its own outputs
        assert spec.depth == pytest.approx(mid[-1] * spec.t_c, rel=1e-9)
    part = st.check(sur, fm.forward, 3, seed=3, depths="outputs", u_range=(0.0, 0.5))
    assert rep.to_dict()["depths"] == "outputs" and part.to_dict()["u_range"] == [0.0, 0.5]
    assert part.stages["II"]["n_points"] == 3 and part.stages["III"]["n_points"] == 0
    assert part.stages["II"]["worst"] <= rep.stages["II"]["worst"]
    closed = st.get_forward_model("test-closed-form")
    tab = S.build(closed.forward, closed.axes, closed.u_axis, reduction=closed.reduction,
                  base_params=closed.base_params, stages=closed.stages,
                  forward_name=closed.name, forward_settings=closed.settings)
    with pytest.raises(ParameterError, match="need an FE table"):
        tab.check_depths(tab.random_params(1, 0)[0], "outputs")
