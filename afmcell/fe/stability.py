"""The numerical-stability matrix of the FE model (issue 4): stiff and extreme cases.

Each case either converges or stops with a clear status naming the reason and the depth
reached; never NaN, never a hang (a wall-time limit per case). Recorded per case: converged,
status, depth reached, increments, Newton iterations, minimum J, wall time, final force.
Ranges covered (one factor at a time around small base scenes): E_e 1 MPa - 10 GPa (E_e/G up
to ~1e8), p 0 - 1 MPa, c0 1e-6 mM - 1 M, t_c 0 / 10 nm - 1 um, R_t 2 nm - 1 um, half-angle
5 - 70 deg, depth to 95 % of the capsule thickness and into the envelope.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import AfmcellError
from ..units import AVOGADRO
from .scenes import SceneSpec, simulate

MM = AVOGADRO  # 1 mM = 1 mol/m^3 -> AVOGADRO m^-3

# small base scenes (coarse meshes: the matrix is about robustness, not accuracy)
# (SuperLU, the always-available solver, so that the matrix does not depend on what is installed)
_FLAT = dict(geometry="flat", t_e=0.0, t_c=100e-9, mesh="coarse", steps=4, solver="scipy")
_SPHERE = dict(geometry="sphere", t_c=100e-9, mesh="coarse", steps=4, solver="scipy")
_SHELL = dict(geometry="sphere", t_c=0.0, mesh="coarse", steps=4, support="equator",
              solver="scipy")
# the Table 1 cell at the 8 nm mesh that reaches Stage III (docs/fe_stage3.md)
_CELL8 = dict(geometry="sphere", t_c=100e-9, mesh=8e-9, steps=4, solver="scipy",
              curvature_tangent=0.0)


@dataclass(frozen=True)
class Case:
    name: str
    factor: str
    spec: dict
    depth: float                     # m
    fast: bool = False               # part of the default (fast) test subset


CASES = [
    # bath concentration (flat capsule on a rigid base)
    Case("c0 = 1e-6 mM", "c0", dict(_FLAT, c0=1e-9 * MM), 50e-9),
    Case("c0 = 1 mM", "c0", dict(_FLAT, c0=1.0 * MM), 50e-9),
    Case("c0 = 1 M", "c0", dict(_FLAT, c0=1000.0 * MM), 50e-9, fast=True),
    # capsule thickness
    Case("t_c = 10 nm", "t_c", dict(_FLAT, t_c=10e-9), 5e-9, fast=True),
    Case("t_c = 1 um", "t_c", dict(_FLAT, t_c=1e-6), 300e-9),
    Case("t_c = 0 (envelope only)", "t_c", dict(_SHELL), 10e-9),
    # tip
    Case("R_t = 2 nm", "R_t", dict(_FLAT, R_t=2e-9), 30e-9),
    Case("R_t = 1 um", "R_t", dict(_FLAT, R_t=1e-6), 30e-9),
    Case("half-angle 5 deg", "half_angle", dict(_FLAT, half_angle=math.radians(5)), 50e-9),
    Case("half-angle 70 deg", "half_angle", dict(_FLAT, half_angle=math.radians(70)), 50e-9),
    # depth: dry barrier and into the envelope
    Case("depth 95 % of t_c (rigid base)", "depth", dict(_FLAT), 95e-9),
    Case("into the envelope (flat, t_e 26 nm)", "depth",
         dict(_FLAT, t_e=26e-9), 110e-9),
    Case("into the envelope (sphere, 8 nm mesh, t_c + 30 nm)", "depth", dict(_CELL8), 130e-9),
    Case("E_e = 10 GPa into the envelope (8 nm mesh)", "E_e", dict(_CELL8, E_e=10e9), 110e-9),
    Case("p = 1 MPa into the envelope (8 nm mesh)", "p", dict(_CELL8, p=1e6), 130e-9),
    # envelope stiffness and turgor (sphere)
    Case("E_e = 1 MPa (p 80 kPa > inflation limit)", "E_e", dict(_SPHERE, E_e=1e6), 50e-9),
    Case("E_e = 1 MPa, p = 20 kPa", "E_e", dict(_SPHERE, E_e=1e6, p=20e3), 50e-9),
    Case("E_e = 10 GPa (E_e/G ~ 1e8)", "E_e", dict(_SPHERE, E_e=10e9), 110e-9),
    Case("p = 0", "p", dict(_SHELL, p=0.0), 10e-9),
    Case("p = 1 MPa", "p", dict(_SHELL, p=1e6), 10e-9),
    Case("p = 1 MPa, capsule", "p", dict(_SPHERE, p=1e6), 50e-9),
]


def run_case(case: Case, *, wall_limit: float = 120.0, cpu_limit: float | None = None) -> dict:
    """Run one case; always returns a record (errors become a status, never raise)."""
    t0 = time.perf_counter()
    rec = {"case": case.name, "factor": case.factor, "depth_target_nm": case.depth * 1e9}
    try:
        spec = SceneSpec(**case.spec, depth=case.depth, wall_limit=wall_limit,
                         cpu_limit=cpu_limit)
        res = simulate(spec, keep_u=False)
        f = np.asarray(res.force, dtype=float)
        status = res.status
        if f.size and not np.all(np.isfinite(f)):
            status = "non-finite force (NaN)"
        rec.update(converged=status == "ok", status=status,
                   depth_reached_nm=res.depth_reached * 1e9, increments=res.increments,
                   newton_iterations=res.newton_iterations, min_J=res.min_J,
                   force_nN=float(f[-1] * 1e9) if f.size else math.nan,
                   elements=res.mesh["elements"])
    except AfmcellError as err:
        rec.update(converged=False, status=f"{type(err).__name__}: {err}",
                   depth_reached_nm=float(err.context.get("depth_reached", 0.0)) * 1e9,
                   increments=0, newton_iterations=0, min_J=math.nan, force_nN=math.nan,
                   elements=0)
    rec["wall_time"] = time.perf_counter() - t0
    return rec


def run_matrix(cases=None, *, wall_limit: float = 120.0, cpu_limit: float | None = None,
               progress=None) -> list[dict]:
    out = []
    for c in (CASES if cases is None else cases):
        rec = run_case(c, wall_limit=wall_limit, cpu_limit=cpu_limit)
        out.append(rec)
        if progress:
            progress(rec)
    return out


COLUMNS = ("case", "converged", "status", "depth_target_nm", "depth_reached_nm", "increments",
           "newton_iterations", "min_J", "force_nN", "elements", "wall_time")


def table_markdown(records) -> str:
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    rows = []
    for r in records:
        cells = []
        for c in COLUMNS:
            v = r.get(c, "")
            cells.append(f"{v:.4g}" if isinstance(v, float) else str(v).replace("|", "/"))
        rows.append("| " + " | ".join(cells) + " |")
    return head + "\n".join(rows) + "\n"


def write_markdown(records, path, *, wall_limit: float) -> None:
    import platform
    ok = sum(r["converged"] for r in records)
    text = ("# FE stability matrix\n\n"
            "Generated by `python -m afmcell.fe.stability` (afmcell/fe/stability.py); each case\n"
            "either converges or stops with a status naming the reason and the depth reached.\n"
            f"Wall-time limit per case: {wall_limit:g} s. Machine: {platform.machine()}, "
            f"Python {platform.python_version()}. {ok} of {len(records)} cases reached their "
            "target depth.\n\n" + table_markdown(records))
    with open(path, "w") as fh:
        fh.write(text)


if __name__ == "__main__":  # pragma: no cover
    import sys
    limit = float(sys.argv[2]) if len(sys.argv) > 2 else 120.0
    recs = run_matrix(wall_limit=limit, progress=lambda r: print(r, file=sys.stderr, flush=True))
    write_markdown(recs, sys.argv[1] if len(sys.argv) > 1 else "docs/fe_stability.md",
                   wall_limit=limit)
