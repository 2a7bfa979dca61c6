"""The cell's surrogate: the FE forward model, the Stage II / Stage III reductions and their
series composition (docs/inversion_history.md, "Dimensional reduction").

- :func:`fe_forward`: the FE model through ``afmcell.fe.scenes`` (issue 4), looked up lazily.
- :class:`CapsuleReduction`: Stage II, the capsule on a (nearly) rigid envelope.
- :class:`EnvelopeReduction`: Stage III, the pressurised envelope (``afmcell.physics.shell``).
- :func:`series_force`, :class:`CompositeSurrogate`: the two tables in series.

Each decomposition is exact dimensional analysis for its own FE scene; their composition is
an approximation that ``afmcell surrogate check`` measures against full FE runs.
"""

from __future__ import annotations

import importlib
import math
import sys
from typing import Callable, Mapping

import numpy as np

from ..errors import AfmcellError, ConvergenceError, ParameterError
from ..params import K_B
from ..physics.shell import vella_ratio_scalar
from .surrogate import Axis, Reduction, Surrogate

FE_SETTINGS = {"geometry": "sphere", "mesh": "coarse", "steps": 40, "solver": "auto",
               "wall_limit": 300.0}


def fe_forward(params: Mapping, depth, *, geometry: str = "sphere", mesh="coarse",
               steps: int = 40, solver: str = "auto", wall_limit: float = 300.0,
               cache: str | None = None, retry: tuple = (), tail_steps: int = 0) -> np.ndarray:
    """The FE forward model through the scene API of ``afmcell.fe.scenes`` (issue 4):
    ``SceneSpec(**params, depth=max(depth), steps=..., mesh=...)`` and ``simulate(spec)``;
    the curve (depths ``max(depth) k/steps``, and ``tail_steps`` more over the last 15 % of
    the depth: ``SceneSpec.tail_steps``) is continued through (0, 0) and interpolated
    monotonically (PCHIP) onto ``depth``. A run that stops early raises
    :class:`~afmcell.errors.ConvergenceError` (recorded as a failed table point).
    Module-level, so that a ``functools.partial`` of it pickles for process pools and Dask.

    ``cache``: a directory where each run's curve is kept under the hash of its scene (a
    long table build that is stopped or loses a point re-runs only what is missing; a failed
    run is cached with its reason and raised again). ``retry``: scene changes tried in order
    after a run that stops short (e.g. ``({"rezone_every": 5e-8}, {"mesh": "default"})``);
    the first that reaches the depth is used, the last failure is raised.
    """
    from scipy.interpolate import PchipInterpolator
    scenes = _fe_scenes()
    depth = np.asarray(depth, dtype=float)
    dmax = float(depth.max())
    fields = set(scenes.SceneSpec.__dataclass_fields__)
    phys = {k: float(v) for k, v in params.items() if k in fields and
            k not in ("geometry", "mesh", "solver", "depth", "steps", "wall_limit", "tail_steps")}
    tail = {"tail_steps": int(tail_steps)} if tail_steps else {}     # (only when asked for)
    spec = scenes.SceneSpec(**phys, geometry=geometry, depth=dmax, steps=int(steps), mesh=mesh,
                            solver=solver, wall_limit=float(wall_limit), **tail)
    attempts = [spec] + [spec.with_(**change) for change in retry]
    for k, attempt in enumerate(attempts):
        try:
            dd, ff = _cached_run(scenes, attempt, cache)
            break
        except ConvergenceError:
            if k == len(attempts) - 1:
                raise
    return PchipInterpolator(dd, ff)(depth)


def _spec_key(spec) -> str:
    """Hash of a scene (solver and limits left out), floats to 10 significant digits: the
    same table node computed on two axes (``10**linspace``) differs in the last bit."""
    import hashlib
    import json
    d = {k: (float(f"{v:.10g}") if isinstance(v, float) else v)
         for k, v in (spec.as_dict() if hasattr(spec, "as_dict") else spec).items()
         if k not in ("solver", "wall_limit", "cpu_limit", "extra")}
    if not d.get("tail_steps"):          # a scene without a tail keeps its key of before
        d.pop("tail_steps", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:24]


def _cached_run(scenes, spec, cache: str | None):
    """``(depth, force)`` of one FE run continued through (0, 0), from ``cache`` if there."""
    import os
    path = os.path.join(cache, _spec_key(spec) + ".npz") if cache else None
    if path and os.path.exists(path):
        with np.load(path, allow_pickle=False) as z:
            if str(z["status"]) != "ok":
                raise ConvergenceError(str(z["reason"]), reason=str(z["status"]))
            return np.array(z["depth"]), np.array(z["force"])
    res = scenes.simulate(spec, keep_u=False)
    dd = np.concatenate([[0.0], np.asarray(res.depth, dtype=float)])
    ff = np.concatenate([[0.0], np.asarray(res.force, dtype=float)])
    ok = res.status == "ok" and res.depth_reached >= spec.depth * (1 - 1e-9)
    reason = (f"FE run stopped at depth {res.depth_reached:.4g} m of {spec.depth:.4g} m: "
              f"{res.status}")
    if path:
        os.makedirs(cache, exist_ok=True)
        tmp = path + f".{os.getpid()}.tmp.npz"
        np.savez(tmp, depth=dd, force=ff, status="ok" if ok else str(res.status),
                 reason=reason, spec=str(spec.as_dict()))
        os.replace(tmp, path)
    if not ok:
        raise ConvergenceError(reason, reason=str(res.status))
    return dd, ff


def fe_capsule_depth(params: Mapping, force, *, depth_fraction: float = 0.99,
                     min_fraction: float = 0.5, mesh="coarse", steps: int = 60,
                     solver: str = "auto", wall_limit: float = 300.0) -> np.ndarray:
    """The capsule on a rigid base, inverted: depth [m] at which it carries ``force`` [N].

    The capsule stiffens without bound as it compacts against its dry state, so its depth
    as a function of force is the smooth way to tabulate it (the force as a function of
    depth has a near-pole there). Runs the flat scene (``t_e = 0``) to ``depth_fraction`` of
    ``t_c``, keeps the part it reached (at least ``min_fraction`` of ``t_c``, else a
    ``ConvergenceError``), and interpolates ``log d`` against ``log F``: a power law below the
    first increment, and beyond the last reached force the last log-log slope, capped at
    ``t_c`` (the table is only as good as the depth the run reached: it must reach compaction,
    where the capsule carries Stage III forces; a real FE run to 0.95 ``t_c`` carried only
    about 0.25 nN, docs/surrogate.md).
    """
    scenes = _fe_scenes()
    force = np.asarray(force, dtype=float)
    fields = set(scenes.SceneSpec.__dataclass_fields__)
    phys = {k: float(v) for k, v in params.items() if k in fields and
            k not in ("geometry", "mesh", "solver", "depth", "steps", "wall_limit", "t_e")}
    tc = float(phys["t_c"])
    spec = scenes.SceneSpec(**phys, t_e=0.0, geometry="flat", depth=depth_fraction * tc,
                            steps=int(steps), mesh=mesh, solver=solver,
                            wall_limit=float(wall_limit))
    res = scenes.simulate(spec, keep_u=False)
    d = np.asarray(res.depth, dtype=float)
    f = np.asarray(res.force, dtype=float)
    keep = (f > 0) & np.concatenate([[True], np.diff(f) > 0])
    d, f = d[keep], f[keep]
    if d.size < 3 or d[-1] < min_fraction * tc:
        raise ConvergenceError(f"capsule FE run reached {d[-1] if d.size else 0:.4g} m of "
                               f"{depth_fraction * tc:.4g} m: {res.status}",
                               reason=str(res.status))
    lf, ld = np.log(f), np.log(d)
    x = np.log(np.maximum(force, 1e-300))
    y = np.interp(x, lf, ld)
    lo, hi = x < lf[0], x > lf[-1]
    y[lo] = ld[0] + (ld[1] - ld[0]) / (lf[1] - lf[0]) * (x[lo] - lf[0])
    y[hi] = np.minimum(ld[-1] + (ld[-1] - ld[-2]) / (lf[-1] - lf[-2]) * (x[hi] - lf[-1]),
                       math.log(tc))               # never deeper than the layer itself
    return np.where(force > 0, np.exp(y), 0.0)


def _fe_scenes():
    try:        # (the module as imported, else import it: the film is read per evaluation)
        scenes = sys.modules.get("afmcell.fe.scenes") or importlib.import_module(
            "afmcell.fe.scenes")
    except ModuleNotFoundError:
        raise AfmcellError("the FE forward model is not available in this build "
                           "(afmcell.fe.scenes is missing)") from None
    if not (hasattr(scenes, "SceneSpec") and hasattr(scenes, "simulate")):
        raise AfmcellError("afmcell.fe.scenes has no SceneSpec/simulate; the FE plug-in "
                           "contract is described in docs/surrogate.md")
    return scenes



def fe_depth_axis() -> Axis:
    """Normalised depth ``u = d / t_c`` for the FE table: log-spaced over the soft start of
    Stage II (a power law there), then uniform steps of 0.015 through the Stage II -> III
    transition near ``u = 0.9-1`` (where the force turns up within a few % of ``t_c``)."""
    return Axis.graded("u", np.concatenate([np.geomspace(0.02, 0.6, 18),
                                            np.linspace(0.6, 1.5, 61)]), "log")



class CapsuleReduction(Reduction):
    """Stage II: the capsule on a (nearly) rigid envelope, by dimensional analysis.

    The gel's stress is ``kT/v_w`` times a function of the deformation, ``N v_w``, ``c0 v_w``,
    ``chi`` and ``|z0| C0 v_w`` (theory.md §2, fe_notes.md); with every length scaled by
    ``t_c``, ``F = (kT/v_w) t_c^2 phi(d/t_c; N v_w, c0 v_w, R_t/t_c, t_c/R)`` at fixed tip
    angle, ``chi``, ``z0 C0 v_w`` (base parameters). Exact for the capsule on a rigid base
    (``t_c/R`` drops out on the flat scene); the rigid-envelope assumption, and how weak the
    ``t_c/R`` dependence is, must be checked against full FE runs (docs/inversion.md).
    """

    name = "capsule"

    def __init__(self, *, curvature: bool = True):
        self.curvature = bool(curvature)
        super().__init__(("Nv", "cv", "rt", "tR") if curvature else ("Nv", "cv", "rt"),
                         depth_scale="t_c")

    def reduce(self, params: Mapping):
        vw, tc = float(params["v_w"]), float(params["t_c"])
        coords = {"Nv": float(params["N"]) * vw, "cv": float(params["c0"]) * vw,
                  "rt": float(params["R_t"]) / tc}
        if self.curvature:
            coords["tR"] = tc / float(params["R"])
        return coords, K_B * float(params["T"]) / vw * tc * tc, tc

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        out = dict(base)
        vw, tc = float(base["v_w"]), float(base["t_c"])
        out.update({"N": float(coords["Nv"]) / vw, "c0": float(coords["cv"]) / vw,
                    "R_t": float(coords["rt"]) * tc})
        if self.curvature:
            out["R"] = tc / float(coords["tR"])
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords), "depth_scale": "t_c",
                "force_scale": "kT/v_w * t_c^2", "curvature": self.curvature}


class CapsuleDepthReduction(CapsuleReduction):
    """:class:`CapsuleReduction` for the inverted table (:func:`fe_capsule_depth`): the
    table's abscissa is the force over ``(kT/v_w) t_c^2``, its value the depth over ``t_c``."""

    name = "capsule-depth"

    def reduce(self, params: Mapping):
        coords, fs, tc = super().reduce(params)
        return coords, tc, fs

    def settings(self) -> dict:
        return dict(super().settings(), name=self.name, abscissa="F / (kT/v_w t_c^2)",
                    value="d / t_c")


class CapsuleFilmReduction(Reduction):
    """Stage II at a fixed tip: the capsule on a rigid (very stiff) sphere, up to the film.

    As :class:`CapsuleReduction` (``F = (kT/v_w) t_c^2 phi``, coordinates ``N v_w``,
    ``c0 v_w`` and ``R_t/t_c``), with the depth scaled by ``t_c - h_f``: the depth at which the
    tip meets the envelope through the FE's capsule film ``h_f = min(4 nm, t_c/10)``
    (fe/scenes.py, the Stage II -> III onset of the FE). The cell radius is the base's
    (Table 1's 350 nm; 200 vs 800 nm moves the Stage II force by -3 / +2.5 % at the CaCl2
    cell, docs/inversion.md).
    """

    name = "capsule-film"

    def __init__(self):
        super().__init__(("Nv", "cv", "rt"), depth_scale="t_c - h_f")

    @staticmethod
    def film(t_c: float) -> float:
        return min(_fe_scenes().DEFAULT_FILM, 0.1 * t_c)

    def reduce(self, params: Mapping):
        vw, tc = float(params["v_w"]), float(params["t_c"])
        coords = {"Nv": float(params["N"]) * vw, "cv": float(params["c0"]) * vw,
                  "rt": float(params["R_t"]) / tc}
        return coords, K_B * float(params["T"]) / vw * tc * tc, tc - self.film(tc)

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        out = dict(base)
        vw = float(base["v_w"])
        out.update({"N": float(coords["Nv"]) / vw, "c0": float(coords["cv"]) / vw,
                    "t_c": float(base["R_t"]) / float(coords["rt"])})
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords), "depth_scale": "t_c - h_f",
                "film": "h_f = min(4 nm, t_c / 10)", "force_scale": "kT/v_w * t_c^2"}


def _shell():
    try:
        return importlib.import_module("afmcell.physics.shell")
    except ModuleNotFoundError:
        raise AfmcellError("the envelope reduction needs afmcell.physics.shell (Reissner / "
                           "Vella; branch fe), which this build does not have") from None


class EnvelopeReduction(Reduction):
    """Stage III: the pressurised envelope under the tip, by dimensional analysis.

    For an elastic shell (modulus ``E_e``, ``nu``) the force is ``E_e t_e^2`` times a function of
    ``d/t_e``, ``p/E_e``, ``t_e/R`` and ``R_t/t_e``; written with the thin-shell scales
    (physics/shell.py): ``F = k0 t_e phi(d/t_e; tau, t_e/R, R_t/t_e)``, ``k0`` Reissner's
    stiffness, ``tau = p R^2 / (4 sqrt(B Y))`` Vella's pressure. Exact for the envelope alone
    at fixed ``nu``; the capsule compressed between tip and envelope spreads the load, which
    this reduction leaves out (docs/inversion.md: the series composition to validate).
    """

    name = "envelope"

    def __init__(self):
        super().__init__(("tau", "tR", "rt"), depth_scale="t_e")

    def reduce(self, params: Mapping):
        sh = _shell()
        E, t, R, nu = (float(params[k]) for k in ("E_e", "t_e", "R", "nu"))
        tau = float(sh.vella_tau(float(params["p"]), E, t, R, nu))
        k0 = float(sh.reissner_stiffness(E, t, R, nu))
        return {"tau": tau, "tR": t / R, "rt": float(params["R_t"]) / t}, k0 * t, t

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        sh = _shell()
        out = dict(base)
        E, t, nu = float(base["E_e"]), float(base["t_e"]), float(base["nu"])
        R = t / float(coords["tR"])
        out.update({"R": R, "R_t": float(coords["rt"]) * t,
                    "p": float(coords["tau"]) / float(sh.vella_tau(1.0, E, t, R, nu))})
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords), "depth_scale": "t_e",
                "force_scale": "k0(E_e, t_e, R, nu) * t_e"}


def vella_stiffness_scalar(p: float, E: float, t: float, R: float, nu: float) -> float:
    """:func:`afmcell.physics.shell.vella_stiffness` for one point, in scalar arithmetic
    (``k0`` times :func:`~afmcell.physics.shell.vella_ratio_scalar`, the same stable form);
    a fit calls it once per forward evaluation."""
    if not (E > 0 and t > 0 and R > 0) or p < 0:
        raise ParameterError("vella stiffness needs E, t, R > 0 and p >= 0")
    k0 = 4.0 * E * t * t / (R * math.sqrt(3.0 * (1.0 - nu * nu)))
    tau = p * R * R / (4.0 * E * t * t / math.sqrt(12.0 * (1.0 - nu * nu)))
    return k0 * vella_ratio_scalar(tau)


class EnvelopeStrainReduction(Reduction):
    """Stage III at a fixed tip and envelope thickness: the envelope alone, in the membrane
    strain of turgor and the slenderness.

    For the neo-Hookean envelope (``E_e``, fixed ``nu``) under a fixed tip (``R_t``,
    half-angle) and fixed ``t_e``, dimensional analysis leaves
    ``F = k_V t_e phi(d/t_e; w, rho)`` with ``w = sqrt(s)``, ``s = p R / (E_e t_e)`` the
    membrane strain of turgor (a thin neo-Hookean sphere has no inflated equilibrium beyond
    about 0.48; the table's coordinate is its square root because deep in Stage III ``phi``
    rises steeply from ``s = 0``: a 11-node table uniform in ``s`` missed the FE by 5 % at
    ``s = 0.008``),
    ``rho = R / t_e`` and the force scale ``k_V t_e``, ``k_V`` Vella's thin-shell stiffness
    (physics/shell.py) of the same ``p, E_e, t_e, R``: ``phi`` is then of order 1 (the FE's
    thick-wall factor) and varies slowly, which keeps the table small. Exact for the
    envelope alone: ``E_e`` scales out (stress / E_e is a function of strain and p / E_e).
    ``R`` is the scene's (outer) cell radius.
    """

    name = "envelope-strain"

    def __init__(self):
        super().__init__(("w", "rho"), depth_scale="t_e")

    def reduce(self, params: Mapping):
        E, t, R, nu, p = (float(params[k]) for k in ("E_e", "t_e", "R", "nu", "p"))
        return ({"w": math.sqrt(p * R / (E * t)), "rho": R / t},
                vella_stiffness_scalar(p, E, t, R, nu) * t, t)

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        out = dict(base)
        E, t = float(base["E_e"]), float(base["t_e"])
        rho = float(coords["rho"])
        out.update({"R": rho * t, "p": float(coords["w"]) ** 2 * E / rho})
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords), "depth_scale": "t_e",
                "force_scale": "vella_stiffness(p, E_e, t_e, R, nu) * t_e",
                "w": "sqrt(p R / (E_e t_e))", "rho": "R / t_e"}


def series_force(f_soft: Callable, f_stiff: Callable, depth, *, soft_max: float | None = None,
                 stiff_max: float | None = None, n: int = 200) -> np.ndarray:
    """Force of two monotone responses in series, ``d = d_soft(F) + d_stiff(F)``.

    ``f_soft(d)``, ``f_stiff(d)`` give forces at depths; each is sampled on a geometric grid up
    to ``max(depth)`` or its own range (``soft_max``, ``stiff_max``: a table's deepest point),
    inverted, continued as a power law below its first sample and as rigid beyond its last
    (a capsule compressed to the end of its table, against its dry-state barrier, takes no
    more depth: the table must reach as deep as the capsule can be compressed), summed in
    depth at common forces and interpolated back (log-log). The Stage II (capsule) and Stage III
    (envelope) tables compose this way to first order; the composition is an approximation
    to be validated against full FE runs (docs/inversion.md).
    """
    depth = np.asarray(depth, dtype=float)
    dmax = float(depth.max())
    parts = []
    for f, lim in ((f_soft, soft_max), (f_stiff, stiff_max)):
        top = dmax if lim is None else min(dmax, float(lim))
        g = np.geomspace(top * 1e-4, top, n)
        F = np.asarray(f(g), dtype=float)
        if not (np.all(np.isfinite(F)) and F[0] > 0 and np.all(np.diff(F) > 0)):
            raise ConvergenceError("series composition needs positive, increasing responses",
                                   reason="non-monotone response")
        parts.append((np.log(g), np.log(F), top >= dmax * (1 - 1e-12)))
    reach = [lf[-1] for _, lf, full in parts if full]
    hi = min(reach) if reach else max(lf[-1] for _, lf, _ in parts)
    lF = np.linspace(min(lf[0] for _, lf, _ in parts), hi, n)
    d = sum(np.exp(_loglog(lF, lf, lg)) for lg, lf, _ in parts)
    out = np.zeros_like(depth)
    pos = depth > 0
    out[pos] = np.exp(np.interp(np.log(depth[pos]), np.log(d), lF, left=-np.inf, right=np.nan))
    if np.any(np.isnan(out)):
        raise ConvergenceError("series composition: a requested depth is beyond the sampled "
                               "force range", reason="out of range")
    return out


def check_envelope(Fe) -> np.ndarray:
    """The envelope table's forces on a depth grid: positive and increasing, or an error."""
    Fe = np.asarray(Fe, dtype=float)
    if not (np.all(np.isfinite(Fe)) and Fe[0] > 0 and np.all(np.diff(Fe) > 0)):
        raise ConvergenceError("the envelope table is not positive and increasing here",
                               reason="non-monotone response")
    return Fe


def force_from_series(depth, lF, d_tot, *, strict: bool = False, at=None) -> np.ndarray:
    """Invert a series composition ``d_tot(ln F)`` at ``depth`` (0 where depth <= 0).

    ``strict``: a depth beyond the sampled range is an error (else it is extrapolated flat);
    ``at``: ``(depth > 0, log(depth[depth > 0]))`` if known."""
    depth = np.asarray(depth, dtype=float)
    if (np.subtract(d_tot[1:], d_tot[:-1]) <= 0).any():       # np.diff(d_tot) <= 0
        raise ConvergenceError("series composition: depth not increasing with force",
                               reason="non-monotone response")
    out = np.zeros_like(depth)
    pos, ld = at if at is not None else (depth > 0, None)
    lo, hi = (-np.inf, np.nan) if strict else (None, None)
    out[pos] = np.exp(_interp(np.log(depth[pos]) if ld is None else ld, np.log(d_tot), lF,
                              lo, hi))
    if strict and np.any(np.isnan(out)):
        raise ConvergenceError("series composition: depth beyond the sampled range",
                               reason="out of range")
    return out


def _loglog(x, xp, yp):
    """``np.interp`` continued linearly beyond the low end (a power law in log-log) and held
    at the high end (beyond its last sample a part takes no more depth: rigid)."""
    y = np.interp(x, xp, yp)
    low = x < xp[0]
    if low.any():
        y[low] = yp[0] + (yp[1] - yp[0]) / (xp[1] - xp[0]) * (x[low] - xp[0])
    return y


try:        # np.interp's compiled core for float data (the same result, without its wrapper)
    from numpy._core.multiarray import interp as _interp
except ImportError:                                             # pragma: no cover
    def _interp(x, xp, fp, left=None, right=None):
        return np.interp(x, xp, fp, left, right)


def _loglog_at(x: float, xp, yp) -> float:
    """``_loglog`` at one point (the same number)."""
    if x < xp[0]:
        return float(yp[0] + (yp[1] - yp[0]) / (xp[1] - xp[0]) * (x - xp[0]))
    return float(np.interp(x, xp, yp))


def _loglog_asc(x, xp, yp):
    """:func:`_loglog` (the same numbers) for an ascending ``x`` (a log-force grid): the
    points below ``xp[0]`` are a leading slice."""
    if not (x[0] <= x[-1] and xp[0] == xp[0]):
        return _loglog(x, xp, yp)
    y = _interp(x, xp, yp)
    k = int(x.searchsorted(xp[0]))
    if k:
        y[:k] = yp[0] + (yp[1] - yp[0]) / (xp[1] - xp[0]) * (x[:k] - xp[0])
    return y


def _linspace(start: float, stop: float, ramp: np.ndarray) -> np.ndarray:
    """``np.linspace(start, stop, ramp.size)`` (the same numbers, without its wrapper) for
    finite ends; ``ramp`` is ``np.arange(n, dtype=float)``."""
    n = ramp.size
    step = (stop - start) / (n - 1) if n > 1 else 0.0
    if not (math.isfinite(start) and math.isfinite(stop) and step != 0.0 and n > 1):
        return np.linspace(start, stop, n)
    y = ramp * step
    y += start
    y[-1] = stop
    return y

#: the physical box of issue 6 (``p`` from 1 kPa: log axes cannot hold 0)
CELL_BOX = {"t_c": (50e-9, 600e-9, "lin"), "N": (1e22, 1e27, "log"), "p": (1e3, 5e5, "log"),
            "E_e": (5e6, 5e8, "log"), "R": (200e-9, 800e-9, "lin"),
            "c0": (1e-6 / 3e-29, 6.02214076e26, "log")}


class CompositeSurrogate:
    """The cell as a Stage II table (the capsule's depth at a force,
    :class:`CapsuleDepthReduction`) in series with a Stage III table (the envelope's force at
    a depth, :class:`EnvelopeReduction`): ``force(params, depth)`` with the
    same interface as :class:`~afmcell.fitting.surrogate.Surrogate` for the fit
    (``stage23.surrogate_model``) and for :func:`~afmcell.fitting.surrogate_store.check`."""

    def __init__(self, capsule: Surrogate, envelope: Surrogate, *, box: Mapping | None = None,
                 stages: Mapping | None = None, n: int = 200):
        self.capsule, self.envelope, self.n = capsule, envelope, int(n)
        base = dict(capsule.base_params)
        base.update(envelope.base_params)
        for key, src in (("t_c", capsule), ("t_e", envelope)):
            if key in src.base_params:
                base[key] = src.base_params[key]
        self.base_params = base
        self.cell_box = dict(box or CELL_BOX)
        self.stages = dict(stages or {"II": (0.0, 0.95), "III": (0.95, math.inf)})
        self.method = f"{capsule.method}+series"
        self.meta = {"composite": {"capsule": capsule.meta.get("sha256"),
                                   "envelope": envelope.meta.get("sha256")}}

    def force(self, params: Mapping, depth) -> np.ndarray:
        """``d = d_capsule(F) + d_envelope(F)``, solved for ``F`` on a log-force grid."""
        p = {**self.base_params, **params}
        depth = np.asarray(depth, dtype=float)
        dmax = float(depth.max())
        g = np.geomspace(dmax * 1e-4, dmax, self.n)          # envelope: F(d), inverted
        Fe = check_envelope(self.envelope.force(p, g))
        fs = self.capsule.reduction.reduce(p)[2]     # the capsule table abscissa scale: F_s
        F_lo = min(Fe[0], self.capsule.u_axis.lo * fs)
        lF = np.linspace(math.log(F_lo), math.log(Fe[-1]), self.n)
        F = np.exp(lF)
        d_env = np.exp(_loglog(lF, np.log(Fe), np.log(g)))
        d_cap = np.asarray(self.capsule.force(p, F), dtype=float)     # depth at force
        return force_from_series(depth, lF, d_env + d_cap, strict=True)

    def inside(self, params: Mapping) -> bool:
        p = {**self.base_params, **params}
        for sur in (self.capsule, self.envelope):
            try:
                sur.coords_t(sur.reduction.reduce(p)[0])
            except ParameterError:
                return False
        return True

    def random_params(self, n: int, seed, *, max_tries: int = 200) -> list:
        """``n`` physical points uniform in ``cell_box`` (transformed) inside both tables."""
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(n * max_tries):
            p = dict(self.base_params)
            for k, (lo, hi, scale) in self.cell_box.items():
                p[k] = 10 ** rng.uniform(math.log10(lo), math.log10(hi)) if scale == "log" \
                    else rng.uniform(lo, hi)
            if self.inside(p):
                out.append(p)
                if len(out) == n:
                    return out
        raise ParameterError(f"fewer than {n} points of the cell box lie inside both tables")

    def check_depths(self, params: Mapping, mode: str = "midpoints"):
        if mode not in ("midpoints", "nodes"):       # no run of its own to read outputs of
            raise ParameterError(f"check depths of the composed tables must be midpoints or "
                                 f"nodes, got {mode!r}")
        u = np.linspace(0.02, 1.4, 70)
        if mode == "midpoints":
            u = 0.5 * (u[1:] + u[:-1])
        return u * float(params["t_c"]), u
