"""A versioned surrogate of a force–depth response: a table over a parameter box.

The fit of Stages II/III needs hundreds of forward evaluations; the FE model takes seconds
each. A :class:`Surrogate` tabulates the response once and interpolates it in well under a
millisecond per curve. It is generic: the forward model is any callable

    forward(params: dict[str, float], depth: ndarray[m]) -> force: ndarray[N]

and the caller supplies a :class:`Reduction` (dimensional analysis) that maps the physical
parameters to a few dimensionless table coordinates ``z``, a force scale ``F_s`` and a depth
scale ``d_s``, such that ``force(params, d) = F_s * phi(d / d_s; z)``. The table holds
``phi`` on a grid of ``z`` (each axis uniform in its transform: ``log`` (base 10) or ``lin``)
times a grid of the normalised depth ``u = d / d_s``, stored as ``ln phi`` (``value="log"``,
for positive forces: interpolating in log-force keeps the relative error uniform over the
decades a force curve spans) or ``phi`` (``value="lin"``).

Interpolation: tensor-product Lagrange, ``linear`` (error O(h^2)) or ``cubic`` (4-point,
O(h^4)), applied to the parameter axes and then along ``u``. The cubic stencil of an interval
is its two nodes and one more on each side (clamped at the ends), so a node appended beyond
an axis's end changes the last interval. An axis with ``interp="cubic-left"`` takes the
interval's two nodes and the two below it instead: a value between two nodes then depends on
no node above the interval, and rows appended above an axis's end leave the table below them
bit-identical (the capsule table's ``N`` axis, whose top rows came last). Below the first
depth node the curve is continued as a power law (log-log linear) when both ``u`` and the value are log,
else linearly; beyond the last node it is continued linearly in force (Stage III is nearly
linear) and :attr:`Surrogate.last_extrapolated` says so. Parameters outside the box raise.

Building (:func:`build`) runs the forward model on every grid point on a local process
pool or, with ``scheduler=ADDRESS``, on a Dask cluster (imported lazily). Failed forward runs
(an :class:`~afmcell.errors.AfmcellError`) are recorded, never silently filled.
Storage, the registry of forward models, and :func:`~afmcell.fitting.surrogate_store.check`
(the error against fresh forward runs at held-out random points, per stage, and the
evaluation time) are in :mod:`afmcell.fitting.surrogate_store`.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..errors import AfmcellError, ConvergenceError, ParameterError
from ._lagrange import _stencil, _stencil_scalar

FORMAT = "afmcell.surrogate"
FORMAT_VERSION = 1
METHODS = {"linear": 1, "cubic": 3}
#: per-axis stencil rules of a cubic table: "" centred (clamped at the ends), "cubic-left"
#: the interval's upper node last
INTERPS = ("", "cubic-left")


# --------------------------------------------------------------------------- axes

@dataclass(frozen=True)
class Axis:
    """One table axis: ``n`` nodes between ``lo`` and ``hi``, uniform in ``log10`` or ``lin``
    unless ``points`` (the nodes in transformed coordinates, strictly increasing from
    ``t(lo)`` to ``t(hi)``) grade them, e.g. densely where a curve bends (:meth:`graded`).
    ``interp``: ``""`` (the surrogate's method) or ``"cubic-left"`` (a cubic table's stencil
    of an interval ends at the interval's upper node; see the module docstring)."""

    name: str
    lo: float
    hi: float
    n: int
    scale: str = "lin"
    points: tuple = ()
    interp: str = ""

    def __post_init__(self):
        if self.interp not in INTERPS:
            raise ParameterError(f"axis {self.name}: interp must be one of {sorted(INTERPS)}, "
                                 f"got {self.interp!r}")
        if self.scale not in ("lin", "log"):
            raise ParameterError(f"axis {self.name}: scale must be 'lin' or 'log', got {self.scale!r}")
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.hi > self.lo):
            raise ParameterError(f"axis {self.name}: need lo < hi, got [{self.lo!r}, {self.hi!r}]")
        if self.scale == "log" and self.lo <= 0:
            raise ParameterError(f"axis {self.name}: a log axis needs lo > 0, got {self.lo!r}")
        if int(self.n) < 2:
            raise ParameterError(f"axis {self.name}: needs at least 2 nodes, got {self.n!r}")
        if self.points:
            pts = np.asarray(self.points, dtype=float)
            if (pts.size != self.n or np.any(np.diff(pts) <= 0)
                    or not np.isclose(pts[0], self.t_lo, rtol=0, atol=1e-12 * max(1, abs(pts[0])))
                    or not np.isclose(pts[-1], self.t_hi, rtol=0, atol=1e-12 * max(1, abs(pts[-1])))):
                raise ParameterError(f"axis {self.name}: points must be {self.n} increasing "
                                     "transformed nodes from t(lo) to t(hi)")

    @classmethod
    def graded(cls, name: str, nodes, scale: str = "lin", interp: str = "") -> "Axis":
        """An axis through the given natural-unit ``nodes`` (sorted, distinct)."""
        nodes = np.unique(np.asarray(nodes, dtype=float))
        t = np.log10(nodes) if scale == "log" else nodes
        return cls(name, float(nodes[0]), float(nodes[-1]), int(nodes.size), scale,
                   tuple(float(x) for x in t), interp)

    def shift(self, order: int) -> int:
        """Nodes of an ``order`` stencil below the cell holding the point: ``order // 2``
        centred; ``order - 1`` for ``cubic-left`` (the cell's upper node closes the stencil)."""
        return order - 1 if (self.interp == "cubic-left" and order == 3) else order // 2

    @property
    def uniform(self) -> bool:
        return not self.points

    def t(self, v):
        """Transformed coordinate (log10 or identity)."""
        v = np.asarray(v, dtype=float)
        return np.log10(v) if self.scale == "log" else v

    def inv(self, t):
        t = np.asarray(t, dtype=float)
        return 10.0 ** t if self.scale == "log" else t

    def _cached(self, key, make):
        """A derived constant of the (frozen) axis, computed once."""
        out = self.__dict__.get(key)
        if out is None:
            out = make()
            object.__setattr__(self, key, out)
        return out

    @property
    def t_lo(self) -> float:
        return self._cached("_t_lo", lambda: float(self.t(self.lo)))

    @property
    def t_hi(self) -> float:
        return self._cached("_t_hi", lambda: float(self.t(self.hi)))

    @property
    def h(self) -> float:
        return self._cached("_h", lambda: (self.t_hi - self.t_lo) / (self.n - 1))

    def _nodes_list(self) -> list:
        cache = self.__dict__.get("_nodes_cache")
        if cache is None:
            cache = [float(x) for x in self.nodes_t()]
            object.__setattr__(self, "_nodes_cache", cache)
        return cache

    def _denominators(self, s: int) -> np.ndarray:
        """``prod_{m != j} (x_j - x_m)`` of the ``s``-point stencils starting at each node."""
        key = f"_den{s}"
        den = self.__dict__.get(key)
        if den is None:
            x = self.nodes_t()
            st = np.arange(self.n - s + 1)[:, None] + np.arange(s)[None, :]
            xs = x[st]
            diff = xs[:, :, None] - xs[:, None, :]
            diff[:, np.arange(s), np.arange(s)] = 1.0
            den = diff.prod(axis=2)
            object.__setattr__(self, key, den)
        return den

    def nodes_t(self) -> np.ndarray:
        if self.points:
            return np.asarray(self.points, dtype=float)
        return np.linspace(self.t_lo, self.t_hi, int(self.n))

    def nodes(self) -> np.ndarray:
        out = self.inv(self.nodes_t())
        out[0], out[-1] = self.lo, self.hi       # exact ends despite log round-off
        return out

    def refined(self, factor: int = 2) -> "Axis":
        """The same axis with each interval split into ``factor`` (nested nodes)."""
        if self.points:
            t = self.nodes_t()
            fr = np.arange(int(factor)) / int(factor)
            pts = np.concatenate([(t[:-1, None] + fr[None, :] * np.diff(t)[:, None]).ravel(),
                                  t[-1:]])
            return Axis(self.name, self.lo, self.hi, pts.size, self.scale, tuple(map(float, pts)),
                        self.interp)
        return Axis(self.name, self.lo, self.hi, (self.n - 1) * int(factor) + 1, self.scale,
                    interp=self.interp)

    def to_dict(self) -> dict:
        d = {"name": self.name, "lo": self.lo, "hi": self.hi, "n": int(self.n),
             "scale": self.scale}
        if self.points:
            d["points"] = list(self.points)
        if self.interp:
            d["interp"] = self.interp
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "Axis":
        return cls(str(d["name"]), float(d["lo"]), float(d["hi"]), int(d["n"]), str(d["scale"]),
                   tuple(float(x) for x in d.get("points", ())), str(d.get("interp", "")))


# --------------------------------------------------------------------------- reduction

class Reduction:
    """Dimensional analysis hook; this base class is the identity reduction.

    ``reduce(params) -> (coords, force_scale, depth_scale)`` must accept scalar values;
    ``expand(coords, base)`` returns physical parameters that realise ``coords`` (the
    non-table parameters taken from ``base``). A subclass overrides both, plus ``name``
    and :meth:`settings` (recorded in the table's metadata).
    The identity uses the table coordinates as physical parameters, a constant force
    scale and a depth scale that is a constant or the value of one parameter (``"t_c"``).
    """

    name = "identity"

    def __init__(self, coords, *, depth_scale: float | str = 1.0, force_scale: float = 1.0):
        self.coords = tuple(coords)
        self.depth_scale = depth_scale
        self.force_scale = float(force_scale)

    def reduce(self, params: Mapping):
        missing = [c for c in self.coords if c not in params]
        if missing:
            raise ParameterError(f"parameters missing for the surrogate: {', '.join(missing)}")
        ds = params[self.depth_scale] if isinstance(self.depth_scale, str) else self.depth_scale
        return {c: float(params[c]) for c in self.coords}, self.force_scale, float(ds)

    def expand(self, coords: Mapping, base: Mapping) -> dict:
        out = dict(base)
        out.update({c: float(coords[c]) for c in self.coords})
        return out

    def settings(self) -> dict:
        return {"name": self.name, "coords": list(self.coords),
                "depth_scale": self.depth_scale, "force_scale": self.force_scale}


# --------------------------------------------------------------------------- interpolation
# (the stencils: afmcell/fitting/_lagrange.py)


# --------------------------------------------------------------------------- the surrogate

class _Memo:
    """The last ``size`` results of a function of a hashable key (first in, first out)."""

    def __init__(self, size: int = 8):
        self.size, self._d = size, {}

    def get(self, key, compute):
        out = self._d.get(key)
        if out is None:
            out = self._d[key] = compute()
            if len(self._d) > self.size:
                self._d.pop(next(iter(self._d)))
        return out


@dataclass
class Surrogate:
    """A tabulated force–depth response; see the module docstring."""

    axes: tuple
    u_axis: Axis
    table: np.ndarray                  # shape (*[a.n for a in axes], u_axis.n): ln(phi) or phi
    reduction: Reduction
    base_params: dict = field(default_factory=dict)
    value: str = "log"
    method: str = "cubic"
    stages: dict = field(default_factory=dict)     # name -> (u_lo, u_hi)
    meta: dict = field(default_factory=dict)
    last_extrapolated: bool = False

    def __post_init__(self):
        self.axes = tuple(self.axes)
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {sorted(METHODS)}, got {self.method!r}")
        order = METHODS[self.method]
        for a in (*self.axes, self.u_axis):
            if a.n < order + 1:
                raise ParameterError(f"axis {a.name}: {self.method} needs >= {order + 1} nodes")
        shape = tuple(a.n for a in self.axes) + (self.u_axis.n,)
        if self.table.shape != shape:
            raise ParameterError(f"table shape {self.table.shape} does not match the axes {shape}")
        self._flat = np.ascontiguousarray(self.table.reshape(-1, self.u_axis.n))
        self._strides = np.array([int(np.prod(shape[i + 1:-1])) for i in range(len(self.axes))],
                                 dtype=np.int64)
        self._u_nodes_t = self.u_axis.nodes_t()
        offs = np.zeros(1, dtype=np.int64)
        for st in self._strides:
            offs = (offs[:, None] + np.arange(order + 1)[None, :] * st).ravel()
        self._offsets = offs

    @property
    def order(self) -> int:
        return METHODS[self.method]

    @property
    def u_nodes(self) -> np.ndarray:
        return self.u_axis.nodes()

    def _u_nodes_ro(self) -> np.ndarray:
        """:attr:`u_nodes`, computed once (not to be written to)."""
        return self.u_axis._cached("_nodes_nat", self.u_axis.nodes)

    def with_method(self, method: str) -> "Surrogate":
        return Surrogate(self.axes, self.u_axis, self.table, self.reduction, dict(self.base_params),
                         self.value, method, dict(self.stages), dict(self.meta))

    # -- coordinates
    def coords_t(self, coords: Mapping, *, strict: bool = True) -> np.ndarray:
        """Transformed table coordinates of one point; raise if outside the box."""
        t = np.empty(len(self.axes))
        for i, a in enumerate(self.axes):
            v = float(coords[a.name])
            tol = 1e-9 * max(abs(a.lo), abs(a.hi))
            if strict and not (a.lo - tol <= v <= a.hi + tol):
                raise ParameterError(f"{a.name} = {v:g} is outside the surrogate box "
                                     f"[{a.lo:g}, {a.hi:g}]")
            v = min(max(v, a.lo), a.hi)
            t[i] = float(np.log10(v)) if a.scale == "log" else v        # a.t(v)
        return t

    def reduced_curves(self, T) -> np.ndarray:
        """Tabulated value (ln phi or phi) on the ``u`` nodes at transformed points ``T (m, k)``."""
        T = np.atleast_2d(np.asarray(T, dtype=float))
        m, k = T.shape
        if k != len(self.axes):
            raise ParameterError(f"expected {len(self.axes)} coordinates, got {k}")
        if m == 1:          # one curve: the fit's hot path; the stencil's leading axes kept
            memo, ts = self.__dict__.setdefault("_memo_w", _Memo(32)), tuple(map(float, T[0]))
            base, w = 0, np.ones(1)
            for i, a in enumerate(self.axes):
                def stencil(i=i, a=a, base=base, w=w):
                    i0, wi = _stencil_scalar(ts[i], a, self.order)
                    return base + i0 * int(self._strides[i]), np.multiply.outer(w, wi).ravel()
                hit = memo.get(ts[:i + 1], stencil)
                base, w = hit
            return (w @ self._flat[base + self._offsets])[None, :]
        flat = np.zeros((m, 1), dtype=np.int64)
        wts = np.ones((m, 1))
        for i, a in enumerate(self.axes):
            idx, w = _stencil(T[:, i], a, self.order)
            flat = (flat[:, :, None] + idx[:, None, :] * self._strides[i]).reshape(m, -1)
            wts = (wts[:, :, None] * w[:, None, :]).reshape(m, -1)
        out = np.empty((m, self.u_axis.n))
        step = max(1, 200_000 // (flat.shape[1] * self.u_axis.n))
        for s in range(0, m, step):
            out[s:s + step] = np.einsum("ms,msu->mu", wts[s:s + step], self._flat[flat[s:s + step]])
        return out

    def _phi_nodes(self, params: Mapping):
        """The table's curve on the ``u`` nodes (kept for the last few coordinates: a fit's
        step in a parameter the reduction does not read repeats them), its scales."""
        coords, fs, ds = self.reduction.reduce(params)
        def curve():
            v = self.reduced_curves(self.coords_t(coords)[None, :])[0]
            v.flags.writeable = False
            return v
        memo = self.__dict__.setdefault("_memo_v", _Memo(8))
        return memo.get(tuple(coords.values()), curve), fs, ds

    def curve(self, params: Mapping):
        """Depth [m] and force [N] on the table's depth nodes for ``params``."""
        v, fs, ds = self._phi_nodes(params)
        phi = np.exp(v) if self.value == "log" else v
        return self.u_nodes * ds, fs * phi

    def force(self, params: Mapping, depth) -> np.ndarray:
        """Force [N] at depths ``depth`` [m] (0 where ``depth <= 0``). For an inverted table
        (``CapsuleDepthReduction``: the capsule's depth at a force) the roles swap: the
        argument is a force and the result a depth."""
        v, fs, ds = self._phi_nodes(params)
        depth = np.asarray(depth, dtype=float)
        u, inside, idx, w, below, lb, above, ua, zero = self._at_depths(depth, ds)
        out = np.zeros_like(u)
        a = self.u_axis
        tn = self._u_nodes_t
        if idx is not None:
            out[inside] = np.einsum("qs,...qs->...q", w, v[..., idx])     # Lagrange in u
        if below is not None:
            if a.scale == "log" and self.value == "log":     # power law through the first 2 nodes
                slope = (v[1] - v[0]) / (tn[1] - tn[0])
                out[below] = v[0] + slope * lb
            else:
                phi0, phi1 = (np.exp(v[:2]) if self.value == "log" else v[:2])
                u0, u1 = self._u_nodes_ro()[:2]
                lin = phi0 + (phi1 - phi0) / (u1 - u0) * (u[below] - u0)
                out[below] = np.log(np.maximum(lin, 1e-300)) if self.value == "log" else lin
        phi = np.exp(out) if self.value == "log" else out
        phi[zero] = 0.0
        self.last_extrapolated = above is not None or below is not None
        if above is not None:                               # linear in force beyond the table
            un = self._u_nodes_ro()
            p1, p2 = (np.exp(v[-2:]) if self.value == "log" else v[-2:])
            phi[above] = p2 + (p2 - p1) / (un[-1] - un[-2]) * ua
        return fs * phi

    def _at_depths(self, depth: np.ndarray, ds: float) -> tuple:
        """What :meth:`force` needs of ``u = depth / ds`` alone (masks, stencil, the
        extrapolations' abscissae), kept for the last few ``(ds, depth)`` of a fit."""
        def make():
            a, u = self.u_axis, depth / ds
            inside, below, above = (u >= a.lo) & (u <= a.hi), (u > 0) & (u < a.lo), u > a.hi
            idx, w = _stencil(a.t(u[inside]), a, self.order) if inside.any() else (None, None)
            lb = np.log10(u[below]) - self._u_nodes_t[0] if below.any() else None
            ua = u[above] - self._u_nodes_ro()[-1] if above.any() else None
            return (u, inside, idx, w, below if lb is not None else None, lb,
                    above if ua is not None else None, ua, u <= 0)
        memo = self.__dict__.setdefault("_memo_at", _Memo(8))
        return memo.get((ds, depth.shape, depth.tobytes()), make)

    def box(self) -> dict:
        return {a.name: (a.lo, a.hi, a.scale) for a in self.axes}

    def random_params(self, n: int, seed, ranges: Mapping | None = None) -> list:
        """Physical parameters of :meth:`random_coords` (held-out points for ``check``)."""
        return [self.reduction.expand(z, self.base_params)
                for z in self.random_coords(n, seed, ranges)]

    def check_depths(self, params: Mapping, mode: str = "midpoints"):
        """Depths [m] and normalised depths to check ``params`` at: the depth nodes
        (``"nodes"``), the midpoints between them (``"midpoints"``: the depth interpolation is
        included), or (``"outputs"``, an FE table) the output depths of an FE run to the
        deepest midpoint (the forward settings' ``steps`` and ``tail_steps``), so that the
        reference is the run's own output, not an interpolation between its steps."""
        if mode not in ("midpoints", "nodes", "outputs"):
            raise ParameterError(f"check depths must be midpoints, nodes or outputs, got {mode!r}")
        un = self.u_axis.nodes_t()
        mid = 0.5 * (un[1:] + un[:-1])
        if mode == "outputs":
            fs = self.meta.get("forward_settings") or {}
            if "steps" not in fs:
                raise ParameterError("check depths 'outputs' need an FE table (its forward "
                                     "settings name the run's steps)")
            from ..fe.steps import output_fractions
            u = float(self.u_axis.inv(mid[-1])) * output_fractions(fs["steps"],
                                                                    fs.get("tail_steps", 0))
        else:
            u = self.u_axis.inv(mid if mode == "midpoints" else un)
        return u * self.reduction.reduce(params)[2], u

    def random_coords(self, n: int, seed, ranges: Mapping | None = None) -> list:
        """``n`` points uniform in the transformed box (held-out points for :func:`check`);
        ``ranges`` (``{axis: (lo, hi)}``, table coordinates) narrows axes to a part of it."""
        ranges = dict(ranges or {})
        unknown = sorted(set(ranges) - {a.name for a in self.axes})
        if unknown:
            raise ParameterError(f"no table axis {', '.join(unknown)}; axes: "
                                 f"{', '.join(a.name for a in self.axes)}")
        lims = []
        for a in self.axes:
            lo, hi = ranges.get(a.name, (a.lo, a.hi))
            tol = 1e-9 * max(abs(a.lo), abs(a.hi))
            if not a.lo - tol <= lo < hi <= a.hi + tol:
                raise ParameterError(f"range {a.name} {lo:g}..{hi:g} is not inside the "
                                     f"table's {a.lo:g}..{a.hi:g}")
            lims.append((float(a.t(max(lo, a.lo))), float(a.t(min(hi, a.hi)))))
        rng = np.random.default_rng(seed)
        T = np.column_stack([rng.uniform(lo, hi, n) for lo, hi in lims])
        return [{a.name: float(a.inv(T[j, i])) for i, a in enumerate(self.axes)} for j in range(n)]


# --------------------------------------------------------------------------- building

def _evaluate_points(points, *, forward, reduction, base, u_nodes, value):
    """Run the forward model on a chunk of table points; failures become NaN rows + reasons."""
    rows, errors = [], []
    for z in points:
        try:
            params = reduction.expand(z, base)
            _, fs, ds = reduction.reduce(params)
            f = np.asarray(forward(params, u_nodes * ds), dtype=float)
            phi = f / fs
            if f.shape != u_nodes.shape or not np.all(np.isfinite(phi)):
                raise ConvergenceError("forward model returned non-finite or mis-shaped forces")
            if value == "log":
                if np.any(phi <= 0):
                    raise ConvergenceError("forward model returned a force <= 0 on a log table")
                phi = np.log(phi)
            rows.append(phi)
        except AfmcellError as err:
            rows.append(np.full(u_nodes.shape, np.nan))
            errors.append({"coords": dict(z), "reason": str(err)})
    return np.array(rows).reshape(len(points), u_nodes.size), errors


def map_chunks(func: Callable, chunks: list, *, workers: int = 1, scheduler: str | None = None,
               progress: Callable | None = None) -> list:
    """``[func(c) for c in chunks]`` serially, on a process pool, or on a Dask cluster."""
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise AfmcellError("--scheduler needs dask.distributed: pip install 'afmcell[dask]'") from None
        try:
            client = Client(scheduler, timeout=30)
        except OSError as err:
            raise AfmcellError(f"cannot connect to the Dask scheduler {scheduler}: {err}") from None
        try:
            futures = client.map(func, chunks, pure=False)
            out = []
            for i, fut in enumerate(futures):
                out.append(fut.result())
                if progress:
                    progress(i + 1, len(chunks))
            return out
        finally:
            client.close()
    if workers is None or workers <= 1 or len(chunks) <= 1:
        out = []
        for i, c in enumerate(chunks):
            out.append(func(c))
            if progress:
                progress(i + 1, len(chunks))
        return out
    from concurrent.futures import ProcessPoolExecutor

    from ..fe.threads import single_threaded
    out = []
    with ProcessPoolExecutor(max_workers=int(workers), initializer=single_threaded) as ex:
        for i, r in enumerate(ex.map(func, chunks)):
            out.append(r)
            if progress:
                progress(i + 1, len(chunks))
    return out


def build(forward: Callable, axes, u_axis: Axis, *, reduction: Reduction | None = None,
          base_params: Mapping | None = None, value: str = "log", method: str = "cubic",
          stages: Mapping | None = None, forward_name: str = "custom",
          forward_settings: Mapping | None = None, workers: int = 1,
          scheduler: str | None = None, chunk_size: int | None = None,
          max_failed_fraction: float = 0.0, progress: Callable | None = None) -> Surrogate:
    """Tabulate ``forward`` over the box ``axes`` x ``u_axis``; see the module docstring.

    ``forward`` must be picklable (a module-level function or a ``functools.partial`` of one)
    for ``workers > 1`` or a Dask ``scheduler``. More than ``max_failed_fraction`` failed
    points raise :class:`ConvergenceError` naming the first failure.
    """
    from .. import __version__
    axes = tuple(axes)
    reduction = reduction or Reduction([a.name for a in axes])
    if [a.name for a in axes] != list(reduction.coords):
        raise ParameterError(f"axes {[a.name for a in axes]} do not match the reduction's "
                             f"coordinates {list(reduction.coords)}")
    if value not in ("log", "lin"):
        raise ParameterError(f"value must be 'log' or 'lin', got {value!r}")
    base = dict(base_params or {})
    grids = [a.nodes() for a in axes]
    points = [dict(zip([a.name for a in axes], map(float, combo))) for combo in itertools.product(*grids)]
    u_nodes = u_axis.nodes()
    nchunk = chunk_size or max(1, math.ceil(len(points) / max(1, 4 * (workers or 1))))
    chunks = [points[i:i + nchunk] for i in range(0, len(points), nchunk)]
    func = functools.partial(_evaluate_points, forward=forward, reduction=reduction, base=base,
                             u_nodes=u_nodes, value=value)
    t0 = time.perf_counter()
    results = map_chunks(func, chunks, workers=workers, scheduler=scheduler, progress=progress)
    wall = time.perf_counter() - t0
    rows = np.concatenate([r[0] for r in results], axis=0)
    errors = [e for r in results for e in r[1]]
    if len(errors) > max_failed_fraction * len(points):
        raise ConvergenceError(f"{len(errors)} of {len(points)} forward runs failed while building "
                               f"the surrogate; first: {errors[0]['reason']} at {errors[0]['coords']}",
                               reason="forward failures")
    table = rows.reshape(tuple(a.n for a in axes) + (u_axis.n,))
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "afmcell_version": __version__,
            "forward": forward_name, "forward_settings": dict(forward_settings or {}),
            "reduction": reduction.settings(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "build": {"n_points": len(points), "n_failed": len(errors), "failures": errors[:20],
                      "wall_time_s": wall, "workers": int(workers or 1), "scheduler": scheduler}}
    return Surrogate(axes, u_axis, table, reduction, base, value, method,
                     dict(stages or {"all": (u_axis.lo, u_axis.hi)}), meta)
