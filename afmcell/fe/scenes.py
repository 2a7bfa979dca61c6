"""A full indentation scene from user parameters: mesh, materials, supports, tip, loading.

Two geometries (issue 4):

- ``sphere`` (default): a cell of radius ``R`` (the envelope's outer radius) whose envelope
  (``t_e``, ``E_e``, ``nu``; compressible neo-Hookean with the same small-strain constants)
  carries the capsule gel (``t_c``; theory.md §2.4 with ``N, chi, z0, C0`` in a bath ``c0``)
  perfectly bonded on its outside; turgor ``p`` as a follower pressure on the envelope's inner
  face; the cell held on the substrate over a bottom patch (mesh.sphere_mesh, support
  'bottom'), or by the equatorial symmetry plane (support 'equator', verification runs).
- ``flat``: the capsule layer on an envelope layer on a rigid base (``t_e = 0``: the capsule on
  the base), no curvature, no turgor.

Loading: step 0 the free-swollen, stress-free reference; step 1 turgor to equilibrium (only
if ``p > 0`` and there is a pressurised face); step 2 the rigid tip (sphere-capped cone,
*half*-angle) moves down the axis. The depth is measured from first contact with the
(post-turgor) capsule surface at the axis. Scenes leave out what they do not need: no capsule
is meshed for ``t_c = 0``, no pressure step for ``p = 0``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .. import params as _params
from ..errors import ConvergenceError, NoEquilibriumError, ParameterError
from . import mesh as _mesh
from .threads import fe_threads
from .steps import TAIL_FRACTION, output_fractions  # noqa: F401  (TAIL_FRACTION: the API)

#: the default capsule film between the tip and the envelope [m] (docs/fe_solver.md, "Stage
#: III"): the last few nm of gel under the apex, squeezed toward its dry thickness (0.1-0.3 nm
#: for Table 1), are not resolved by the mesh; the Stage III slope does not depend on it (2 vs
#: 5 nm: within 1.5 %), the onset moves by the film thickness.
DEFAULT_FILM = 4e-9

# mesh presets: element size at the tip [m], growth factors, envelope layers. ``h_capsule``: the
# arc size at the tip when a capsule is meshed. Finer capsule meshes stall in Stage II under the
# tip (6 nm at 90 nm, 4 nm at 105 nm of the CaCl2 cell: the compacted gel cap in front of the
# apex reaches aspect ratios ~250); 10 / 8 nm go through into Stage III, where the force is
# converged to 0.2 % (docs/fe_stage3.md). Envelope-only scenes keep ``h_near``.
MESH_PRESETS = {
    "coarse": dict(h_near=6e-9, grading=1.3, radial_grading=1.35, n_e=2, h_far=60e-9,
                   h_capsule=10e-9),
    "default": dict(h_near=3e-9, grading=1.2, radial_grading=1.25, n_e=2, h_far=40e-9,
                    h_capsule=8e-9),
    "fine": dict(h_near=1.5e-9, grading=1.12, radial_grading=1.15, n_e=3, h_far=25e-9,
                 h_capsule=8e-9),
}


@dataclass(frozen=True)
class SceneSpec:
    """Every parameter of a run, SI. Defaults: Table 1 via :mod:`afmcell.params`."""

    geometry: str = "sphere"
    t_c: float = _params.PARAMS["t_c"].default
    t_e: float = _params.PARAMS["t_e"].default
    R: float = _params.PARAMS["R"].default
    E_e: float = _params.PARAMS["E_e"].default
    nu: float = _params.PARAMS["nu"].default
    p: float = _params.PARAMS["p"].default
    N: float = _params.PARAMS["N"].default
    chi: float = _params.PARAMS["chi"].default
    z0: float = _params.PARAMS["z0"].default
    C0: float = _params.PARAMS["C0"].default
    c0: float = _params.PARAMS["c0"].default
    R_t: float = _params.PARAMS["R_t"].default
    half_angle: float = _params.PARAMS["half_angle"].default
    depth: float = 400e-9
    steps: int = 40
    tail_steps: int = 0                 # output depths added, uniformly, over the last
    #                                     TAIL_FRACTION of the depth (a curve that steepens
    #                                     there: the capsule's compaction); 0: none
    mesh: str | float = "default"
    support: str = "bottom"
    support_angle: float = math.radians(30.0)
    width: float | None = None          # flat scene: block radius (default from depth, layers)
    solver: str = "auto"
    max_step: float | None = None       # m; largest depth increment (default: the driver's)
    wall_limit: float = 600.0           # s; the run stops with status 'wall-time' beyond it
    cpu_limit: float | None = None      # s of CPU time (a limit that a loaded machine keeps)
    extra: dict = field(default_factory=dict)
    rezone_every: float = 0.0           # m; > 0: rezone (fe/rezone.py) every this much depth and
    #                                     on a stall (step cut below 2 % of the surface element)
    curvature_tangent: float = 0.0      # scale of the contact's cap-curvature tangent term;
    #                                     0 = modified Newton (the residual stays exact), the
    #                                     robust setting for deep runs; 1 = exact tangent
    film: float | None = None           # m; the tip meets the envelope (or base) through a
    #                                     squeezed capsule film this thick (fe/contact.py);
    #                                     None: min(4 nm, t_c / 10); 0: off

    def __post_init__(self):
        if self.geometry not in ("sphere", "flat"):
            raise ParameterError(f"geometry must be 'sphere' or 'flat', got {self.geometry!r}")
        for key in ("t_c", "t_e", "R", "E_e", "nu", "p", "N", "chi", "z0", "C0", "c0", "R_t",
                    "half_angle"):
            _params.get(key).check(getattr(self, key))
        if not self.depth > 0:
            raise ParameterError(f"depth must be positive, got {self.depth!r} m")
        if int(self.steps) < 1:
            raise ParameterError(f"steps must be >= 1, got {self.steps!r}")
        if int(self.tail_steps) < 0:
            raise ParameterError(f"tail_steps must be >= 0, got {self.tail_steps!r}")
        if isinstance(self.mesh, str) and self.mesh not in MESH_PRESETS:
            raise ParameterError(f"mesh must be one of {', '.join(MESH_PRESETS)} or a size, "
                                 f"got {self.mesh!r}")
        if not isinstance(self.mesh, str) and not float(self.mesh) > 0:
            raise ParameterError("an explicit mesh size must be positive")
        if self.geometry == "sphere" and not self.t_e > 0:
            raise ParameterError("the sphere scene needs an envelope (t_e > 0); use "
                                 "--geometry flat for a capsule on a rigid base")
        if self.geometry == "sphere" and self.t_e >= self.R:
            raise ParameterError("the envelope must be thinner than the cell radius")
        if self.t_c == 0 and self.t_e == 0:
            raise ParameterError("nothing to indent: t_c = t_e = 0")
        if not self.wall_limit > 0:
            raise ParameterError("wall_limit must be positive")
        if self.max_step is not None and not self.max_step > 0:
            raise ParameterError("max_step must be positive")
        if not self.rezone_every >= 0:
            raise ParameterError("rezone_every must be >= 0 (0: no rezoning)")
        if self.film is not None and not self.film >= 0:
            raise ParameterError("film must be >= 0 (0: no tip-envelope contact)")
        if self.film is not None and self.t_c > 0 and self.film >= 0.5 * self.t_c:
            raise ParameterError("the capsule film must be thinner than half the capsule")
        if not 0.0 <= self.curvature_tangent <= 1.0:
            raise ParameterError("curvature_tangent must lie in [0, 1]")

    @property
    def film_thickness(self) -> float:
        """The film through which the tip meets the envelope [m] (0: none)."""
        if self.t_c == 0:
            return 0.0
        if self.film is None:
            return min(DEFAULT_FILM, 0.1 * self.t_c)
        return float(self.film)

    def with_(self, **kw) -> "SceneSpec":
        return replace(self, **kw)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["half_angle_deg"] = math.degrees(self.half_angle)
        d["angle_convention"] = "half-angle of the cone (axis to flank)"
        d["film_thickness"] = self.film_thickness
        return d


def contact_radius(depth: float, R_t: float, half_angle: float) -> float:
    """Geometric contact radius of the sphere-capped cone at ``depth`` (no pile-up) [m]."""
    h_cap = R_t * (1.0 - math.sin(half_angle))
    if depth <= h_cap:
        return math.sqrt(max(2.0 * R_t * depth - depth * depth, 0.0))
    return R_t * math.cos(half_angle) + (depth - h_cap) * math.tan(half_angle)


def mesh_options(spec: SceneSpec) -> dict:
    """Mesh generator options from the preset (or explicit size) and the indentation depth."""
    if isinstance(spec.mesh, str):
        opt = dict(MESH_PRESETS[spec.mesh])
        if spec.t_c > 0:
            opt["h_near"] = min(opt["h_capsule"], max(opt["h_near"], 0.25 * spec.t_c))
    else:
        opt = dict(MESH_PRESETS["default"], h_near=float(spec.mesh))
    for key in ("h_radial", "n_e"):
        if key in spec.extra:
            opt[key] = spec.extra[key]
    a_max = contact_radius(spec.depth, spec.R_t, spec.half_angle)
    # fine zone: the contact radius at full depth plus two tip radii (material is dragged in)
    opt["near"] = 1.2 * a_max + 2.0 * spec.R_t
    return opt


def build_mesh(spec: SceneSpec) -> _mesh.Mesh:
    """The scene's mesh (materials: 0 envelope, 1 capsule; unused parts not meshed)."""
    o = mesh_options(spec)
    if spec.geometry == "sphere":
        m = _mesh.sphere_mesh(spec.R, spec.t_e, spec.t_c, h_near=o["h_near"],
                              near_arc=o["near"], grading=o["grading"], h_far=o["h_far"],
                              n_e=o["n_e"], radial_grading=o["radial_grading"],
                              h_radial=o.get("h_radial"),
                              support=spec.support, support_angle=spec.support_angle)
    else:
        total = spec.t_c + spec.t_e
        width = spec.width or max(5.0 * total, 8.0 * o["near"])
        layers = []
        if spec.t_e > 0:
            layers.append((spec.t_e, _mesh.MAT_ENVELOPE, o["n_e"]))
        if spec.t_c > 0:
            layers.append((spec.t_c, _mesh.MAT_CAPSULE))
        m = _mesh.flat_mesh(layers, width, o["h_near"], grading=o["grading"],
                            grading_z=o["radial_grading"], near_width=o["near"],
                            h_max=max(o["h_far"], width / 20.0))
    _mesh.check_mesh(m)
    return m


def build_materials(spec: SceneSpec):
    """MaterialTable: 0 = neo-Hookean envelope (E_e, nu), 1 = the capsule gel in bath c0."""
    from ..physics.gel import GelParams
    from .materials import Gel, MaterialTable, NeoHookean
    table = MaterialTable()
    table[_mesh.MAT_ENVELOPE] = NeoHookean(spec.E_e, spec.nu)
    table[_mesh.MAT_CAPSULE] = Gel(spec.c0, GelParams(N=spec.N, chi=spec.chi, z0=spec.z0,
                                                      C0=spec.C0))
    return table


def fixed_dofs(m: _mesh.Mesh) -> np.ndarray:
    """Dirichlet dofs: u_r on the axis, both on 'bottom', u_z on 'sym_z' (all zero)."""
    ns = m.node_sets
    return np.unique(np.concatenate([2 * ns["axis"], 2 * ns["bottom"], 2 * ns["bottom"] + 1,
                                     2 * ns["sym_z"] + 1]).astype(np.int64))


def turgor_applies(spec: SceneSpec, m: _mesh.Mesh) -> bool:
    return spec.p > 0 and spec.geometry == "sphere" and len(m.edge_sets["pressure"]) > 0


def build_tip(spec: SceneSpec):
    from .contact import Tip
    return Tip(R_t=spec.R_t, half_angle=spec.half_angle)


def double_layer_eq20(h, *, sigma_c=None, lambda_D=None, sigma_t=None, R_t=None, eps_r=None):
    """Eq. (20) double-layer force [N] at tip-surface distance ``h`` [m] (theory.md §4).

    :func:`afmcell.physics.double_layer.force_eq20` with the params defaults for ``sigma_c``
    and ``lambda_D`` (that function takes them as required arguments).
    """
    from ..physics.double_layer import force_eq20

    P = _params.PARAMS
    sigma_c = P["sigma_c"].default if sigma_c is None else sigma_c
    lambda_D = P["lambda_D"].default if lambda_D is None else lambda_D
    return force_eq20(h, sigma_c, lambda_D, sigma_t=sigma_t, R_t=R_t, eps_r=eps_r)


# ------------------------------------------------------------------------------------
# running a scene
# ------------------------------------------------------------------------------------

class _WallTime(Exception):
    pass


@dataclass
class SimResult:
    """A finished (or stopped) run: the curve and everything needed to judge it."""

    spec: SceneSpec
    depth: np.ndarray          # m, from first contact with the capsule surface (post-turgor)
    force: np.ndarray          # N, contact force on the tip (+ = pushing the tip up)
    status: str
    depth_reached: float
    increments: int
    newton_iterations: int
    failed_increments: int
    min_J: float
    timings: dict
    mesh: dict
    wall_time: float
    turgor_apex_displacement: float
    path: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    u: np.ndarray | None = None
    nodes: np.ndarray | None = None
    elems: np.ndarray | None = None
    counts: dict = field(default_factory=dict)   # kernel calls by mode, factorisations
    threads: int = 1           # threads of the run (element loop and PARDISO; fe/threads.py)

    @property
    def converged(self) -> bool:
        return self.status == "ok"

    def stages(self) -> dict:
        """Stage II -> III onset (the tip starts to bear on the envelope through the capsule
        film) and the Stage III slope 2-10 nm past it (least squares on the increments)."""
        out = {"film_thickness_m": self.spec.film_thickness, "II_III_onset_m": None,
               "stage3_slope_N_per_m": None, "stage3_slope_window_m": [2e-9, 10e-9]}
        ff = np.asarray(self.path.get("film_force", []), dtype=float)
        on = np.nonzero(ff > 0)[0]
        if not on.size:
            out["note"] = "Stage III not reached (the tip never bore on the envelope)"
            return out
        d = np.asarray(self.path["depth"], dtype=float)
        f = np.asarray(self.path["force"], dtype=float)
        d0 = float(d[on[0]])
        out["II_III_onset_m"] = d0
        m = (d >= d0 + 2e-9) & (d <= d0 + 10e-9)
        if m.sum() >= 3:
            out["stage3_slope_N_per_m"] = float(np.polyfit(d[m], f[m], 1)[0])
        else:
            out["note"] = "fewer than 3 increments 2-10 nm past the onset: no slope"
        return out

    def to_dict(self) -> dict:
        def f(x):
            x = float(x)
            return x if math.isfinite(x) else None
        return {"parameters": self.spec.as_dict(), "mesh": self.mesh,
                "dofs": self.mesh.get("dofs"), "elements": self.mesh.get("elements"),
                "increments": self.increments, "newton_iterations": self.newton_iterations,
                "failed_increments": self.failed_increments, "min_J": f(self.min_J),
                "wall_time_s": f(self.wall_time),
                "timings_s": {k: f(v) for k, v in self.timings.items()},
                "counts": {k: int(v) for k, v in self.counts.items()},
                "threads": int(self.threads),
                "status": self.status, "converged": self.converged,
                "depth_reached_m": f(self.depth_reached),
                "turgor_apex_displacement_m": f(self.turgor_apex_displacement),
                "depth_reference": "first contact with the capsule surface after turgor",
                "angle_convention": "half-angle of the cone (axis to flank)",
                "warnings": list(self.warnings),
                "stages": self.stages(),
                "curve": {"depth_m": [float(x) for x in self.depth],
                          "force_N": [float(x) for x in self.force]},
                "increments_path": {k: [float(x) for x in np.asarray(self.path[k])]
                                    for k in ("depth", "force", "film_force")
                                    if k in self.path}}


# The indentation driver's step and Newton control for the scenes (session 4, docs/fe_bench.md
# "Session 4: the default run's time"): the exact contact tangent in the last Newton iterations
# (quadratic, not linear, convergence), one multiplier update per increment between the output
# depths (the Uzawa loop to al_tol at each of them), and growth of the step (x1.2) only after
# an increment of at most 2 iterations. ``SceneSpec.extra["indent"]`` (a dict of IndentOptions
# fields) overrides these.
DRIVER = {"exact_tangent_below": 1e4, "al_lag": True, "quick": 2, "grow": 1.2}
# the settings before session 4 (``extra={"indent": DRIVER_SESSION3}`` reproduces runs made
# then, e.g. sample_curves/fe_runs.npz, to 1.5e-10; the new ones take other increments)
DRIVER_SESSION3 = {"exact_tangent_below": 0.0, "al_lag": False, "quick": 5, "grow": 1.5}


def _depth_targets(spec: SceneSpec) -> np.ndarray:
    """Output depths [m] of ``spec`` (:func:`output_fractions` of its depth)."""
    return spec.depth * output_fractions(spec.steps, spec.tail_steps)


def simulate(spec: SceneSpec, *, progress=None, keep_u: bool = True) -> SimResult:
    """Build the scene and run the indentation driver (fe/indent.py).

    ``progress(depth, force)`` is called after every converged increment. A run beyond
    ``spec.wall_limit`` seconds stops with status 'wall-time limit ...' and its partial curve.
    """
    import time

    from .indent import IndentOptions, indent
    t0 = time.perf_counter()
    c0 = time.process_time()
    m = build_mesh(spec)
    mats = build_materials(spec)
    tip = build_tip(spec)
    p = spec.p if turgor_applies(spec, m) else 0.0
    seen: list = []

    def cb(d, f):
        seen.append((d, f))
        if progress is not None:
            progress(d, f)
        if "wall_limit" not in IndentOptions.__dataclass_fields__ and \
                time.perf_counter() - t0 > spec.wall_limit:
            raise _WallTime(f"wall-time limit ({spec.wall_limit:g} s)")
        if spec.cpu_limit is not None and time.process_time() - c0 > spec.cpu_limit:
            raise _WallTime(f"CPU-time limit ({spec.cpu_limit:g} s)")

    kw = {"solver": spec.solver, "progress": cb, **DRIVER, **spec.extra.get("indent", {})}
    if spec.max_step is not None:
        kw["max_step"] = float(spec.max_step)
    if spec.curvature_tangent != 1.0:
        kw["curvature_tangent"] = float(spec.curvature_tangent)
    if spec.film_thickness > 0:
        kw["film"] = spec.film_thickness
    if spec.rezone_every > 0:
        from .rezone import RezoneOptions
        kw.update(rezone_every=float(spec.rezone_every), rezone_stall=0.02,
                  rezone=RezoneOptions(gamma=0.6, gamma_b=1.0))
    if "wall_limit" in IndentOptions.__dataclass_fields__:
        kw["wall_limit"] = max(spec.wall_limit - (time.perf_counter() - t0), 1e-3)
    targets = _depth_targets(spec)
    apex = int(m.node_sets["apex"][0])
    try:
        res = indent(m, mats, tip, targets, pressure=p, opts=IndentOptions(**kw),
                     keep_u=keep_u)
    except ConvergenceError as err:
        if p > 0 and "turgor" in str(err):
            _turgor_failure(spec, err)
        raise
    except _WallTime as stop:
        wall = time.perf_counter() - t0
        d = np.array([s[0] for s in seen])
        fz = np.array([s[1] for s in seen])
        keep = np.isin(np.round(d / spec.depth, 9), np.round(targets / spec.depth, 9))
        return SimResult(spec, d[keep], fz[keep],
                         f"{stop} at depth {d[-1]:.4g} m",
                         float(d[-1]), len(seen), -1, -1, float("nan"),
                         {"total": wall, "cpu": time.process_time() - c0},
                         m.summary(), wall, float("nan"), {"depth": d, "force": fz}, [], None,
                         m.nodes, m.elems, threads=fe_threads())
    wall = time.perf_counter() - t0
    timings = dict(res.timings)
    timings["cpu"] = time.process_time() - c0      # robust to a loaded machine
    u_turgor = res.surface_height - float(m.nodes[apex, 1])
    return SimResult(spec, res.depths, res.forces, res.status, res.depth_reached,
                     res.increments, res.newton_iterations, res.failed_increments, res.min_J,
                     timings, m.summary(), wall, u_turgor, res.path,
                     list(res.warnings), res.u,
                     (res.mesh or m).nodes, (res.mesh or m).elems, dict(res.counts),
                     threads=fe_threads())


def _turgor_failure(spec: SceneSpec, err) -> None:
    """Name the physics when turgor has no equilibrium (the envelope's inflation limit)."""
    from ..physics.shell import membrane_inflation_limit
    p_lim = float(membrane_inflation_limit(spec.E_e, spec.nu, spec.t_e, spec.R - spec.t_e / 2))
    if spec.p > 0.7 * p_lim:
        raise NoEquilibriumError(
            f"{err}: turgor p = {spec.p:.4g} Pa is beyond or near the inflation limit of the "
            f"envelope (thin neo-Hookean estimate 1.24 mu t/R = {p_lim:.4g} Pa): no inflated "
            "equilibrium", reason="inflation limit", depth_reached=0.0) from None


def turgor_state(mesh: _mesh.Mesh, materials, p: float, *, steps: int = 4, solver="auto"):
    """Equilibrium under turgor ``p`` alone (no tip): the displacement vector and Newton stats."""
    from .contact import Tip
    from .indent import Problem
    from .linsolve import get_solver
    from .newton import NewtonOptions, newton
    pb = Problem(mesh, materials, Tip(), pressure=p)
    fac = get_solver(solver)
    u = np.zeros(pb.asm.ndof)
    its = 0
    for k in range(1, steps + 1):
        pb.pressure.p = p * k / steps
        R = np.zeros(pb.asm.ndof)
        pb.pressure(np.zeros_like(u), R, np.zeros(pb.asm.pattern.nnz), 1)
        # force scale: the nodal turgor forces (interior dofs reach only their round-off,
        # about 1e-7 of them, never an absolute 1e-17 N)
        opts = NewtonOptions(f_ref=float(np.abs(R).max()))
        u, ev, st = newton(pb.evaluate, u, pb.cons, fac, opts=opts, matrix=pb.asm.matrix,
                           ext_scale=np.abs(R), timings=pb.asm.timings)
        its += st.iterations
        if not st.converged:
            raise ConvergenceError(f"turgor step {k}/{steps} did not converge: {st.reason}",
                                   reason=st.reason)
    return u, its


def element_J(mesh: _mesh.Mesh, u: np.ndarray) -> np.ndarray:
    """Volume ratio J at each element's centre (axisymmetric: det F_rz * (r + u_r)/r)."""
    n, dn = _mesh.q9_shape(0.0, 0.0)
    X = mesh.nodes[mesh.elems]
    U = np.reshape(u, (-1, 2))[mesh.elems]
    jx = np.einsum("mai,aj->mij", X, dn)
    ju = np.einsum("mai,aj->mij", U, dn)
    grad = np.einsum("mij,mjk->mik", ju, np.linalg.inv(jx))
    F = np.eye(2) + grad
    r = X[:, :, 0] @ n
    ur = U[:, :, 0] @ n
    return (F[:, 0, 0] * F[:, 1, 1] - F[:, 0, 1] * F[:, 1, 0]) * (r + ur) / r


def element_field(mesh: _mesh.Mesh, values_per_node: np.ndarray) -> np.ndarray:
    """Value at each element's centre node (e.g. the radial displacement)."""
    return np.asarray(values_per_node)[mesh.elems[:, 8]]
