"""Error of the cell surrogate against full FE runs, against its evaluation time (issue 6).

:func:`bench_cell_model` evaluates :class:`~afmcell.fitting.cell_model.CellModel` (the FE
capsule table in series with the FE envelope table) at the true parameters of stored full
capsule-on-envelope FE runs (``afmcell generate --forward fe --box``: ``fe_runs.npz``), for a
ladder of settings (interpolation ``linear`` / ``cubic``, composition grid ``n``), and reports
per setting and stage the median and worst over runs of each run's median / worst relative
force error (:func:`~afmcell.fitting.cell_model.composition_errors`) beside the time per
300-point curve. :func:`check_cell_model` runs the same measures on fresh full FE runs at
random held-out cells (``afmcell surrogate check-cell``).
"""

from __future__ import annotations

import math
import time
from typing import Mapping

import numpy as np

from ._validity import K_II_VALID, S_VALID
from .cell_model import (CellModel, composition_errors, load_capsule_table,
                         load_envelope_table, run_params, turgor_strain)
from .synth_fe import box_named, draw_cells, fe_runs, load_runs

LADDER = (("linear", 100), ("linear", 200), ("cubic", 200), ("cubic", 400), ("cubic", 800))


def _time_per_curve(model, cell, spec, n_points=300, repeats=20) -> float:
    prm = run_params(cell, spec)
    d = np.linspace(1e-9, prm["t_c"] + 30e-9, n_points)
    model(prm, d)
    t0 = time.perf_counter()
    for _ in range(repeats):
        model(prm, d)
    return (time.perf_counter() - t0) / repeats


def bench_cell_model(runs, ladder=LADDER) -> dict:
    """Rows ``{method, n, stage, median, worst, time_per_curve_s, n_runs}`` and per-run detail
    (``runs``: an ``fe_runs.npz`` path or what :func:`~afmcell.fitting.synth_fe.load_runs`
    gives)."""
    stored = runs if isinstance(runs, Mapping) else load_runs(runs)
    runs = [(k, cell, run) for k, (cell, run) in sorted(stored.items())
            if not isinstance(run, str)]
    failed = [k for k, (cell, run) in stored.items() if isinstance(run, str)]
    rows, detail = [], {}
    for method, n in ladder:
        cap, env = load_capsule_table(method), load_envelope_table(method)
        per = {"II": {"median": [], "worst": []}, "III": {"median": [], "worst": []}}
        onset, times, skipped = [], [], []
        for key, cell, run in runs:
            c0 = float(run["spec"]["c0"])
            try:
                model = CellModel(env, cap, c0=c0, R_t=float(run["spec"]["R_t"]),
                                  half_angle=float(run["spec"]["half_angle"]), n=n)
                e = composition_errors(run, cell, c0, model=model)
            except Exception as err:          # outside a table: recorded, not scored
                skipped.append({"run": f"{key[0]}_{key[1]:03d}", "reason": str(err)})
                continue
            for s in ("II", "III"):
                if e[s]:
                    per[s]["median"].append(e[s]["median"])
                    per[s]["worst"].append(e[s]["worst"])
            if e.get("onset_model") is not None and e.get("onset_fe") is not None:
                onset.append(e["onset_model"] - e["onset_fe"])
            times.append(_time_per_curve(model, cell, run["spec"]))
            if (method, n) == ("cubic", 400):
                detail[f"{key[0]}_{key[1]:03d}"] = {**e, "cell": cell}
        for s, v in per.items():
            if not v["median"]:
                continue
            rows.append({"method": method, "n": n, "stage": s,
                         "median": float(np.median(v["median"])),
                         "worst": float(np.max(v["worst"])),
                         "median_of_worst": float(np.median(v["worst"])),
                         "time_per_curve_s": float(np.median(times)), "n_runs": len(v["median"]),
                         "onset_shift_median_m": float(np.median(onset)) if onset else None,
                         "onset_shift_worst_m": float(np.max(np.abs(onset))) if onset else None})
    return {"rows": rows, "detail": detail, "failed_runs": failed,
            "skipped": skipped, "n_runs": len(runs)}


#: the stored run sets (tests/data) by box and seed: the cell model's measured constants were
#: fitted on the recovery box's (cell_model.STAGE3_*, THIN_*) and checked or chosen on the
#: others (docs/inversion.md), so a check at these seeds is not held out
STORED_SETS = {("recovery", 1): "tests/data/fe_box_runs.npz",
               ("high-n", 2): "tests/data/fe_box_runs_highN.npz",
               ("dense-n26", 3): "tests/data/fe_box_runs_n26.npz",
               ("dense", 4): "tests/data/fe_box_runs_n25_27.npz",
               ("soft", 11): "tests/data/fe_box_runs_soft.npz"}
SHIPPED = ("cubic", 400)


def _beyond_validated(cell, run) -> str | None:
    """Why the true cell of an FE run lies beyond the range the fit reports in (its wall
    stiffening ``K_II`` above ``K_II_VALID`` or its turgor strain above ``S_VALID``:
    fitting/_validity.py), else None."""
    spec = run.get("spec", {})
    m = CellModel(c0=float(spec["c0"]), R_t=float(spec["R_t"]),
                  half_angle=float(spec["half_angle"]))
    prm = run_params(cell, spec)
    k2, s = m.wall(prm)["K_II"], turgor_strain({**m.base, **prm})
    if k2 > K_II_VALID:
        return f"K_II = {k2:.3g} > {K_II_VALID:g}"
    if s > S_VALID:
        return f"turgor strain {s:.3g} > {S_VALID:g}"
    return None


def check_cell_model(n: int, seed: int, *, box: str = "recovery",
                     conditions=("milliq", "cacl2"), workers: int = 1, runs_file=None,
                     from_runs=None, mesh: str = "coarse", solver: str = "scipy",
                     tolerance: float = 0.02, progress=None) -> dict:
    """The fit's cell model (:class:`~afmcell.fitting.cell_model.CellModel`, the shipped
    tables, cubic, ``n`` = 400) against fresh full FE runs of ``n`` cells per bath drawn at
    random from the box ``box`` (a name of :data:`~afmcell.fitting.synth_fe.BOXES`) with
    ``seed``, as ``afmcell generate --forward fe --box-name BOX -n N --seed SEED`` draws them:
    :func:`bench_cell_model`'s rows (per stage the median over runs of each run's median and
    worst relative force error, the worst of all) over the runs whose true cell is inside the
    range the fit reports in (``beyond_validated``: the others, not scored) and ``passes``:
    every stage's worst within ``tolerance``. ``runs_file`` keeps the FE runs (``afmcell
    bench surrogate`` reads them); ``from_runs`` reads them from such a file instead of running
    the FE; ``progress(done, total)`` after each FE run."""
    cells = draw_cells(conditions, int(n), int(seed), box_named(box))
    runs = fe_runs(cells, mesh=mesh, solver=solver, workers=workers, box=True,
                   runs_file=runs_file, from_runs=from_runs, progress=progress)
    scored, beyond = {}, []       # (a failed FE run is scored as failed by the bench)
    for (c, i, cell), run in zip(cells, runs):
        why = None if isinstance(run, str) else _beyond_validated(cell, run)
        if why:
            beyond.append({"run": f"{c}_{i:03d}", "reason": why})
        else:
            scored[(c, i)] = (cell, run)
    res = bench_cell_model(scored, ladder=(SHIPPED,))
    res["beyond_validated"] = beyond
    worst = {r["stage"]: r["worst"] for r in res["rows"]}
    calib = STORED_SETS.get((box, int(seed)))
    return {**res, "box": box, "seed": int(seed), "n_per_bath": int(n), "mesh": mesh,
            "tolerance": float(tolerance), "worst_by_stage": worst,
            "passes": bool(worst) and all(w <= tolerance for w in worst.values()),
            "held_out": calib is None,
            "note": (f"not held out: the cells of a stored run set ({calib}), on which the cell "
                     "model's measured constants were fitted or chosen" if calib else
                     "held out: fresh cells, not a stored run set's")}


def format_rows(rows) -> str:
    out = ["| interpolation | n | stage | median of run medians | median of run worsts | worst "
           "| time per 300-point curve [ms] | runs |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['method']} | {r['n']} | {r['stage']} | {100 * r['median']:.2f} % | "
                   f"{100 * r['median_of_worst']:.2f} % | {100 * r['worst']:.2f} % | "
                   f"{1e3 * r['time_per_curve_s']:.3g} | {r['n_runs']} |")
    return "\n".join(out)


def plot_rows(rows):
    """Rows for :func:`afmcell.report.fe_plots.plot_error_vs_time` (the report layer draws)."""
    return [{"case": f"Stage {r['stage']} (median of run worsts)", "error": r["median_of_worst"],
             "time": r["time_per_curve_s"], "label": f"{r['method']} n={r['n']}"}
            for r in rows if math.isfinite(r["median_of_worst"])]
