"""Error against run time of the FE model (``afmcell bench fe``; issue 4).

For the paper's two cells (theory.md §5: Milli-Q, t_c = 320 nm, v_w c0 = 1e-6; 100 mM CaCl2,
t_c = 152 nm, v_w c0 = 2e-3; both on the Table 1 envelope under 80 kPa, 20 nm / 15 deg tip),
the force at several depths up to ``t_c + 50 nm`` is computed on a ladder of meshes (element
size at the tip) and output-step counts. The reference is the Richardson extrapolation of the
three finest meshes (observed order; falls back to the finest mesh if the order is not
usable). Each row reports elements, dofs, increments, Newton iterations, wall time (JIT
excluded: the kernels are compiled before timing), the error (max relative deviation from the
reference over the depths), the time split (assembly, factorisation, contact, Python
overhead) and the ratio of one Newton iteration to one bare factorisation of the same matrix.
JIT time is measured separately in fresh processes, with an empty and with a warm cache.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from .. import params as _params
from .scenes import SceneSpec, build_mesh, simulate
from .threads import fe_threads

CASES = {
    "milliq": dict(t_c=320e-9, c0=_params.MEDIA["milliq"].c0),
    "cacl2": dict(t_c=152e-9, c0=_params.MEDIA["cacl2"].c0),
}
DEFAULT_SIZES = (12e-9, 10e-9, 8e-9)  # capsule meshes finer than 8 nm stall in Stage II (docs/fe_stage3.md)
DEPTH_FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)  # of t_c + 50 nm


def case_spec(case: str, *, mesh, steps: int = 40, extra_depth: float = 50e-9,
              **kw) -> SceneSpec:
    c = CASES[case]
    return SceneSpec(t_c=c["t_c"], c0=c["c0"], depth=c["t_c"] + extra_depth, steps=steps,
                     mesh=mesh, **kw)


def richardson(sizes, values):
    """Extrapolate ``values`` (rows: meshes, coarse to fine; columns: depths) to h -> 0.

    Uses the three finest meshes: observed order ``q`` from
    ``(F1 - F2)/(F2 - F3) = (h1^q - h2^q)/(h2^q - h3^q)`` (solved by bisection), then
    ``F3 + (F3 - F2) h3^q / (h2^q - h3^q)``. Returns (reference, order per column); where the
    order is not in (0.5, 6) the finest value is the reference and the order is NaN.
    """
    h = np.asarray(sizes, dtype=float)
    F = np.asarray(values, dtype=float)
    ref = F[-1].copy()
    orders = np.full(F.shape[1], np.nan)
    if len(h) < 3:
        return ref, orders
    h1, h2, h3 = h[-3:]
    for j in range(F.shape[1]):
        f1, f2, f3 = F[-3:, j]
        if not np.all(np.isfinite([f1, f2, f3])) or f2 == f3:
            continue
        rho = (f1 - f2) / (f2 - f3)

        def g(q):
            return (h1 ** q - h2 ** q) / (h2 ** q - h3 ** q) - rho
        lo, hi = 0.5, 6.0
        if g(lo) * g(hi) > 0:
            continue
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if g(lo) * g(mid) > 0 else (lo, mid)
        q = 0.5 * (lo + hi)
        orders[j] = q
        ref[j] = f3 + (f3 - f2) * h3 ** q / (h2 ** q - h3 ** q)
    return ref, orders


def _tangent(spec: SceneSpec):
    """The scene's constrained (turgor-free) tangent at u = 0 and its residual."""
    from .indent import Problem
    from .scenes import build_materials, build_tip
    m = build_mesh(spec)
    pb = Problem(m, build_materials(spec), build_tip(spec))
    ev = pb.evaluate(np.zeros(pb.asm.ndof), 2)
    pb.cons.apply(ev.R, ev.data)
    return pb.asm.matrix(ev.data), ev.R


def _bare_factorisation_time(spec: SceneSpec, reps: int = 3) -> float:
    """Time [s] of one (numeric: the analysis is reused) factorisation of :func:`_tangent`."""
    from .linsolve import get_solver
    A, _ = _tangent(spec)
    fac = get_solver(spec.solver)
    fac(A)
    t0 = time.perf_counter()
    for _ in range(reps):
        fac(A)
    return (time.perf_counter() - t0) / reps


def _superlu_each_call(A):
    """SuperLU with its MMD ordering computed on every call (afmcell before the reuse)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    return spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A",
                     options={"SymmetricMode": True}).solve


def solver_table(*, cases=("cacl2", "milliq"), meshes=("coarse", "default", "fine"),
                 solvers=None, reps: int = 5, progress=None) -> list[dict]:
    """Factorise + solve the real FE tangent of each case and mesh preset with each solver.

    Rows: dofs, nnz, ``first`` (ordering / symbolic analysis + factorisation + solve, the cost
    of a run's first iteration), ``factor`` and ``solve`` (best of ``reps`` calls on the same
    pattern: the per-iteration cost), and ``speedup`` (scipy's factor + solve over this
    one's). ``scipy-each`` is SuperLU with the ordering redone on every call (the solver
    before the reuse). Best-of-``reps`` wall times: robust to a loaded machine.
    """
    from .linsolve import available, get_solver
    solvers = solvers or ["scipy-each", *[s for s in ("scipy", "pardiso")
                                          if s in available()]]
    rows = []
    for case in cases:
        for mesh in meshes:
            spec = case_spec(case, mesh=mesh)
            A, _ = _tangent(spec)
            # a right-hand side with every dof loaded (the residual at u = 0 may vanish)
            b = np.random.default_rng(0).standard_normal(A.shape[0]) * np.abs(A.diagonal())
            x_ref = None
            per = {}
            for name in solvers:
                fac = _superlu_each_call if name == "scipy-each" else get_solver(name)
                t0 = time.perf_counter()
                x = fac(A)(b)
                first = time.perf_counter() - t0
                tf, ts = [], []
                for _ in range(reps):
                    t0 = time.perf_counter()
                    sol = fac(A)
                    t1 = time.perf_counter()
                    x = sol(b)
                    tf.append(t1 - t0)
                    ts.append(time.perf_counter() - t1)
                x_ref = x if x_ref is None else x_ref
                per[name] = min(tf) + min(ts)
                rows.append({"case": case, "mesh": mesh, "dofs": int(A.shape[0]),
                             "nnz": int(A.nnz), "solver": name, "first": first,
                             "factor": min(tf), "solve": min(ts),
                             "diff": float(np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref)),
                             "fill": getattr(fac, "last_fill", None)})
                if progress:
                    progress(rows[-1])
            base = per.get("scipy", per.get("scipy-each"))
            for r in rows[-len(solvers):]:
                r["speedup"] = base / per[r["solver"]]
    return rows


SOLVER_COLUMNS = ("case", "mesh", "dofs", "nnz", "solver", "first", "factor", "solve",
                  "speedup", "diff")


def solver_table_markdown(rows) -> str:
    head = "| " + " | ".join(SOLVER_COLUMNS) + " |\n|" + "---|" * len(SOLVER_COLUMNS) + "\n"
    return head + "\n".join("| " + " | ".join(
        f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in SOLVER_COLUMNS) + " |"
        for r in rows) + "\n"


def _at_depths(res, depths):
    d, f = np.asarray(res.depth), np.asarray(res.force)
    out = np.full(len(depths), np.nan)
    for i, x in enumerate(depths):
        k = np.flatnonzero(np.isclose(d, x, rtol=1e-9, atol=1e-15))
        if k.size:
            out[i] = f[k[0]]
    return out


def jit_times(timeout: float = 600.0) -> dict:
    """Wall time of a tiny run in a fresh process: cold cache, then warm cache [s].

    The JIT share is the first run minus a second identical run in the same process.
    """
    code = ("import time;from afmcell.fe.scenes import SceneSpec,simulate;"
            "s=SceneSpec(geometry='flat',t_e=0.0,t_c=100e-9,depth=4e-9,steps=1,mesh=8e-9);"
            "w,c=time.perf_counter(),time.process_time();simulate(s);"
            "a,ac=time.perf_counter()-w,time.process_time()-c;"
            "w,c=time.perf_counter(),time.process_time();simulate(s);"
            "b,bc=time.perf_counter()-w,time.process_time()-c;print(a-b,ac-bc)")
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        for label in ("cold", "cached"):
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               env=env, timeout=timeout)
            ok = r.returncode == 0
            vals = r.stdout.strip().splitlines()[-1].split() if ok else ["nan", "nan"]
            out[label] = float(vals[0])              # wall time [s]
            out[label + "_cpu"] = float(vals[1])     # CPU time [s]
    return out


def run_bench_fe(*, cases=("milliq", "cacl2"), sizes=DEFAULT_SIZES, steps=(20, 40),
                 fractions=DEPTH_FRACTIONS, wall_limit: float = 900.0, progress=None,
                 measure_jit: bool = True, max_steps=(None,),
                 cpu_limit: float | None = None, solvers=("auto",)) -> dict:
    """Run the ladder; return ``{'rows': [...], 'reference': {...}, 'jit': {...}}``.

    Rows for each case: one per (linear solver, mesh size, output steps, largest solver
    increment ``max_steps``; None = the driver's default of 4 surface elements), errors
    against the Richardson reference built from the runs with the first solver, the largest
    step count and the first ``max_steps`` entry.
    """
    from .linsolve import resolve
    solvers = tuple(dict.fromkeys(resolve(s) for s in solvers))
    # compile once outside the timings
    simulate(SceneSpec(geometry="flat", t_e=0.0, t_c=100e-9, depth=4e-9, steps=1, mesh=8e-9))
    rows, refs = [], {}
    for case in cases:
        base = case_spec(case, mesh=sizes[0])
        depths = base.depth * np.asarray(fractions)
        per = {}
        for solver, n_steps, h, ms in ((z, a, b, c) for z in solvers for c in max_steps
                                       for a in steps for b in sizes):
            # output depths must contain the benchmark depths (multiples of 1/10)
            spec = case_spec(case, mesh=h, steps=int(np.lcm(int(n_steps), 10)),
                             wall_limit=wall_limit, max_step=ms, cpu_limit=cpu_limit,
                             solver=solver)
            res = simulate(spec, keep_u=False)
            f = _at_depths(res, depths)
            t_fac = _bare_factorisation_time(spec)
            tim = res.timings
            iters = max(res.newton_iterations, 1)
            row = {"case": case, "solver": solver, "h_near_nm": h * 1e9, "steps": spec.steps,
                   "max_step_nm": ms * 1e9 if ms else "auto",
                   "elements": res.mesh["elements"], "dofs": res.mesh["dofs"],
                   "increments": res.increments, "newton_iterations": res.newton_iterations,
                   "wall_time": res.wall_time, "cpu_time": tim.get("cpu", math.nan),
                   "status": res.status,
                   "depth_reached_nm": res.depth_reached * 1e9,
                   "assembly": tim.get("assembly", math.nan),
                   "factorisation": tim.get("factorisation", math.nan),
                   "contact": tim.get("contact", math.nan),
                   "overhead": tim.get("overhead", math.nan),
                   "newton_per_factorisation": (res.wall_time / iters) / t_fac,
                   "forces_nN": [float(x) * 1e9 for x in f],
                   "label": f"{h * 1e9:g} nm/{spec.steps}" + (f"/{ms * 1e9:g}" if ms else "")
                   + (f" {solver}" if len(solvers) > 1 else "")}
            per[(solver, h, spec.steps, ms)] = f
            rows.append(row)
            if progress:
                progress(row)
        n_ref = max(int(np.lcm(int(s), 10)) for s in steps)
        F = np.array([per[(solvers[0], h, n_ref, max_steps[0])] for h in sizes])
        ref, orders = richardson(sizes, F)
        # where the finer runs stopped early: the finest run that got there is the reference
        for j in range(F.shape[1]):
            if not np.isfinite(ref[j]):
                ok = np.flatnonzero(np.isfinite(F[:, j]))
                ref[j] = F[ok[-1], j] if ok.size else np.nan
        refs[case] = {"depths_nm": list(depths * 1e9), "force_nN": list(ref * 1e9),
                      "order": [float(o) for o in orders]}
        for row in rows:
            if row["case"] != case:
                continue
            f = np.array(row["forces_nN"]) * 1e-9
            both = np.isfinite(f) & np.isfinite(ref) & (ref != 0)
            err = np.abs(f[both] / ref[both] - 1)
            # error over the depths this run and the reference both reached; the depth
            # reached says how much of the curve that is
            row["error"] = float(err.max()) if err.size else float("nan")
            row["depths_compared"] = int(both.sum())
    jit = jit_times() if measure_jit else {}
    return {"rows": rows, "reference": refs, "jit": jit, "threads": fe_threads()}


COLUMNS = ("case", "solver", "h_near_nm", "steps", "max_step_nm", "elements", "dofs", "increments", "newton_iterations",
           "wall_time", "cpu_time", "error", "depths_compared", "depth_reached_nm",
           "assembly", "factorisation", "contact", "overhead",
           "newton_per_factorisation", "status")


def table_markdown(result: dict) -> str:
    """The benchmark table as Markdown."""
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    lines = []
    for r in result["rows"]:
        cells = []
        for c in COLUMNS:
            v = r.get(c, "")
            cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    jit = result.get("jit", {})
    tail = ""
    if jit:
        tail = ("\n\nJIT time (tiny run, fresh process, first minus second run): cold cache "
                f"{jit.get('cold', math.nan):.3g} s wall / {jit.get('cold_cpu', math.nan):.3g} s "
                f"CPU, warm cache {jit.get('cached', math.nan):.3g} s wall / "
                f"{jit.get('cached_cpu', math.nan):.3g} s CPU.\n")
    return head + "\n".join(lines) + tail
