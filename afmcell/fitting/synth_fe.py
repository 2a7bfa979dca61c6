"""Sample curves whose Stages II/III come from the FE model (``afmcell generate --forward fe``).

Each curve gets its own cell: ``t_c`` (the condition's value, 5 % scatter), turgor ``p``
(80 kPa, 10 %), envelope modulus ``E_e`` (115 MPa, 10 %) and radius ``R`` (352 +- 31 nm, the
paper's population), Table 1 for everything else, the condition's bath. The FE run
(:func:`afmcell.fe.scenes.simulate`, sphere scene, the ``coarse`` preset unless told) goes
to ``t_c + 25 nm``: past the 3.5-4.5 nN at which the sample curves end. Its force-depth path
(every converged increment) is the contact model of :mod:`afmcell.fitting.synth`; Stage I is
Eq. (20) on top, as the paper does. The II -> III boundary is the depth where the tip starts
to bear on the envelope through the capsule film (docs/fe_stage3.md).

The FE runs are independent: :func:`generate_fe` runs them on a local process pool first, then
writes the curves in order with the same seeded draws, so the files do not depend on the pool.
"""

from __future__ import annotations

import contextlib
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConvergenceError, ParameterError
from ..fe.threads import single_threaded
from ..params import MEDIA, PARAMS
from . import synth

FE_NOTE = ("Stages II/III: the FE model (afmcell simulate, sphere scene; capsule gel of "
           "theory.md §2 on the elastic envelope under turgor; the tip meets the envelope "
           "through a capsule film, docs/fe_stage3.md), no stand-in")
EXTRA_DEPTH = 25e-9


def draw_cell(cond: dict, rng) -> dict:
    """The per-curve cell parameters, drawn in a fixed order from ``rng``."""
    return {"t_c": cond["t_c"] * float(rng.normal(1.0, 0.05)),
            "p": PARAMS["p"].default * float(rng.normal(1.0, 0.10)),
            "E_e": PARAMS["E_e"].default * float(rng.normal(1.0, 0.10)),
            "R": float(rng.normal(352e-9, 31e-9))}


#: the recovery box of ``--box`` (issue 6): inside the fit's box and the tables' ranges,
#: with the turgor strain p R/(E_e t_e) kept below BOX_STRAIN_MAX (the envelope table ends
#: at 0.3, the neo-Hookean sphere has no inflated equilibrium beyond about 0.48)
BOX = {"t_c": (80e-9, 400e-9, "lin"), "N": (3e22, 1e24, "log"), "p": (3e4, 3e5, "log"),
       "E_e": (5e7, 3e8, "log"), "R": (280e-9, 450e-9, "lin")}
BOX_STRAIN_MAX = 0.25
BOX_EXTRA_DEPTH = 45e-9
#: :data:`BOX` with ``N`` in 1e24-1e25 m^-3, where the capsule's Stage II force stands above
#: 5-20 pN of noise (tests/data/fe_box_runs_highN.npz: the recovery of ``N``)
BOX_HIGH_N = {**BOX, "N": (1e24, 1e25, "log")}
#: :data:`BOX` with ``N`` in 1e25-1e27 and 3e25-3e26 m^-3: dense capsules, up to and beyond
#: the composed cell model's validated wall stiffening (tests/data/fe_box_runs_n25_27.npz,
#: ``-n 5 --seed 4``; fe_box_runs_n26.npz, ``-n 3 --seed 3``; docs/highn_coupling.md)
BOX_DENSE = {**BOX, "N": (1e25, 1e27, "log")}
BOX_DENSE_N26 = {**BOX, "N": (3e25, 3e26, "log")}
#: :data:`BOX` with soft envelopes, ``E_e`` 5-50 MPa, and ``N`` 1e23-1e26: where the turgor
#: strain exceeds the recovery box's 0.10 (tests/data/fe_box_runs_soft.npz, ``-n 10 --seed
#: 11``; the composition's validated strain, fitting/_validity.S_VALID)
BOX_SOFT = {**BOX, "E_e": (5e6, 5e7, "log"), "N": (1e23, 1e26, "log")}
#: the named boxes of ``afmcell generate --forward fe --box NAME``
BOXES = {"recovery": BOX, "high-n": BOX_HIGH_N, "dense": BOX_DENSE, "dense-n26": BOX_DENSE_N26,
         "soft": BOX_SOFT}


def box_named(box) -> dict:
    """A box by name (:data:`BOXES`), ``True`` for :data:`BOX`, or a box dict itself."""
    if box is True:
        return BOX
    if isinstance(box, str):
        if box not in BOXES:
            raise ParameterError(f"unknown recovery box {box!r}; known: {', '.join(BOXES)}")
        return BOXES[box]
    return dict(box)


def draw_box_cell(rng, box=None) -> dict:
    """A cell drawn uniformly (log-uniformly for ``N``, ``p``, ``E_e``) in ``box`` (default
    :data:`BOX`), redrawn while its turgor strain exceeds :data:`BOX_STRAIN_MAX`."""
    t_e = PARAMS["t_e"].default
    box = BOX if box is None else box_named(box)
    while True:
        cell = {k: (10 ** float(rng.uniform(math.log10(lo), math.log10(hi))) if sc == "log"
                    else float(rng.uniform(lo, hi))) for k, (lo, hi, sc) in box.items()}
        if cell["p"] * cell["R"] / (cell["E_e"] * t_e) <= BOX_STRAIN_MAX:
            return cell


def _spec(cond: dict, cell: dict, R_t: float, half_angle: float, mesh, solver: str):
    from ..fe.scenes import SceneSpec
    depth = cell["t_c"] + (BOX_EXTRA_DEPTH if "N" in cell else EXTRA_DEPTH)
    extra = {"N": cell["N"]} if "N" in cell else {}
    return SceneSpec(geometry="sphere", t_c=cell["t_c"], R=cell["R"], p=cell["p"], **extra,
                     E_e=cell["E_e"], c0=MEDIA[cond["medium"]].c0, R_t=R_t,
                     half_angle=half_angle, depth=depth, steps=int(math.ceil(depth / 5e-9)),
                     mesh=mesh, solver=solver, wall_limit=3600.0)


def run_fe(spec) -> dict:
    """One FE run (module level: it pickles); raises ConvergenceError if it stops short."""
    from ..fe.scenes import simulate
    res = simulate(spec, keep_u=False)
    if not res.converged:
        raise ConvergenceError(f"FE sample curve: {res.status} (depth reached "
                               f"{res.depth_reached * 1e9:.4g} nm)", reason=res.status)
    p = res.path
    return {"depth": np.asarray(p["depth"], dtype=float),
            "force": np.asarray(p["force"], dtype=float),
            "film_force": np.asarray(p["film_force"], dtype=float),
            "spec": spec.as_dict(), "mesh": res.mesh, "increments": res.increments,
            "newton_iterations": res.newton_iterations, "wall_time": res.wall_time,
            "status": res.status}


def run_fe_or_reason(spec):
    """:func:`run_fe`, or the reason (a string) it stopped short: one failed cell of a
    study does not stop the others."""
    from ..errors import AfmcellError
    try:
        return run_fe(spec)
    except AfmcellError as err:
        return f"{err}"


@dataclass
class FECurveContact:
    """A finished FE run as the contact model of :mod:`afmcell.fitting.synth`."""

    run: dict
    cell: dict
    medium: str
    stand_in_note: str = FE_NOTE
    _slope: float = field(default=0.0, init=False)

    def __post_init__(self):
        d, f = self.run["depth"], self.run["force"]
        if d.size < 4 or np.any(np.diff(d) <= 0):
            raise ParameterError("an FE path needs increasing depths")
        m = d >= d[-1] - 10e-9
        self._slope = float(np.polyfit(d[m], f[m], 1)[0])

    @property
    def cell_radius(self) -> float:
        return self.cell["R"]

    @property
    def max_force(self) -> float:
        """The largest force a synthetic curve may reach on this run: 98 % of its last
        force (beyond the run the curve would be extrapolated, not computed)."""
        return 0.98 * float(self.run["force"][-1])

    def force(self, indentation) -> np.ndarray:
        d = np.asarray(indentation, dtype=float)
        D = np.concatenate([[0.0], self.run["depth"]])
        F = np.concatenate([[0.0], self.run["force"]])
        out = np.interp(np.clip(d, 0.0, None), D, F)
        beyond = d > D[-1]
        if np.any(beyond):        # past the run: its last 10 nm continued linearly
            out = np.where(beyond, F[-1] + self._slope * (d - D[-1]), out)
        return np.where(d > 0, out, 0.0)

    def stage3_onset(self) -> float | None:
        on = np.nonzero(self.run["film_force"] > 0)[0]
        return float(self.run["depth"][on[0]]) if on.size else None

    def describe(self) -> dict:
        spec = self.run["spec"]
        keys = ("t_c", "t_e", "R", "E_e", "nu", "p", "N", "chi", "z0", "C0", "c0", "R_t",
                "half_angle", "film_thickness", "mesh", "solver", "curvature_tangent")
        d = {k: spec[k] for k in keys if k in spec}
        d.update(model="fe", medium=self.medium, generator="afmcell.fitting.synth_fe",
                 equation="axisymmetric FE (afmcell.fe), docs/fe_model.md, docs/fe_stage3.md",
                 stage3_onset=self.stage3_onset(), stage3_slope_end=self._slope,
                 fe_increments=self.run["increments"],
                 fe_newton_iterations=self.run["newton_iterations"],
                 fe_mesh={k: v for k, v in self.run["mesh"].items()
                          if isinstance(v, (int, float, str))})
        return d


def _draw(cond, rng, box) -> dict:
    return draw_box_cell(rng, box) if box else draw_cell(cond, rng)


def draw_cells(conditions, n, seed, box=False) -> list:
    """``(condition, index, cell)`` of ``n`` cells per condition, each drawn from its own seeded
    generator (``[seed, condition index, index]``): around the condition's cell, or from
    ``box`` (a box dict) where given. The draws of ``afmcell generate --forward fe``."""
    out = []
    for cname in conditions:
        cond = synth.CONDITIONS[cname]
        for i in range(n):
            rng = np.random.default_rng([seed, cond["index"], i])
            out.append((cname, i, _draw(cond, rng, box)))
    return out


RUN_KEYS = ("depth", "force", "film_force")


def save_runs(path, cells, runs) -> Path:
    """The FE runs of a set of curves as one ``.npz`` (arrays per run, the rest as JSON):
    the curves can then be rewritten from it (:func:`generate_fe` ``from_runs``) without the
    FE; a failed run is kept as its reason."""
    import json
    arrays, meta = {}, []
    for (cname, i, cell), run in zip(cells, runs):
        key = f"{cname}_{i:03d}"
        if isinstance(run, str):
            meta.append({"key": key, "cell": cell, "failed": run})
            continue
        for k in RUN_KEYS:
            arrays[f"{key}__{k}"] = np.asarray(run[k], dtype=float)
        meta.append({"key": key, "cell": cell,
                     **{k: run[k] for k in ("spec", "mesh", "increments", "newton_iterations",
                                            "wall_time", "status")}})
    path = Path(path)
    np.savez_compressed(path, meta=json.dumps(meta, default=float), **arrays)
    return path


def load_runs(path) -> dict:
    """``{(condition, index): (cell, run or reason)}`` from :func:`save_runs`."""
    import json
    from ..errors import InputError
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if not (isinstance(meta, list) and all(isinstance(m, dict) and "key" in m
                                                    for m in meta)):
                raise ValueError("its metadata is not a list of FE runs")
            out = {}
            for m in meta:
                cname, i = m["key"].rsplit("_", 1)
                if "failed" in m:
                    out[(cname, int(i))] = (m["cell"], m["failed"])
                    continue
                run = {k: np.array(z[f"{m['key']}__{k}"]) for k in RUN_KEYS}
                run.update({k: m[k] for k in ("spec", "mesh", "increments",
                                              "newton_iterations", "wall_time", "status")})
                out[(cname, int(i))] = (m["cell"], run)
    except (OSError, KeyError, ValueError) as err:
        raise InputError(f"{path}: not an afmcell FE-runs file ({err})") from None
    return out


def fe_runs(cells, *, mesh="coarse", solver: str = "scipy", workers: int = 1,
            box: bool = True, runs_file=None, from_runs=None, progress=None) -> list:
    """The full FE run of each drawn cell (``cells`` from :func:`draw_cells`: ``(condition, index,
    cell)``), Table 1's tip; a failed run is its reason (a string) with ``box``, else an error.
    ``runs_file``: saved there (:func:`save_runs`); ``from_runs``: read from such a file instead
    (the cells must be the stored ones: same seed, conditions and box). ``progress(done,
    total)`` after each run."""
    R_t, half_angle = 20e-9, math.radians(15.0)
    if from_runs is not None:
        stored = load_runs(from_runs)
        runs = []
        for c, i, cell in cells:
            if (c, i) not in stored or stored[(c, i)][0] != cell:
                raise ParameterError(f"{from_runs}: no stored FE run for {c}_{i:03d} with "
                                     "this seed and mode")
            runs.append(stored[(c, i)][1])
        return runs
    specs = [_spec(synth.CONDITIONS[c], cell, R_t, half_angle, mesh, solver)
             for c, _, cell in cells]
    runner = run_fe_or_reason if box else run_fe
    runs = []
    with ProcessPoolExecutor(max_workers=workers, initializer=single_threaded) \
            if workers > 1 else contextlib.nullcontext() as pool:
        for run in (pool.map(runner, specs) if pool else map(runner, specs)):
            runs.append(run)
            if progress:
                progress(len(runs), len(specs))
    if runs_file:                     # the FE runs, kept before anything else is done
        save_runs(runs_file, cells, runs)
    return runs


def generate_fe(out_dir, *, n: int = 20, seed: int = 0, conditions=("milliq", "cacl2"),
                mesh="coarse", solver: str = "scipy", workers: int = 1, progress=None,
                box=False, runs_file=None, from_runs=None, noise_seed: int | None = None,
                **kw) -> list[Path]:
    """Like :func:`afmcell.fitting.synth.generate`, Stages II/III from the FE model.

    ``box``: each cell drawn from :data:`BOX` (``True``), a box named in :data:`BOXES`
    (``"high-n"``: ``N`` 1e24-1e25) or a box dict (``t_c``, ``N``, ``p``, ``E_e``, ``R``; the
    condition gives the bath, Stage I and the instrument) instead of around the condition's
    cell: the FE-made curves of the parameter-recovery study (docs/inversion.md).
    ``runs_file``: the FE runs are saved there (:func:`save_runs`) before any curve is
    written; ``from_runs``: such a file, used instead of running the FE (the cells drawn must
    match the stored ones: same seed, conditions and mode). ``noise_seed``: the draws of each
    curve other than its cell (noise, tilt, offset, instrument, file kind, ``sigma_c``) from
    this seed instead of ``seed``, which still draws the cells and so their FE runs: a new noisy
    copy of the same FE-made cells (interval-coverage studies on stored runs); the truth
    records both seeds. ``noise_seed = seed`` writes the same files as ``None``."""
    if box:
        box = box_named(box)
    cells = draw_cells(conditions, n, seed, box)
    runs = fe_runs(cells, mesh=mesh, solver=solver, workers=workers, box=bool(box),
                   runs_file=runs_file, from_runs=from_runs)
    by_key = {(c, i): (cell, run) for (c, i, cell), run in zip(cells, runs)}
    failed = {k: v[1] for k, v in by_key.items() if isinstance(v[1], str)}

    def factory(cond, rng, R_t_, half_angle_):
        cell = _draw(cond, rng, box)              # the same draws, in the same order
        cname = next(k for k, v in synth.CONDITIONS.items() if v is cond)
        cell0, run = by_key[(cname, factory.index)]
        if s_curve == seed:
            assert cell == cell0
        return FECurveContact(run, cell0, cond["medium"])

    s_curve = seed if noise_seed is None else int(noise_seed)   # the draws besides the cell
    out = []
    for cname in conditions:
        folder = Path(out_dir) / cname
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(n):
            if (cname, i) in failed:            # recorded, not written: no curve to make
                if progress:
                    progress(f"{cname}_{i:03d}: FE run failed: {failed[(cname, i)]}")
                continue
            factory.index = i
            curve, truth, _ = synth.synth_curve(cname, i, seed=s_curve, contact_factory=factory,
                                                **kw)
            if s_curve != seed:         # the cells (and their FE runs) are from ``seed``
                truth["cell_seed"], truth["noise_seed"] = seed, s_curve
            p = synth.write_synth(curve, truth, folder / f"{cname}_{i:03d}.csv")
            out.append(p)
            if progress:
                progress(p)
    return out
