"""The shipped Stage II table (fe-capsule-t1): the capsule on a rigid sphere, from the FE.

- its metadata (forward model, settings, box, no failed points) and hash check;
- the dimensional reduction (round trip; the depth scale is ``t_c - h_f``, the FE film);
- the table against fresh FE runs at held-out points between the nodes of every axis (one
  fast point; more with -m slow);
- the part the reduction leaves out, the cell radius, measured against the FE (R 200 vs
  800 nm: within the stated 3 %);
- the cell model refuses a point outside the table instead of extrapolating.
- the cell model's composition against the stored full FE runs at N 1.4e25-4.8e26 (the
  capsule as part of the wall, docs/highn_coupling.md) and unchanged below 1e25.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from afmcell.errors import InputError, ParameterError
from afmcell.fitting import surrogate_cell as cell
from afmcell.fitting.cell_model import CellModel, capsule_table_path, load_capsule_table
from afmcell.fitting.surrogate_store import CAPSULE_T1_SETTINGS
from afmcell.params import MEDIA

HALF = math.radians(15.0)
#: measured (docs/inversion_history.md, "The Stage II table"): worst relative error of the table
#: against fresh FE runs at held-out points, over v = d/(t_c - h_f) in [0.05, 0.99]
TABLE_TOL = 0.03


def _fe(params, depth):
    return cell.fe_forward(params, depth, **CAPSULE_T1_SETTINGS)


def test_capsule_table_is_shipped_with_its_metadata():
    cap = load_capsule_table()
    m = cap.meta
    assert m["forward"] == "fe-capsule-t1"
    assert m["forward_settings"]["geometry"] == "sphere" and m["forward_settings"]["mesh"] == "coarse"
    assert m["build"]["n_failed"] == 0 and not np.any(np.isnan(cap.table))
    assert m["afmcell_version"] and m["sha256"] and m["created"]
    assert [a.name for a in cap.axes] == ["Nv", "cv", "rt"]
    assert cap.base_params["E_e"] == 1e11 and cap.base_params["p"] == 0.0
    # the box of issue 6 (N 1e22-1e27 m^-3), Milli-Q to 1 M, t_c 50-600 nm with a 20 nm tip
    vw = cap.base_params["v_w"]
    lo, hi = (cap.axes[0].lo / vw, cap.axes[0].hi / vw)
    assert lo == pytest.approx(1e22) and hi == pytest.approx(1e27)
    assert np.allclose(10 ** np.asarray(cap.axes[0].points) / vw,
                       [1e22, 1e23, 3.33e23, 1e24, 1e25, 1e26, 1e27], rtol=2e-3)
    assert cap.axes[0].interp == "cubic-left"
    assert m["build"]["n_points"] == 7 * 6 * 13
    # c0 v_w: 5 log-uniform nodes from Milli-Q to 1 M and (session 10) 3.4e-6 in the first cell
    assert np.allclose(10 ** np.asarray(cap.axes[1].points),
                       [1e-6, 3.403e-6, 1.158e-5, 1.342e-4, 1.554e-3, 1.8e-2], rtol=1e-3)
    # R_t/t_c: 13 log-spaced nodes (7 in session 8, each interval halved in session 10),
    # t_c 600, 488, 397, 322, 262, 213, 172, 141, 114, 93, 75.4, 61.5, 50 nm
    assert np.allclose(20e-9 / 10 ** np.asarray(cap.axes[2].nodes_t()),
                       [600e-9, 487.8e-9, 397e-9, 322.4e-9, 262e-9, 213.1e-9, 172e-9, 140.8e-9,
                        114e-9, 93.1e-9, 75.4e-9, 61.5e-9, 50e-9], rtol=3e-3)
    # the table is what `afmcell surrogate build --forward fe-capsule-t1` tabulates
    from afmcell.fitting.surrogate_store import get_forward_model
    fm = get_forward_model("fe-capsule-t1")
    assert fm.axes == cap.axes and fm.u_axis == cap.u_axis
    assert dict(m["forward_settings"]) == fm.settings
    assert cap.axes[1].hi / vw == pytest.approx(6.02214076e26, rel=5e-3)      # 1 M
    assert 20e-9 / cap.axes[2].hi == pytest.approx(50e-9) and \
        20e-9 / cap.axes[2].lo == pytest.approx(600e-9)


def test_an_edited_table_is_refused(tmp_path):
    from afmcell.fitting.surrogate_store import load
    import json
    with np.load(capsule_table_path(), allow_pickle=False) as z:
        table, meta = np.array(z["table"]), str(z["meta"])
    table[0, 0, 0, 5] += 1e-3
    bad = tmp_path / "bad.npz"
    np.savez(bad, table=table, meta=meta)
    with pytest.raises(InputError, match="hash"):
        load(bad)
    assert json.loads(meta)["forward"] == "fe-capsule-t1"


def _with_rows(cap, keep: int, extra=()):
    """The capsule table with its first ``keep`` N rows and ``extra`` (Nv, ln-offset) rows
    appended above: the top kept row shifted by the offset (any values would do)."""
    from afmcell.fitting import surrogate as S
    a = cap.axes[0]
    t = list(a.nodes_t()[:keep])
    rows = [cap.table[:keep]]
    for nv, off in extra:
        t.append(math.log10(nv))
        rows.append(cap.table[keep - 1:keep] + off)
    ax = S.Axis.graded("Nv", 10 ** np.asarray(t), "log", a.interp)
    return S.Surrogate((ax, *cap.axes[1:]), cap.u_axis, np.concatenate(rows), cap.reduction,
                       dict(cap.base_params), cap.value, cap.method, dict(cap.stages), {})


def test_rows_above_1e25_leave_the_table_below_unchanged():
    """The N axis is local upwards (``cubic-left``): with the 1e26/1e27 rows, or any others
    appended above 1e25, the table between 1e24 and 1e25 (and everywhere below 1e25) is the
    5-row table's to round-off; the 5-row table's own centred rule gives the same values
    there (the surface the fit was validated on, session 5)."""
    cap = load_capsule_table()
    vw = cap.base_params["v_w"]
    five = _with_rows(cap, 5)
    other = _with_rows(cap, 5, [(1e-3, 0.7), (5e-3, 3.0), (3e-2, -1.0)])
    pts = five.random_coords(40, 3, {"Nv": (1e24 * vw, 1e25 * vw)}) + \
        five.random_coords(20, 4, {"Nv": (1e22 * vw, 1e25 * vw)}) + \
        [{"Nv": 1e25 * vw, "cv": 1e-4, "rt": 0.1}]
    d_v = np.linspace(0.03, 0.99, 25)
    worst = 0.0
    for z in pts:
        p = cap.reduction.expand(z, cap.base_params)
        d = d_v * cap.reduction.reduce(p)[2]
        f5 = five.force(p, d)
        for sur in (cap, other):
            worst = max(worst, float(np.max(np.abs(sur.force(p, d) / f5 - 1))))
    assert worst < 1e-12, worst
    # the 5-row table's centred rule: the same between 1e24 and 1e25 (there its stencil ended
    # at 1e25 as cubic-left's does); the centred rule on all 7 rows would move it
    from afmcell.fitting import surrogate as S
    centred5 = S.Surrogate((S.Axis.from_dict({**five.axes[0].to_dict(), "interp": ""}),
                            *five.axes[1:]), five.u_axis, five.table, five.reduction,
                           dict(five.base_params), five.value, five.method, dict(five.stages))
    centred7 = S.Surrogate((S.Axis.from_dict({**cap.axes[0].to_dict(), "interp": ""}),
                            *cap.axes[1:]), cap.u_axis, cap.table, cap.reduction,
                           dict(cap.base_params), cap.value, cap.method, dict(cap.stages))
    same, moved = 0.0, 0.0
    for z in pts[:40]:
        p = cap.reduction.expand(z, cap.base_params)
        d = d_v * cap.reduction.reduce(p)[2]
        same = max(same, float(np.max(np.abs(centred5.force(p, d) / cap.force(p, d) - 1))))
        moved = max(moved, float(np.max(np.abs(centred7.force(p, d) / cap.force(p, d) - 1))))
    assert same < 1e-12 and moved > 0.01, (same, moved)


def test_reduction_round_trip_and_film_depth_scale():
    red = cell.CapsuleFilmReduction()
    base = load_capsule_table().base_params
    p = red.expand({"Nv": 3e-5, "cv": 2e-3, "rt": 0.2}, base)
    assert p["t_c"] == pytest.approx(100e-9) and p["N"] == pytest.approx(1e24)
    z, fs, ds = red.reduce(p)
    assert z == pytest.approx({"Nv": 3e-5, "cv": 2e-3, "rt": 0.2})
    assert ds == pytest.approx(100e-9 - 4e-9)                  # t_c - h_f, h_f = 4 nm
    from afmcell.params import K_B
    assert fs == pytest.approx(K_B * 298.0 / 3e-29 * 1e-14, rel=1e-12)      # kT/v_w t_c^2
    thin = red.expand({"Nv": 3e-5, "cv": 2e-3, "rt": 0.4}, base)   # t_c = 50 nm
    assert red.reduce(thin)[2] == pytest.approx(50e-9 - 4e-9)


#: measured at the held-out points of test_table_matches_fresh_fe_slow with the 7-node
#: R_t/t_c table (session 8), from v = 0.2 where the force reaches 1 pN: 0.9-1.9 % (the
#: 4-node table: 1.5-2.0 %); below 1 pN (N ~ 2e22-3e22, under 0.1 pN) up to 4.2 %, where
#: the FE itself repeats to only ~8 % (docs/surrogate.md, session 8)
TABLE_TOL_DEEP = 0.025
TABLE_TOL_SUB_PN = 0.05


def _table_error(Nv, cv, rt, R=None, v_min=0.05, min_force=0.0):
    """Worst relative error of the shipped table against a fresh FE run, from ``v_min`` and
    where the FE force is at least ``min_force`` (None if no depth is left)."""
    cap = load_capsule_table()
    p = cap.reduction.expand({"Nv": Nv, "cv": cv, "rt": rt}, cap.base_params)
    if R is not None:
        p["R"] = R
    d, v = cap.check_depths(p)
    sel = v >= v_min
    d = d[sel]
    f_fe = _fe(p, d)
    keep = f_fe >= min_force
    if not keep.any():
        return None
    return float(np.max(np.abs(cap.force(p, d[keep]) / f_fe[keep] - 1)))


def test_table_matches_fresh_fe_at_a_held_out_point():
    # between the nodes of all three axes (Nv nodes 1e22, 1e23, 3.3e23, 1e24, 1e25 m^-3 x v_w; cv
    # 1.1 decades apart; rt 0.36 decades): N = 1.8e23, c0 v_w = 4e-4, t_c = 150 nm
    assert _table_error(5.5e-6, 4e-4, 20.0 / 150.0) < TABLE_TOL


def test_table_between_r_t_nodes_at_a_dense_capsule():
    """The 7-node R_t/t_c axis (session 8): N = 8.8e25, c0 = 1.6e24 m^-3, t_c = 169 nm, where
    the 4-node table was 4.8 % off the FE from v = 0.05 (1.45 % from 0.2) and the 7-node
    table 1.7 % (0.55 %): from v = 0.05 the capsule there carries 10-4800 pN."""
    vw = 3e-29
    assert _table_error(8.8e25 * vw, 1.6e24 * vw, 20.0 / 169.0) < 0.025


COMPACTION_RUNS = Path(__file__).parent / "data" / "capsule_compaction_runs.npz"
#: session 9 (docs/surrogate.md): at v >= 0.9, where the force >= 5 pN, the table built from
#: the FE runs with 15 tail output depths is 0.73-1.21 % off these 4 held-out FE runs
#: (themselves with the tail); the table from 40 uniform steps was 2.3-3.7 % off them
COMPACTION_TOL = 0.015


@pytest.mark.parametrize("i", [1, 14, 17, 20])
def test_table_at_compaction_against_held_out_fe_runs(i):
    """Held-out FE runs of ``surrogate check --seed 8`` (N 9e24-8.6e26, t_c 238-504 nm; the
    fresh runs stored as they were made, with the shipped settings' tail), from v = 0.9 to
    the last check depth (v = 0.985): the table within COMPACTION_TOL."""
    from scipy.interpolate import PchipInterpolator
    with np.load(COMPACTION_RUNS) as z:
        nv, cv, rt = z[f"p{i}_coords"]
        d_run, f_run = z[f"p{i}_depth"], z[f"p{i}_force"]
    cap = load_capsule_table()
    p = cap.reduction.expand({"Nv": nv, "cv": cv, "rt": rt}, cap.base_params)
    d, v = cap.check_depths(p)
    assert d.max() == pytest.approx(d_run.max(), rel=1e-9)      # the run ends at the last depth
    f_fe = PchipInterpolator(d_run, f_run)(d)                  # as fe_forward interpolates
    sel = (v >= 0.9) & (f_fe >= 5e-12)
    assert sel.sum() >= 8
    assert np.max(np.abs(cap.force(p, d[sel]) / f_fe[sel] - 1)) < COMPACTION_TOL


#: session 10: the soft start (v < 0.2) at two held-out points between R_t/t_c nodes (N 9e24,
#: t_c 504 nm; N 3.6e26, 298 nm), at their runs' own outputs where the force is >= 5 pN: with
#: 7 R_t/t_c nodes the table was up to 3.7 % off there (the axis's interpolation: with t_c on
#: a node, 0.2 %), with 13 at most 0.65 %
SOFT_START_TOL = 0.012


@pytest.mark.parametrize("i", [17, 20])
def test_table_in_the_soft_start_against_held_out_fe_runs(i):
    with np.load(COMPACTION_RUNS) as z:
        nv, cv, rt = z[f"p{i}_coords"]
        d_run, f_run = z[f"p{i}_depth"][1:], z[f"p{i}_force"][1:]
    cap = load_capsule_table()
    p = cap.reduction.expand({"Nv": nv, "cv": cv, "rt": rt}, cap.base_params)
    v = d_run / cap.reduction.reduce(p)[2]
    sel = (v < 0.2) & (f_run >= 5e-12)
    assert sel.sum() >= 7
    assert np.max(np.abs(cap.force(p, d_run[sel]) / f_run[sel] - 1)) < SOFT_START_TOL


#: session 10: the held-out point of ``surrogate check --seed 8`` in the first c0 cell (N 1.3e24,
#: c0 5.5e22 m^-3, t_c 220 nm) at its run's own output depths, v 0.2-0.99 and >= 5 pN: the table
#: with 5 c0 nodes was 1.6-2.4 % above the run at every depth (0.5 % with c0 on a node); with
#: the node at c0 v_w = 3.4e-6, at most 0.36 %
FIRST_C0_CELL_TOL = 0.01


def test_table_in_the_first_c0_cell_against_a_held_out_fe_run():
    with np.load(COMPACTION_RUNS) as z:
        nv, cv, rt = z["p15_coords"]
        d_run, f_run = z["p15_depth"][1:], z["p15_force"][1:]
    cap = load_capsule_table()
    p = cap.reduction.expand({"Nv": nv, "cv": cv, "rt": rt}, cap.base_params)
    v = d_run / cap.reduction.reduce(p)[2]
    sel = (v >= 0.2) & (v <= 0.99) & (f_run >= 5e-12)
    assert sel.sum() >= 20 and cv < cap.axes[1].nodes()[1] * 0.6   # well inside the first cell
    assert np.max(np.abs(cap.force(p, d_run[sel]) / f_run[sel] - 1)) < FIRST_C0_CELL_TOL


@pytest.mark.slow
@pytest.mark.parametrize("Nv,cv,rt", [(1e-6, 3e-6, 0.3), (1e-5, 5e-3, 0.06),
                                      (5e-7, 5e-5, 0.15),
                                      # N = 3e24, between the 1e24 and 1e25 nodes (session 5:
                                      # 1.5 % and 1.7 % from v = 0.2), 28 mM and Milli-Q-like
                                      (9e-5, 5e-4, 0.1), (9e-5, 1e-5, 0.07)])
def test_table_matches_fresh_fe_slow(Nv, cv, rt):
    resolved = _table_error(Nv, cv, rt, v_min=0.2, min_force=1e-12)
    if resolved is None:                     # the whole run under 1 pN: the soft gels
        assert _table_error(Nv, cv, rt, v_min=0.2) < TABLE_TOL_SUB_PN
    else:
        assert resolved < TABLE_TOL_DEEP


@pytest.mark.slow
def test_cell_radius_moves_stage2_by_a_few_percent():
    """The table is for R = 350 nm; the FE at 200 and 800 nm (CaCl2, Table 1 N, 152 nm)
    differs from it by the stated -3 / +2.5 %, not more."""
    for R in (200e-9, 800e-9):
        assert _table_error(2.6e23 * 3e-29, MEDIA["cacl2"].c0 * 3e-29, 20 / 152, R=R) < 0.04


def test_cell_model_refuses_points_outside_the_table():
    model = CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)
    d = np.linspace(1e-9, 300e-9, 50)
    with pytest.raises(ParameterError, match="capsule table"):
        model({"t_c": 700e-9, "N": 1e24, "p": 8e4, "E_e": 1e8, "R": 350e-9}, d)
    with pytest.raises(ParameterError, match="capsule table"):
        model({"t_c": 200e-9, "N": 1e28, "p": 8e4, "E_e": 1e8, "R": 350e-9}, d)
    with pytest.raises(ParameterError, match="bath"):
        CellModel(c0=1e28, R_t=20e-9, half_angle=HALF)


def test_cell_model_stage2_is_the_capsule_table():
    """Before the tip meets the envelope the cell model's force is the capsule's (the
    envelope, at pN, adds < 0.1 nm); the capsule takes no more depth than t_c - h_f."""
    model = CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)
    prm = {"t_c": 152e-9, "N": 2.6e23, "p": 8e4, "E_e": 1.15e8, "R": 350e-9}
    dc, Fc, dmax = model.capsule_curve(prm)
    # t_c - h_f, less the thinning by turgor: 0.206 t_c p R/(E_e t_e) + 0.38 nm
    s_t = 8e4 * 350e-9 / (1.15e8 * 26e-9)
    assert dmax == pytest.approx(148e-9 - 0.206 * 152e-9 * s_t - 0.38e-9, rel=1e-9)
    d = np.linspace(20e-9, 140e-9, 13)
    F = model(prm, d)
    Fcap = np.interp(d, dc, Fc)
    assert np.max(np.abs(F / Fcap - 1)) < 0.01
    # Stage III: beyond t_c - h_f the force rises at the envelope's stiffness (0.1-0.5 N/m)
    F3 = model(prm, np.array([dmax + 10e-9, dmax + 20e-9]))
    k = (F3[1] - F3[0]) / 10e-9
    assert 0.1 < k < 0.6


def test_fe_capsule_family_for_the_model_contact():
    """capsule-fe (the model-based contact's default family): the FE capsule at Table 1's N
    in series with a spring k_e; onset at t_c - h_f, slope k_e beyond it; scaled(f) scales the
    Stage II force by about f."""
    from afmcell.fitting.cell_model import CapsuleFEFamily
    fam = CapsuleFEFamily(MEDIA["cacl2"].c0, 20e-9, HALF)
    m = fam.make(t_c=152e-9, k_e=0.08)
    assert m.stage3_onset() == pytest.approx(148e-9 - 0.38e-9)      # no turgor known: p = 0
    d = np.linspace(1e-9, 200e-9, 400)
    F = m.force(d)
    assert np.all(np.diff(F) > 0)
    k = (m.force(np.array([190e-9]))[0] - m.force(np.array([170e-9]))[0]) / 20e-9
    assert k == pytest.approx(0.08, rel=0.02)
    f2 = fam.scaled(2.0).make(t_c=152e-9, k_e=0.08).force(np.array([100e-9]))[0]
    assert 1.6 < f2 / m.force(np.array([100e-9]))[0] < 2.5
    assert fam.describe()["family"] == "capsule-fe"


#: full capsule-on-envelope FE runs over the recovery box at high N (session 6): 6 with N
#: 3e25-3e26 (synth_fe.generate_fe(..., box={**BOX, "N": (3e25, 3e26, "log")}, n=3, seed=3,
#: runs_file=...)) and 10 with N 1e25-1e27 (the same with (1e25, 1e27), n=5, seed=4; 1 stalled)
N26_RUNS = Path(__file__).parent / "data" / "fe_box_runs_n26.npz"
N25_27_RUNS = Path(__file__).parent / "data" / "fe_box_runs_n25_27.npz"


#: the stored runs below 1e25 m^-3, where the plain series is within ~1 % (median)
LOW_N_RUNS = [Path(__file__).parent / "data" / "fe_box_runs_highN.npz",
              Path(__file__).parent / "data" / "fe_box_runs.npz",
              Path(__file__).parent.parent / "sample_curves" / "fe_runs.npz"]


def _bench(path, coupling):
    """Per stage the median of the stored runs' median relative force errors (what
    ``afmcell bench surrogate`` reports as "median of run medians", without its timing)."""
    from afmcell.fitting.cell_model import composition_errors
    from afmcell.fitting.synth_fe import load_runs
    per = {"II": [], "III": []}
    runs = [(c, r) for c, r in load_runs(path).values() if not isinstance(r, str)]
    for cell_, run in runs:
        sp = run["spec"]
        model = CellModel(c0=float(sp["c0"]), R_t=float(sp["R_t"]),
                          half_angle=float(sp["half_angle"]), coupling=coupling)
        e = composition_errors(run, cell_, float(sp["c0"]), model=model)
        for st in per:
            if e[st]:
                per[st].append(e[st]["median"])
    return len(runs), {st: {"median": float(np.median(v))} for st, v in per.items()}


@pytest.mark.parametrize("path,n_runs", [(N26_RUNS, 6), (N25_27_RUNS, 9)])
def test_composition_within_a_few_percent_at_high_n(path, n_runs):
    """The capsule as part of the wall (cell_model.py, docs/highn_coupling.md) against the
    full FE at N 1.4e25-4.8e26: median of the run medians 0.8 / 1.2 % (Stage II) and 3.7 /
    2.8 % (Stage III); the plain series was 5.7 / 13.5 % and 38 / 13.9 %."""
    if not path.exists():
        pytest.skip(f"{path} is not present")
    n, st = _bench(path, True)
    assert n == n_runs
    assert st["II"]["median"] < 0.02 and st["III"]["median"] < 0.05, st
    _, plain = _bench(path, False)       # the test catches the series' error
    assert plain["II"]["median"] > 0.04 or plain["III"]["median"] > 0.10, plain


@pytest.mark.parametrize("path", LOW_N_RUNS, ids=lambda p: p.name)
def test_wall_coupling_leaves_the_composition_below_1e25(path):
    """Below 1e25 m^-3 the capsule's stiffening is small (K_II 1.0-1.6): the run medians'
    median moves by less than 0.2 % in Stage II, and Stage III gets no worse by more."""
    if not path.exists():
        pytest.skip(f"{path} is not present")
    _, new = _bench(path, True)
    _, old = _bench(path, False)
    assert abs(new["II"]["median"] - old["II"]["median"]) < 2e-3, (new, old)
    assert new["III"]["median"] < old["III"]["median"] + 2e-3, (new, old)


def _stage2_errors(min_n=0.0):
    """Per stored full FE run with N >= ``min_n``: the composed model's signed relative Stage II
    error where the force exceeds 5 pN, and ln(d / d_III) there (d_III: the run's onset)."""
    from afmcell.fitting.cell_model import run_params
    from afmcell.fitting.synth_fe import load_runs
    paths = [*LOW_N_RUNS, N26_RUNS, N25_27_RUNS]
    if not all(p.exists() for p in paths):
        pytest.skip("stored FE runs not present")
    out = []
    for path in paths:
        for cell_, run in load_runs(path).values():
            if isinstance(run, str):
                continue
            sp = run["spec"]
            prm = run_params(cell_, sp)
            if prm["N"] < min_n:
                continue
            d, f = np.asarray(run["depth"]), np.asarray(run["force"])
            on = np.nonzero(np.asarray(run["film_force"]) > 0)[0]
            d_on = d[on[0]] if on.size else np.inf
            sel = (d < d_on - 3e-9) & (f > 5e-12)
            if sel.sum() < 3:
                continue
            m = CellModel(c0=float(sp["c0"]), R_t=float(sp["R_t"]),
                          half_angle=float(sp["half_angle"]))
            x = np.log(d[sel] / (d_on if np.isfinite(d_on) else d[sel].max()))
            out.append((m(prm, d)[sel] / f[sel] - 1, x))
    return out


def test_capsule_tilt_error_is_the_measured_shape_error():
    """cell_model.CAPSULE_TILT_ERROR: the rms over the 41 stored runs at N >= 1e24 (Stage II
    above the noise) of the slope of each run's signed Stage II error against ln(d/d_III):
    1.97 % per e-fold with the session-9 table (1.78 % before); the tilt acts as
    (d/d_max)^tilt on the capsule's force."""
    from afmcell.fitting.cell_model import CAPSULE_TILT_ERROR
    runs = _stage2_errors(min_n=1e24)
    slopes = [np.polyfit(x, e, 1)[0] for e, x in runs if len(x) >= 5]
    assert len(slopes) == 41
    rms = math.sqrt(np.mean(np.square(slopes)))
    assert abs(rms / CAPSULE_TILT_ERROR - 1) < 0.25, rms
    m = CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)
    prm = {"t_c": 300e-9, "N": 3e24, "p": 8e4, "E_e": 1.15e8, "R": 350e-9}
    d1, F1, dmax = m.capsule_curve(prm)
    _, F2, _ = m.capsule_curve({**prm, "capsule_tilt": 0.05})
    assert np.allclose(F2 / F1, (d1 / dmax) ** 0.05, rtol=1e-9)


def test_capsule_scale_error_is_the_measured_systematic_error():
    """cell_model.CAPSULE_SCALE_ERROR, the prior the fit marginalises the capsule table's
    force scale with, is the rms over the stored full FE runs of each run's signed median
    Stage II error (forces above 5 pN): 1.08 % on the 81 runs with the session-9 table (1.40 %
    with session 8's, which the tail's compaction moved by a quarter). A table
    or composition that moved it by a quarter fails here; and the scale acts on the force."""
    from afmcell.fitting.cell_model import CAPSULE_SCALE_ERROR
    med = [float(np.median(e)) for e, _ in _stage2_errors()]
    rms = math.sqrt(np.mean(np.square(med)))
    assert len(med) == 81
    assert abs(rms / CAPSULE_SCALE_ERROR - 1) < 0.25, rms
    m = CellModel(c0=MEDIA["cacl2"].c0, R_t=20e-9, half_angle=HALF)
    prm = {"t_c": 300e-9, "N": 3e24, "p": 8e4, "E_e": 1.15e8, "R": 350e-9}
    _, F1, _ = m.capsule_curve(prm)
    _, F2, _ = m.capsule_curve({**prm, "capsule_scale": 1.05})
    assert np.allclose(F2, 1.05 * F1, rtol=1e-12)
