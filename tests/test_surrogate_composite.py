"""The cell decomposition: Stage II table (fe-capsule) in series with a Stage III table
(fe-envelope), checked against the full scene. The FE is replaced by a stand-in
``afmcell.fe.scenes`` whose three scenes are closed forms obeying the two reductions exactly,
the full scene being their series composition (and ``afmcell.physics.shell`` by the
theory.md §8 formulas when this build does not have it)."""
import math
import sys
import types

import numpy as np
import pytest

from afmcell.fitting import stage23
from afmcell.fitting import surrogate as S
from afmcell.fitting import surrogate_cell as cell
from afmcell.fitting import surrogate_store as st

KT_VW = 1.38e-23 * 298 / 3e-29


def _k0_tau(E, t, R, nu, p):
    sqrt_by = E * t * t / math.sqrt(12 * (1 - nu * nu))
    return 8 * sqrt_by / R, p * R * R / (4 * sqrt_by)


def _capsule(spec, d):          # (kT/v_w) t_c^2 phi(u; N v_w, c0 v_w, R_t/t_c): a stand-in
    u = d / spec.t_c
    nv, cv, rt = spec.N * 3e-29, spec.c0 * 3e-29, spec.R_t / spec.t_c
    return KT_VW * spec.t_c ** 2 * nv * (1 + 20 * cv) * (1 + rt) * u ** 1.5 / (1.0 - u)


def _envelope(spec, d):         # k0 t_e phi(u; tau, t_e/R, R_t/t_e): a stand-in
    k0, tau = _k0_tau(spec.E_e, spec.t_e, spec.R, spec.nu, spec.p)
    u = d / spec.t_e
    return k0 * spec.t_e * (1 + tau) ** 0.5 * (1 + 0.2 * spec.R_t / spec.t_e) * u * (1 + 0.05 * u)


def _full(spec, d):
    out = []
    for di in np.atleast_1d(d):
        lo, hi = 0.0, min(di, spec.t_c * (1 - 1e-12))
        for _ in range(80):       # split the depth: capsule dc, envelope di - dc, equal forces
            dc = 0.5 * (lo + hi)
            if _capsule(spec, dc) < _envelope(spec, di - dc):
                lo = dc
            else:
                hi = dc
        out.append(_envelope(spec, di - 0.5 * (lo + hi)))
    return np.array(out)


@pytest.fixture
def stand_ins(monkeypatch, fake_fe_scenes):
    def simulate(spec, *, progress=None, keep_u=True):
        d = spec.depth * np.arange(1, spec.steps + 1) / spec.steps
        if spec.geometry == "flat":
            assert spec.t_e == 0.0
            f = _capsule(spec, d)
        elif spec.t_c == 0.0:
            f = _envelope(spec, d)
        else:
            f = _full(spec, d)
        return types.SimpleNamespace(depth=d, force=f, status="ok", depth_reached=float(d[-1]))

    scenes = fake_fe_scenes(simulate)
    import importlib.util
    if importlib.util.find_spec("afmcell.physics.shell") is None:
        shell = types.ModuleType("afmcell.physics.shell")
        shell.reissner_stiffness = lambda E, t, R, nu: _k0_tau(E, t, R, nu, 0.0)[0]
        shell.vella_tau = lambda p, E, t, R, nu: _k0_tau(E, t, R, nu, p)[1]
        monkeypatch.setitem(sys.modules, "afmcell.physics.shell", shell)
    return scenes


def _tables():
    cap = st.get_forward_model("fe-capsule").with_nodes(9)
    env = st.get_forward_model("fe-envelope").with_nodes(7)
    out = []
    for fm in (cap, env):
        fm = st.ForwardModel(fm.name, fm.description, functools_partial(fm), fm.reduction,
                             fm.axes, fm.u_axis, fm.base_params, fm.value, fm.stages, fm.settings)
        out.append(S.build(fm.forward, fm.axes, fm.u_axis, reduction=fm.reduction,
                           base_params=fm.base_params, stages=fm.stages, forward_name=fm.name,
                           forward_settings=fm.settings))
    return out


def functools_partial(fm):
    import functools
    kw = dict(fm.forward.keywords, steps=200)
    if "depth_fraction" in kw:
        kw["depth_fraction"] = 0.995      # as deep as the stand-in capsule can be compressed
    return functools.partial(fm.forward.func, **kw)


BOX = {"t_c": (150e-9, 450e-9, "lin"), "N": (3e23, 3e25, "log"), "p": (2e4, 3e5, "log"),
       "E_e": (5e7, 3e8, "log"), "R": (300e-9, 500e-9, "lin"), "c0": (3.3e22, 1e25, "log")}


def test_each_table_is_exact_dimensional_analysis(stand_ins):
    cap, env = _tables()
    for sur, name in ((cap, "fe-capsule"), (env, "fe-envelope")):
        fm = st.get_forward_model(name)
        rep = st.check(sur, functools_partial(fm), 6, seed=1)
        assert rep.passes(0.03), (name, rep.stages)         # 5-7 nodes per axis


def test_composite_matches_the_full_scene_and_fits(stand_ins):
    full = functools_partial(st.get_forward_model("fe"))
    cap, env = _tables()
    comp = cell.CompositeSurrogate(cap, env, box=BOX)
    rep = st.check(comp, full, 6, seed=2)
    assert set(rep.stages) == {"II", "III"}
    assert max(s["worst"] for s in rep.stages.values()) < 0.05, rep.stages
    # the fit through the composite recovers the capsule from data of the full scene
    true = {"t_c": 300e-9, "N": 3e24, "p": 8e4, "E_e": 1.15e8}
    d = np.linspace(2e-9, 380e-9, 120)
    base = dict(comp.base_params, R=400e-9, c0=1e23)
    spec = stand_ins.SceneSpec(**{k: v for k, v in {**base, **true}.items()
                                  if k in stand_ins.SceneSpec.__dataclass_fields__})
    rng = np.random.default_rng(0)
    f = _full(spec, d) + 10e-12 * rng.standard_normal(d.size)
    model = stage23.surrogate_model(comp, {"R": 400e-9, "c0": 1e23})
    r = stage23.fit_stage23(d, f, model, noise=10e-12, starts=2, compare=False,
                            box={k: BOX[k] for k in ("t_c", "N", "p", "E_e")},
                            fix={"p": 8e4})
    assert r.parameters["t_c"].value == pytest.approx(300e-9, rel=0.03)
    assert r.parameters["N"].value == pytest.approx(3e24, rel=0.15)


class _Exact:
    """A 'table' that calls its forward model: isolates the composition from interpolation."""

    def __init__(self, sur, forward, override=None):
        self.sur, self.forward, self.override = sur, forward, dict(override or {})
        self.u_axis, self.reduction, self.base_params = sur.u_axis, sur.reduction, sur.base_params
        self.method, self.meta = "exact", {}

    def coords_t(self, coords):
        return self.sur.coords_t(coords)

    def force(self, params, x):
        return self.forward({**params, **self.override}, x)


def test_series_composition_itself_is_exact(stand_ins):
    cap, env = _tables()
    exact = cell.CompositeSurrogate(
        _Exact(cap, functools_partial(st.get_forward_model("fe-capsule"))),
        _Exact(env, functools_partial(st.get_forward_model("fe-envelope")), {"t_c": 0.0}),
        box=BOX)
    rep = st.check(exact, functools_partial(st.get_forward_model("fe")), 6, seed=2)
    assert rep.stages["II"]["worst"] < 2e-3, rep.stages      # the full scene is the series
    assert rep.stages["III"]["worst"] < 0.03, rep.stages     # beyond the capsule run's depth


def test_cli_builds_both_tables_and_checks_their_composition(stand_ins, tmp_path, capsys):
    import json
    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    cap, env = tmp_path / "cap.npz", tmp_path / "env.npz"
    assert run_guarded(cli, ["surrogate", "build", "--forward", "fe-capsule", "-o", str(cap),
                             "--nodes", "4", "--json"]) == 0
    assert run_guarded(cli, ["surrogate", "build", "--forward", "fe-envelope", "-o", str(env),
                             "--nodes", "4", "--json"]) == 0
    capsys.readouterr()
    assert run_guarded(cli, ["surrogate", "check", str(cap), "--envelope", str(env),
                             "--n-points", "3", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["forward"] == "fe" and set(rep["stages"]) == {"II", "III"}
    assert "+" in rep["sha256"] and rep["n_failed"] == 0
    assert run_guarded(cli, ["surrogate", "check", str(env), "--envelope", str(cap)]) == 1
    assert "composes an fe-capsule" in capsys.readouterr().err
    # the composition has no FE run of its own: --depths outputs is an error, not nodes
    assert run_guarded(cli, ["surrogate", "check", str(cap), "--envelope", str(env),
                             "--n-points", "2", "--depths", "outputs"]) != 0
    err = capsys.readouterr().err
    assert "midpoints or nodes" in err and "Traceback" not in err


@pytest.mark.bench
def test_bench_composite_eval_time(stand_ins):
    import time
    cap, env = _tables()
    comp = cell.CompositeSurrogate(cap, env, box=BOX)
    p = comp.random_params(1, 3)[0]
    d = np.linspace(2e-9, 1.3 * p["t_c"], 300)
    comp.force(p, d)
    best = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20):
            comp.force(p, d)
        best.append((time.perf_counter() - t0) / 20)
    print(f"composite (capsule + envelope tables in series): {1e3 * min(best):.3f} ms per "
          "300-point curve")
