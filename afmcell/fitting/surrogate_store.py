"""Storage of surrogates (compressed ``.npz`` with metadata and a hash), the registry of
forward models a surrogate can be built from, and :func:`check`: a surrogate's error against
fresh forward runs at held-out points.

File layout: ``table`` (float64, ``(*axes, n_u)``) and ``meta`` (a JSON string: format and
version, afmcell version, forward-model name and settings, reduction, base parameters, axes,
depth axis, value transform, method, stages, creation date, build statistics, and
``sha256`` of the table bytes plus the canonical metadata). :func:`load` refuses a file whose
hash does not match or whose forward settings differ from the ones expected.

Forward models (:func:`get_forward_model`):

- ``fe``: the finite-element model (``afmcell.fe.scenes.SceneSpec`` / ``simulate``, through
  :func:`~afmcell.fitting.surrogate_cell.fe_forward`); it is looked up lazily and raises a
  clear error when this build has no FE scenes module. ``fe-capsule`` (Stage II: the capsule
  on a rigid base) and ``fe-envelope`` (Stage III: the envelope alone) are its reduced tables,
  composed by :class:`~afmcell.fitting.surrogate_cell.CompositeSurrogate`.
- ``test-closed-form``: a machinery check, **not** a cell model: a soft layer bonded on a
  rigid base (Dimitriadis et al. 2002, nu = 0.5) in series with a linear spring, with a
  dimensional reduction to two table coordinates. It has the same structure as the cell
  (a soft stage, then a stiff spring) and a closed form, so a table's error can be measured
  exactly.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..errors import AfmcellError, InputError, ParameterError
from ..physics import contact as _contact
from . import surrogate_cell as cell
from .surrogate import FORMAT, FORMAT_VERSION, Axis, Reduction, Surrogate, map_chunks


# --------------------------------------------------------------------------- save / load

def _canonical(meta: Mapping) -> str:
    return json.dumps({k: v for k, v in meta.items() if k != "sha256"}, sort_keys=True,
                      default=float)


def table_hash(table: np.ndarray, meta: Mapping) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(table, dtype=np.float64).tobytes())
    h.update(_canonical(meta).encode())
    return h.hexdigest()


def surrogate_meta(sur: Surrogate) -> dict:
    meta = dict(sur.meta)
    meta.update({"format": FORMAT, "format_version": FORMAT_VERSION,
                 "reduction": sur.reduction.settings(), "base_params": dict(sur.base_params),
                 "axes": [a.to_dict() for a in sur.axes], "u_axis": sur.u_axis.to_dict(),
                 "value": sur.value, "method": sur.method,
                 "stages": {k: [float(v[0]), float(v[1])] for k, v in sur.stages.items()}})
    meta["sha256"] = table_hash(sur.table, meta)
    return meta


def save(sur: Surrogate, path) -> str:
    """Write ``sur`` to ``path`` (``.npz``); returns its sha256."""
    meta = surrogate_meta(sur)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, table=np.asarray(sur.table, dtype=np.float64),
                            meta=np.array(json.dumps(meta, default=float)))
    sur.meta = meta
    return meta["sha256"]


def load(path, *, reduction: Reduction | None = None, expect_forward: str | None = None,
         expect_settings: Mapping | None = None, method: str | None = None) -> Surrogate:
    """Read a surrogate; verify its format, hash and (optionally) forward model and settings."""
    try:
        with np.load(path, allow_pickle=False) as z:
            table = np.array(z["table"])
            meta = json.loads(str(z["meta"]))
    except (OSError, KeyError, ValueError) as err:
        raise InputError(f"{path}: not a readable afmcell surrogate ({err})") from None
    if meta.get("format") != FORMAT:
        raise InputError(f"{path}: not an afmcell surrogate (format {meta.get('format')!r})")
    if int(meta.get("format_version", -1)) > FORMAT_VERSION:
        raise InputError(f"{path}: surrogate format {meta['format_version']} is newer than this "
                         f"afmcell reads ({FORMAT_VERSION}); upgrade afmcell")
    if table_hash(table, meta) != meta.get("sha256"):
        raise InputError(f"{path}: surrogate hash mismatch (file corrupted or edited)")
    if expect_forward and meta.get("forward") != expect_forward:
        raise InputError(f"{path}: built from forward model {meta.get('forward')!r}, "
                         f"expected {expect_forward!r}")
    if expect_settings is not None:
        got = meta.get("forward_settings", {})
        diff = sorted(k for k in set(got) | set(expect_settings) if got.get(k) != expect_settings.get(k))
        if diff:
            raise InputError(f"{path}: forward settings differ from the requested ones in "
                             f"{', '.join(diff)}; rebuild with `afmcell surrogate build`")
    red = reduction or reduction_from_settings(meta["reduction"])
    return Surrogate(tuple(Axis.from_dict(a) for a in meta["axes"]), Axis.from_dict(meta["u_axis"]),
                     table, red, dict(meta.get("base_params", {})), meta["value"],
                     method or meta["method"], {k: tuple(v) for k, v in meta["stages"].items()},
                     meta)


# --------------------------------------------------------------------------- reductions

class LayerSpringReduction(Reduction):
    """Dimensional reduction of :func:`layer_spring_force` (4 parameters -> 2 coordinates).

    With ``u = d/h``, ``F = E sqrt(R_t) h^(3/2) phi(u; rho, K)``, ``rho = R_t / h`` and
    ``K = k / (E sqrt(R_t h))`` (the spring stiffness relative to the layer's).
    """

    name = "layer-spring"

    def __init__(self):
        super().__init__(("rho", "K"), depth_scale="h")

    def reduce(self, params: Mapping):
        E, h, Rt, k = (float(params[x]) for x in ("E", "h", "R_t", "k"))
        return {"rho": Rt / h, "K": k / (E * math.sqrt(Rt * h))}, E * math.sqrt(Rt) * h ** 1.5, h

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        out = dict(base)
        E, h = float(base["E"]), float(base["h"])
        Rt = float(coords["rho"]) * h
        out.update({"R_t": Rt, "k": float(coords["K"]) * E * math.sqrt(Rt * h)})
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords), "depth_scale": "h"}


REDUCTIONS: dict[str, Callable[[Mapping], Reduction]] = {
    "identity": lambda s: Reduction(s["coords"], depth_scale=s.get("depth_scale", 1.0),
                                    force_scale=s.get("force_scale", 1.0)),
    "layer-spring": lambda s: LayerSpringReduction(),
    "capsule": lambda s: cell.CapsuleReduction(curvature=s.get("curvature", True)),
    "capsule-depth": lambda s: cell.CapsuleDepthReduction(curvature=s.get("curvature", True)),
    "envelope": lambda s: cell.EnvelopeReduction(),
    "envelope-strain": lambda s: cell.EnvelopeStrainReduction(),
    "capsule-film": lambda s: cell.CapsuleFilmReduction(),
}


def reduction_from_settings(settings: Mapping) -> Reduction:
    name = settings.get("name")
    if name not in REDUCTIONS:
        raise InputError(f"unknown surrogate reduction {name!r}; known: {', '.join(REDUCTIONS)}")
    return REDUCTIONS[name](settings)


# --------------------------------------------------------------------------- forward models

def _dimitriadis_bonded(delta, E, R_t, h):
    """Sphere on a layer bonded to a rigid base, nu = 0.5: :func:`physics.contact.hertz_thin_layer`
    (Dimitriadis et al. 2002, Eq. 12 as printed)."""
    return _contact.hertz_thin_layer(delta, E, R_t, h, bonded=True)


def layer_spring_force(params: Mapping, depth) -> np.ndarray:
    """Machinery-check forward model (not a cell model): the bonded layer in series with a
    spring ``k``: ``d = delta + F(delta)/k``, solved for ``delta`` by vectorised bisection."""
    E, h, Rt, k = (float(params[x]) for x in ("E", "h", "R_t", "k"))
    d = np.asarray(depth, dtype=float)
    lo, hi = np.zeros_like(d), np.maximum(d, 0.0)
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        g = mid + _dimitriadis_bonded(mid, E, Rt, h) / k - d
        lo, hi = np.where(g < 0, mid, lo), np.where(g < 0, hi, mid)
    return _dimitriadis_bonded(0.5 * (lo + hi), E, Rt, h)


@dataclass(frozen=True)
class ForwardModel:
    """A forward model with its default table: box, depth axis, reduction, stages."""

    name: str
    description: str
    forward: Callable
    reduction: Reduction
    axes: tuple
    u_axis: Axis
    base_params: dict = field(default_factory=dict)
    value: str = "log"
    stages: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    def with_nodes(self, n: int | None = None, n_u: int | None = None) -> "ForwardModel":
        axes = tuple(a if n is None else Axis(a.name, a.lo, a.hi, n, a.scale)
                     for a in self.axes)           # graded axes are kept unless n is given
        u = self.u_axis if n_u is None else Axis(self.u_axis.name, self.u_axis.lo,
                                                 self.u_axis.hi, n_u, self.u_axis.scale)
        return ForwardModel(self.name, self.description, self.forward, self.reduction, axes, u,
                            dict(self.base_params), self.value, dict(self.stages), dict(self.settings))


def _test_closed_form() -> ForwardModel:
    return ForwardModel(
        "test-closed-form",
        "machinery check (not a cell model): Dimitriadis bonded layer in series with a spring",
        layer_spring_force, LayerSpringReduction(),
        (Axis("rho", 0.02, 0.5, 9, "log"), Axis("K", 0.01, 100.0, 17, "log")),
        Axis("u", 0.01, 3.0, 49, "log"),
        base_params={"E": 1e3, "h": 300e-9}, value="log",
        stages={"II": (0.0, 1.0), "III": (1.0, math.inf)},
        settings={"model": "layer_spring_force", "nu": 0.5})


def _fe() -> ForwardModel:
    cell._fe_scenes()
    from ..params import defaults
    base = defaults("R", "t_e", "nu", "chi", "z0", "C0", "R_t", "half_angle")
    # provisional identity table over the physical box of issue 6 (p from 1 kPa: a log axis
    # cannot hold 0); it is also the full-FE reference that checks the composite
    # (fe-capsule + fe-envelope, docs/inversion.md)
    axes = (Axis("t_c", 50e-9, 600e-9, 6, "lin"), Axis("N", 1e22, 1e27, 6, "log"),
            Axis("p", 1e3, 5e5, 5, "log"), Axis("E_e", 5e6, 5e8, 5, "log"),
            Axis("c0", 1e-6 / 3e-29, 6.02214076e26, 4, "log"))
    return ForwardModel("fe", "finite-element indentation of the cell (afmcell.fe.scenes)",
                        functools.partial(cell.fe_forward, **cell.FE_SETTINGS),
                        Reduction([a.name for a in axes], depth_scale="t_c"), axes,
                        cell.fe_depth_axis(), base_params=base, value="log",
                        stages={"II": (0.0, 0.95), "III": (0.95, math.inf)},
                        settings=dict(cell.FE_SETTINGS, interpolation="pchip through (0, 0)"))


def _fe_capsule() -> ForwardModel:
    cell._fe_scenes()
    from ..params import defaults
    settings = {"geometry": "flat", "t_e": 0.0, "mesh": cell.FE_SETTINGS["mesh"], "steps": 60,
                "solver": "auto", "wall_limit": 300.0, "depth_fraction": 0.99}
    base = dict(defaults("T", "v_w", "chi", "z0", "C0", "half_angle", "R_t", "R", "E_e", "nu"),
                t_c=300e-9, t_e=0.0, p=0.0)
    axes = (Axis("Nv", 3e-7, 3e-2, 6, "log"), Axis("cv", 1e-6, 1.8e-2, 5, "log"),
            Axis("rt", 0.033, 0.4, 5, "log"))
    kw = {k: v for k, v in settings.items() if k not in ("geometry", "t_e")}
    return ForwardModel("fe-capsule", "Stage II table: the capsule on a rigid base (flat FE "
                        "scene, t_e = 0), as depth at a force",
                        functools.partial(cell.fe_capsule_depth, **kw),
                        cell.CapsuleDepthReduction(curvature=False), axes,
                        Axis("f", 1e-10, 0.1, 46, "log"), base_params=base, value="log",
                        stages={"II": (0.0, math.inf)},
                        settings=dict(settings, interpolation="log d vs log F"))


def _fe_envelope() -> ForwardModel:
    cell._fe_scenes()
    from ..params import defaults
    base = dict(defaults("T", "v_w", "chi", "z0", "C0", "half_angle", "R_t", "N", "c0", "nu"),
                E_e=115e6, t_e=26e-9, t_c=0.0)
    axes = (Axis("tau", 1e-4, 100.0, 13, "log"), Axis("tR", 0.0325, 0.13, 4, "log"),
            Axis("rt", 0.5, 1.2, 4, "log"))
    return ForwardModel("fe-envelope", "Stage III table: the pressurised envelope alone "
                        "(sphere FE scene, t_c = 0)",
                        functools.partial(cell.fe_forward, **cell.FE_SETTINGS),
                        cell.EnvelopeReduction(), axes, Axis("u", 0.05, 12.0, 40, "log"),
                        base_params=base, value="log", stages={"III": (0.0, math.inf)},
                        settings=dict(cell.FE_SETTINGS, interpolation="pchip through (0, 0)"))


#: the shipped Stage III table (afmcell/data/envelope_fe_t1.npz): Table 1 tip and envelope
#: thickness; the FE run per point (the single-threaded SuperLU solver: under load the
#: threaded PARDISO took 10x longer on these 1000-dof meshes, same forces)
ENVELOPE_T1_SETTINGS = {"geometry": "sphere", "mesh": "coarse", "steps": 20, "solver": "scipy",
                        "wall_limit": 300.0}


def _fe_envelope_t1() -> ForwardModel:
    cell._fe_scenes()
    from ..params import defaults
    base = dict(defaults("T", "v_w", "chi", "z0", "C0", "half_angle", "R_t", "N", "c0", "nu"),
                E_e=115e6, t_e=26e-9, t_c=0.0)
    axes = (Axis("w", 0.0, math.sqrt(0.3), 12, "lin"),
            Axis("rho", 200.0 / 26.0, 800.0 / 26.0, 6, "log"))
    u = Axis.graded("u", np.concatenate([np.geomspace(0.05, 0.25, 6)[:-1],
                                         np.linspace(0.25, 5.0, 39)]), "log")
    return _fe_table("fe-envelope-t1", "Stage III table at Table 1's tip and envelope "
                     "thickness: the pressurised envelope alone (sphere FE scene, t_c = 0) "
                     "in w = sqrt(p R/(E_e t_e)), rho = R/t_e", ENVELOPE_T1_SETTINGS,
                     cell.EnvelopeStrainReduction(), axes, u, base, "III")


def _fe_table(name, description, settings, reduction, axes, u, base, stage) -> ForwardModel:
    """A shipped FE table's forward model: ``fe_forward`` with ``settings``, log values."""
    return ForwardModel(name, description, functools.partial(cell.fe_forward, **settings),
                        reduction, axes, u, base_params=base, value="log",
                        stages={stage: (0.0, math.inf)},
                        settings=dict(settings, interpolation="pchip through (0, 0)"))


#: the shipped Stage II table (afmcell/data/capsule_fe_t1.npz): Table 1 tip, the capsule on a
#: Table 1-sized sphere whose envelope is made rigid (E_e = 100 GPa: under 10 nN it deflects
#: by 0.02 nm) and unpressurised; a run that stalls is redone with rezoning every 40 nm, then
#: on the 8 nm capsule mesh (1 of the first 55 points stalled: N = 1e24 m^-3 in 86 mM at 262 nm).
#: Session 8 rebuilt it with 7 R_t/t_c nodes (245 runs, 24 min on 2 workers; docs/surrogate.md)
#: Session 9: 15 more output depths over the run's last 15 % (compaction; with 40 uniform
#: steps alone the last interval, v 0.965-0.99, put the table 2.5-2.9 % above an FE run that
#: stops at v = 0.976), and the table's v nodes every 0.01 from 0.9.
CAPSULE_T1_SETTINGS = {"geometry": "sphere", "mesh": "coarse", "steps": 40, "tail_steps": 15,
                       "solver": "auto", "wall_limit": 600.0,
                       "retry": [{"rezone_every": 4e-8}, {"mesh": "default"}]}


#: the capsule table's c0 v_w nodes: 5 log-uniform from Milli-Q (1e-6) to 1 M (1.8e-2), and
#: (session 10) one more at the geometric middle of the first cell, 3.4e-6 (0.19 mM): between
#: 1e-6 and 1.16e-5 the capsule's swelling changes fastest, and a held-out point there
#: (c0 5.5e22 m^-3) was 1.8 % off at every depth, 0.5 % with c0 on a node (docs/surrogate.md)
_CV_NODES = np.insert(np.geomspace(1e-6, 1.8e-2, 5), 1,
                      math.sqrt(1e-6 * np.geomspace(1e-6, 1.8e-2, 5)[1]))


def _fe_capsule_t1() -> ForwardModel:
    cell._fe_scenes()
    from ..params import defaults
    base = dict(defaults("T", "v_w", "chi", "z0", "C0", "half_angle", "R_t", "R", "t_e", "nu"),
                E_e=1e11, p=0.0, t_c=152e-9)
    # N = 1e22, 1e23, 3.3e23, 1e24, 1e25, 1e26, 1e27 m^-3 (v_w = 3e-29): the FE of a 1e21 gel
    # in Milli-Q (swollen ~40x) stops within 10-40 nm on every mesh; a 1e25 run takes about
    # 40 s with the session-4 Newton driver (5-10 min before it), a 1e26-1e27 run 10-40 s.
    # The 1e26 and 1e27 rows came last (session 6): the N axis is "cubic-left", so that they
    # leave the table below 1e25 bit-identical to the 5-row table's (docs/surrogate.md)
    axes = (Axis.graded("Nv", [3e-7, 3e-6, 1e-5, 3e-5, 3e-4, 3e-3, 3e-2], "log", "cubic-left"),
            Axis.graded("cv", _CV_NODES, "log"),
            Axis("rt", 20e-9 / 600e-9, 20e-9 / 50e-9, 13, "log"))
    u = Axis.graded("v", np.concatenate([np.geomspace(0.025, 0.2, 6)[:-1],
                                         np.linspace(0.2, 0.9, 27)[:-1],
                                         np.linspace(0.9, 0.99, 10)]), "log")
    return _fe_table("fe-capsule-t1", "Stage II table at Table 1's tip: the capsule on a "
                     "rigid sphere (sphere FE scene, E_e = 100 GPa, p = 0) up to the film, "
                     "in N v_w, c0 v_w, R_t/t_c", CAPSULE_T1_SETTINGS,
                     cell.CapsuleFilmReduction(), axes, u, base, "II")


FORWARD_MODELS: dict[str, Callable[[], ForwardModel]] = {
    "fe": _fe, "fe-capsule": _fe_capsule, "fe-envelope": _fe_envelope,
    "fe-envelope-t1": _fe_envelope_t1, "fe-capsule-t1": _fe_capsule_t1,
    "test-closed-form": _test_closed_form}


def get_forward_model(name: str) -> ForwardModel:
    if name not in FORWARD_MODELS:
        raise ParameterError(f"unknown forward model {name!r}; known: {', '.join(FORWARD_MODELS)}")
    return FORWARD_MODELS[name]()


# --------------------------------------------------------------------------- checking

@dataclass(frozen=True)
class CheckReport:
    """Error of a surrogate against fresh forward runs at held-out points."""

    n_points: int
    seed: int | None
    method: str
    stages: dict          # stage -> {"median", "worst", "n_points"} (relative error)
    eval_time_per_curve_s: float
    forward_time_per_curve_s: float
    worst_point: dict
    n_failed: int = 0
    min_force: float = 0.0   # N: depths where the reference force is below it are not checked
    depths: str = "midpoints"   # where the points are checked (Surrogate.check_depths)
    u_range: tuple | None = None  # the normalised depths checked, lo <= u < hi (None: all)

    def passes(self, tol: float = 0.02) -> bool:
        return all(s["worst"] is not None and s["worst"] < tol for s in self.stages.values())

    def to_dict(self) -> dict:
        return {"n_points": self.n_points, "seed": self.seed, "method": self.method,
                "stages": self.stages, "eval_time_per_curve_s": self.eval_time_per_curve_s,
                "forward_time_per_curve_s": self.forward_time_per_curve_s,
                "worst_point": self.worst_point, "n_failed": self.n_failed,
                "min_force": self.min_force, "min_force_unit": "N", "depths": self.depths,
                "u_range": None if self.u_range is None else
                [float(x) if math.isfinite(x) else None for x in self.u_range]}   # null: open


def _forward_chunk(jobs, *, forward):
    out = []
    for params, d in jobs:
        t0 = time.perf_counter()
        try:
            f = np.asarray(forward(params, d), dtype=float)
        except AfmcellError:
            f = None
        out.append((params, f, time.perf_counter() - t0))
    return out


def check(sur, forward: Callable, n_points: int = 50, seed: int | None = 0, *,
          depths: str = "midpoints", workers: int = 1, scheduler: str | None = None,
          ranges: Mapping | None = None, min_force: float = 0.0,
          u_range: tuple | None = None) -> CheckReport:
    """Median and worst relative force error per stage at ``n_points`` random points.

    ``sur`` is a :class:`Surrogate` or a
    :class:`~afmcell.fitting.surrogate_cell.CompositeSurrogate` (anything with
    ``random_params``, ``check_depths``, ``force``, ``stages``, ``method``). Each point's error
    in a stage is its worst over that stage's check depths; the median and worst are over
    points. ``depths="midpoints"`` checks between the depth nodes (so the depth interpolation
    is included), ``"nodes"`` on them. ``ranges`` (``{axis: (lo, hi)}`` in the table's
    coordinates; a :class:`Surrogate` only) draws the points in a part of the box.
    ``min_force`` (N) leaves out the depths where the forward model's force is below it (the
    soft start of a gel, at forces no AFM resolves); a stage with no depth left at a point
    is not counted there. ``u_range`` (``(lo, hi)``) checks only the normalised depths
    ``lo <= u < hi`` (a part of a stage: e.g. a capsule's compaction, ``(0.9, inf)``);
    ``depths="outputs"``: at the FE run's own output depths (Surrogate.check_depths).
    """
    ulo, uhi = (-math.inf, math.inf) if u_range is None else map(float, u_range)
    pts = sur.random_params(n_points, seed, ranges) if ranges else sur.random_params(n_points, seed)
    grids = [sur.check_depths(p, depths) for p in pts]
    jobs = [(p, g[0]) for p, g in zip(pts, grids)]
    func = functools.partial(_forward_chunk, forward=forward)
    chunks = [jobs[i:i + 4] for i in range(0, len(jobs), 4)]
    runs = [r for chunk in map_chunks(func, chunks, workers=workers, scheduler=scheduler) for r in chunk]
    per_stage = {s: [] for s in sur.stages}
    worst = (-1.0, None, None)
    t_eval, t_fwd, n_failed = [], [], 0
    for (params, f_true, t_f), (d, u_check) in zip(runs, grids):
        if f_true is None:
            n_failed += 1
            continue
        t_fwd.append(t_f)
        sur.force(params, d)                       # warm
        t0 = time.perf_counter()
        f_sur = sur.force(params, d)
        t_eval.append(time.perf_counter() - t0)
        rel = np.abs(f_sur - f_true) / np.maximum(np.abs(f_true), 1e-300)
        for s, (lo, hi) in sur.stages.items():
            sel = ((u_check >= lo) & (u_check <= hi) & (u_check >= ulo) & (u_check < uhi)
                   & (np.abs(f_true) >= min_force))
            if sel.any():
                e = float(rel[sel].max())
                per_stage[s].append(e)
                if e > worst[0]:
                    worst = (e, s, {k: float(v) for k, v in params.items()
                                    if isinstance(v, (int, float))})
    stages = {s: {"median": float(np.median(v)) if v else None,
                  "worst": float(np.max(v)) if v else None, "n_points": len(v)}
              for s, v in per_stage.items()}
    return CheckReport(n_points, seed, sur.method, stages,
                       float(np.median(t_eval)) if t_eval else float("nan"),
                       float(np.median(t_fwd)) if t_fwd else float("nan"),
                       {"stage": worst[1], "error": worst[0], "params": worst[2]}, n_failed,
                       float(min_force), depths, None if u_range is None else (ulo, uhi))
