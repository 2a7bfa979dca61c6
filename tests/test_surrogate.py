"""Surrogate machinery: polynomial reproduction, convergence order, accuracy, storage, pools."""
import math
import time

import numpy as np
import pytest

from afmcell.errors import AfmcellError, ConvergenceError, InputError, ParameterError
from afmcell.fitting import surrogate as S
from afmcell.fitting import surrogate_store as st


@pytest.fixture(scope="module")
def closed_form():
    return st.get_forward_model("test-closed-form")


def _build(fm, f, method):
    axes = [S.Axis("rho", 0.02, 0.5, (2 if method == "linear" else 3) * f + 1, "log"),
            S.Axis("K", 0.01, 100.0, 4 * f + 1, "log")]
    u = S.Axis("u", 0.01, 3.0, 8 * f + 1, "log")
    return S.build(fm.forward, axes, u, reduction=fm.reduction, base_params=fm.base_params,
                   stages=fm.stages, method=method)


def cubic_poly(params, depth):
    a, b = params["a"], params["b"]
    return (1 + a - 2 * a ** 2 + 0.5 * a ** 3) * (2 + b ** 3) * (1 + depth - depth ** 3)


def test_cubic_reproduces_cubic_polynomials_exactly():
    axes = [S.Axis("a", -1.0, 2.0, 5), S.Axis("b", 0.0, 1.0, 4)]
    u = S.Axis("u", 0.0, 0.9, 6)
    sur = S.build(cubic_poly, axes, u, value="lin", method="cubic")
    for pt in sur.random_coords(10, 4):
        d = np.linspace(0.01, 0.9, 13)
        assert np.allclose(sur.force(pt, d), cubic_poly(pt, d), rtol=1e-12, atol=1e-12)
    lin = sur.with_method("linear")        # linear reproduces only multilinear functions
    pt = {"a": 0.37, "b": 0.61}
    assert not np.allclose(lin.force(pt, [0.5]), cubic_poly(pt, np.array([0.5])), rtol=1e-3)


@pytest.mark.parametrize("method,order", [("linear", 2.0), ("cubic", 4.0)])
def test_error_decreases_at_the_interpolation_order(closed_form, method, order):
    errs = [max(s["worst"] for s in st.check(_build(closed_form, f, method), closed_form.forward,
                                              20, 3).stages.values()) for f in (1, 2, 4)]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.4), (errs, rates)


def test_default_table_meets_two_percent(closed_form):
    sur = S.build(closed_form.forward, closed_form.axes, closed_form.u_axis,
                  reduction=closed_form.reduction, base_params=closed_form.base_params,
                  stages=closed_form.stages)
    rep = st.check(sur, closed_form.forward, 25, seed=11)
    assert set(rep.stages) == {"II", "III"}
    assert rep.passes(0.02), rep.stages
    assert rep.stages["II"]["median"] < 1e-3
    # the reduction really removes E and h: other (E, h) with the same (rho, K) give F_s * phi
    p = closed_form.reduction.expand({"rho": 0.1, "K": 1.0}, {"E": 5e2, "h": 120e-9})
    d = np.linspace(5e-9, 300e-9, 40)
    assert np.allclose(sur.force(p, d), closed_form.forward(p, d), rtol=2e-3)


def test_physical_api_edges(closed_form):
    sur = _build(closed_form, 1, "cubic")
    p = closed_form.reduction.expand({"rho": 0.1, "K": 1.0}, closed_form.base_params)
    assert sur.force(p, [-1e-9, 0.0]).tolist() == [0.0, 0.0]
    d, f = sur.curve(p)
    assert d.shape == f.shape == (sur.u_axis.n,) and np.all(np.diff(f) > 0)
    sur.force(p, [1e-9])            # below the first depth node: power-law continuation
    assert sur.last_extrapolated
    deep = sur.force(p, [4 * p["h"]])
    assert sur.last_extrapolated and np.isfinite(deep).all()
    bad = dict(p, R_t=0.9 * p["h"])
    with pytest.raises(ParameterError, match="outside the surrogate box"):
        sur.force(bad, [1e-8])


def test_save_load_roundtrip_and_integrity(tmp_path, closed_form):
    sur = _build(closed_form, 1, "cubic")
    sur.meta["forward_settings"] = dict(closed_form.settings)
    path = tmp_path / "t.npz"
    digest = st.save(sur, path)
    back = st.load(path, expect_forward="custom", expect_settings=closed_form.settings)
    assert back.meta["sha256"] == digest and back.meta["afmcell_version"]
    assert back.meta["created"].endswith("Z") and back.meta["build"]["n_points"] == 4 * 5
    p = closed_form.reduction.expand({"rho": 0.2, "K": 3.0}, closed_form.base_params)
    d = np.linspace(1e-8, 5e-7, 9)
    assert np.array_equal(back.force(p, d), sur.force(p, d))
    with pytest.raises(InputError, match="settings differ"):
        st.load(path, expect_settings={"model": "other", "nu": 0.5})
    with pytest.raises(InputError, match="forward model"):
        st.load(path, expect_forward="fe")
    # tamper with the table: the hash catches it
    z = dict(np.load(path))
    z["table"] = z["table"] * (1 + 1e-12)
    np.savez_compressed(tmp_path / "bad.npz", **z)
    with pytest.raises(InputError, match="hash"):
        st.load(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"nope")
    with pytest.raises(InputError):
        st.load(tmp_path / "junk.npz")


def test_process_pool_gives_the_serial_table(closed_form):
    axes = [S.Axis("rho", 0.05, 0.3, 4, "log"), S.Axis("K", 0.1, 10.0, 4, "log")]
    u = S.Axis("u", 0.05, 2.0, 6, "log")
    kw = dict(reduction=closed_form.reduction, base_params=closed_form.base_params)
    a = S.build(closed_form.forward, axes, u, workers=1, **kw)
    b = S.build(closed_form.forward, axes, u, workers=2, **kw)
    assert np.array_equal(a.table, b.table) and b.meta["build"]["workers"] == 2


def test_dask_scheduler_address(closed_form):
    distributed = pytest.importorskip("dask.distributed")
    axes = [S.Axis("rho", 0.05, 0.3, 4, "log"), S.Axis("K", 0.1, 10.0, 4, "log")]
    u = S.Axis("u", 0.05, 2.0, 6, "log")
    kw = dict(reduction=closed_form.reduction, base_params=closed_form.base_params)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        b = S.build(closed_form.forward, axes, u, scheduler=cluster.scheduler_address, **kw)
    a = S.build(closed_form.forward, axes, u, **kw)
    assert np.array_equal(a.table, b.table)


def flaky(params, depth):
    if params["a"] > 0.8:
        raise ConvergenceError("no convergence at a > 0.8", reason="test")
    return 1.0 + params["a"] + depth


def test_failed_forward_runs_are_recorded_not_filled():
    axes = [S.Axis("a", 0.0, 1.0, 5)]
    u = S.Axis("u", 0.1, 1.0, 4)
    with pytest.raises(ConvergenceError, match="1 of 5 forward runs failed"):
        S.build(flaky, axes, u)
    sur = S.build(flaky, axes, u, max_failed_fraction=0.5, method="linear")
    assert sur.meta["build"]["n_failed"] == 1
    assert "a > 0.8" in sur.meta["build"]["failures"][0]["reason"]
    assert np.isnan(sur.force({"a": 0.95}, [0.5])).all()


def test_fe_forward_model_missing_is_a_clear_error():
    import importlib.util
    if importlib.util.find_spec("afmcell.fe.scenes") is not None:
        pytest.skip("this build has the FE scenes module")
    with pytest.raises(AfmcellError, match="FE forward model is not available"):
        st.get_forward_model("fe")
    with pytest.raises(ParameterError, match="unknown forward model"):
        st.get_forward_model("nope")


def test_axis_validation():
    with pytest.raises(ParameterError):
        S.Axis("x", 0.0, 1.0, 3, "log")
    with pytest.raises(ParameterError):
        S.Axis("x", 1.0, 1.0, 3)
    assert S.Axis("x", 1.0, 100.0, 3, "log").refined(2).nodes().tolist() == pytest.approx(
        [1.0, 10 ** 0.5, 10.0, 10 ** 1.5, 100.0])


@pytest.mark.bench
def test_bench_eval_time_per_curve(closed_form):
    sur = S.build(closed_form.forward, closed_form.axes, closed_form.u_axis,
                  reduction=closed_form.reduction, base_params=closed_form.base_params,
                  stages=closed_form.stages)
    p = closed_form.reduction.expand({"rho": 0.1, "K": 1.0}, closed_form.base_params)
    d = np.linspace(1e-9, 600e-9, 500)
    for method in ("linear", "cubic"):
        s = sur.with_method(method)
        s.force(p, d)
        batches = []                   # best of 5 batches: the machine is shared
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(200):
                s.force(p, d)
            batches.append((time.perf_counter() - t0) / 200)
        dt = min(batches)
        print(f"surrogate {method}: {dt * 1e3:.3f} ms per 500-point curve")
        assert dt < 1e-3


def test_graded_axis_reproduces_cubics_and_survives_storage(tmp_path):
    u = S.Axis.graded("u", [0.0, 0.05, 0.1, 0.3, 0.6, 0.62, 0.64, 0.9])
    assert not u.uniform and u.n == 8
    sur = S.build(cubic_poly, [S.Axis("a", -1.0, 2.0, 5), S.Axis.graded("b", [0, .2, .25, .7, 1])],
                  u, value="lin", method="cubic")
    d = np.linspace(0.01, 0.9, 23)
    for pt in sur.random_coords(5, 8):
        assert np.allclose(sur.force(pt, d), cubic_poly(pt, d), rtol=1e-11, atol=1e-12)
    st.save(sur, tmp_path / "g.npz")
    back = st.load(tmp_path / "g.npz")
    assert back.u_axis == u and np.allclose(back.force(pt, d), sur.force(pt, d), rtol=0, atol=0)
    r = u.refined(2)
    assert r.n == 15 and np.allclose(r.nodes()[::2], u.nodes())
    with pytest.raises(ParameterError):
        S.Axis("u", 0.0, 1.0, 3, "lin", (0.0, 0.7, 0.5))


def _smooth(params, depth):
    a, b = params["a"], params["b"]
    return np.exp(np.sin(1.3 * a) + 0.4 * a * b) * (1 + depth + 0.3 * np.sin(3 * depth * b))


@pytest.mark.parametrize("graded", [False, True])
def test_cubic_left_axis_ignores_rows_appended_above(graded, tmp_path):
    """A ``cubic-left`` axis: rows appended above its end leave the table below bit-identical
    (the centred stencil does not: its last interval takes the new row), it still reproduces
    cubics exactly, and its rule survives storage."""
    u = S.Axis("u", 0.0, 1.0, 9)
    b = S.Axis("b", 0.0, 1.0, 5)

    def a_axis(hi, n, interp):
        if graded:
            return S.Axis.graded("a", [-1.0, -0.6, 0.0, 0.3, 1.0, 1.6, 2.5][:n], interp=interp)
        return S.Axis("a", -1.0, hi, n, interp=interp)

    grids = [(1.0, 5), (2.5, 7)] if graded else [(1.0, 5), (2.0, 7)]
    pts = [{"a": a, "b": bb} for a, bb in zip(np.linspace(-0.99, 0.999, 17), np.linspace(0, 1, 17))]
    d = np.linspace(0.02, 1.0, 11)
    for interp, same in (("cubic-left", True), ("", False)):
        small, big = (S.build(_smooth, [a_axis(hi, n, interp), b], u, value="lin")
                      for hi, n in grids)
        fs = np.array([small.force(p, d) for p in pts])
        fb = np.array([big.force(p, d) for p in pts])
        rel = np.max(np.abs(fb / fs - 1))
        if same:
            assert rel < 1e-12, rel
        else:
            assert rel > 1e-4, rel            # the test can fail: centred stencils move
    left = S.build(cubic_poly, [a_axis(*grids[1], "cubic-left"), b], u, value="lin")
    for pt in left.random_coords(8, 2):
        assert np.allclose(left.force(pt, d), cubic_poly(pt, d), rtol=1e-11, atol=1e-12)
    st.save(left, tmp_path / "l.npz")
    back = st.load(tmp_path / "l.npz")
    assert back.axes[0].interp == "cubic-left" and back.axes[0] == left.axes[0]
    assert back.axes[0].refined(2).interp == "cubic-left"
    with pytest.raises(ParameterError, match="interp"):
        S.Axis("a", 0.0, 1.0, 4, interp="pchip")
