"""The Stage II/III forward model of ``afmcell fit``: the capsule in series with the envelope.

Both halves are tables of the FE model (issue 4), shipped as package data and hash-checked
on load:

- **Stage II** (``fe-capsule-t1``, ``afmcell/data/capsule_fe_t1.npz``,
  :class:`~afmcell.fitting.surrogate_cell.CapsuleFilmReduction`): the capsule on a rigid
  sphere (sphere FE scene, envelope at 100 GPa, no turgor), force over ``(kT/v_w) t_c^2`` in
  ``N v_w``, ``c0 v_w``, ``R_t/t_c`` and the depth over ``t_c - h_f``, up to the depth where
  the tip meets the envelope through the FE's capsule film ``h_f`` (fe/scenes.py).
- **Stage III** (``fe-envelope-t1``, ``afmcell/data/envelope_fe_t1.npz``,
  :class:`~afmcell.fitting.surrogate_cell.EnvelopeStrainReduction`): the envelope alone
  (sphere FE scene, ``t_c = 0``) at Table 1's tip and envelope thickness, force over Vella's
  stiffness times ``t_e`` in ``s = p R/(E_e t_e)``, ``rho = R/t_e`` and ``d/t_e``.

The two act in series, ``d = d_capsule(F) + d_envelope(F)``, the capsule taking no more depth
than ``t_c - h_f`` (docs/inversion.md: the composition against full capsule-on-envelope FE
runs); :class:`CellModel` is a ``model(params, depth) -> force`` callable for
:func:`~afmcell.fitting.stage23.fit_stage23`.

**The capsule as part of the wall** (``coupling=True``, docs/highn_coupling.md). The envelope
table is the bare envelope under the tip; a stiff, thick capsule bonded on it bends with it,
so the wall deflects less at the same force. With the two-layer plate's bending and stretching
stiffness ``B``, ``Y`` (capsule: the free gel's small-strain ``E_c``, ``nu_c``) and Vella's
point-load stiffness of the pressurised sphere
(:func:`~afmcell.physics.composite_wall.wall_stiffening`):

- Stage II (the capsule not yet compacted, ``F <= F_c``, ``F_c`` the capsule table's force at
  its last node): the wall is ``K_II = k(B, Y)/k(B_e, Y_e)`` times stiffer than the bare
  envelope, ``d_envelope(F) = w(F/K_II)``, ``w(F)`` the envelope table's deflection [m];
- beyond (``F > F_c``): the capsule is compacted under the tip and missing within the tip's
  contact radius ``a`` at the capsule's compacted depth; the force increments load a wall
  whose capsule bends only outside ``a`` (``K_III``, the share of Reissner's bending energy
  outside ``a``): ``d_envelope(F) = w(F_c/K_II) + w(F/K_III) - w(F_c/K_III)``.

The coupling fits no constant; ``coupling=False`` gives the plain series (``K_II = K_III = 1``,
no Stage III correction).

**Stage III under the compacted capsule** (measured, :data:`STAGE3_DELAY`): in the full FE the
compacted capsule under the tip yields a further 0.67 nm, fading over ``L`` of the envelope's
deflection, ``L`` 8.5 nm at ``t_c`` = 200 nm, growing as ``t_c^0.41`` and shrinking fast where
``K_III`` stiffens the wall (:func:`stage3_decay`); the composition carries it
(``stage3=(0, 0)`` leaves it out).
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from typing import Mapping

import numpy as np

from ..errors import ParameterError
from ..fe.scenes import contact_radius
from ..physics.composite_wall import gel_layer_moduli, wall_stiffening
from .surrogate import _Memo
from .surrogate_cell import (_linspace, _loglog, _loglog_asc, _loglog_at, check_envelope,
                             force_from_series)

CAPSULE_LABEL = "capsule: FE table (capsule on a rigid sphere, fe-capsule-t1)"
ENVELOPE_TABLE = "envelope_fe_t1.npz"
ENVELOPE_FORWARD = "fe-envelope-t1"
CAPSULE_TABLE = "capsule_fe_t1.npz"
#: the capsule's thinning by turgor (measured, docs/inversion.md): on 90 full capsule-on-envelope
#: FE runs the two tables in series put the II -> III onset later than the FE by
#: 0.206 t_c s + 0.38 nm (s = p R/(E_e t_e), rms 0.46 nm about it); the cell model removes it
THIN_S, THIN_0 = 0.206, 0.38e-9
#: the capsule table's systematic force error in the composed cell model, as a relative scale
#: of its force: the rms over the 81 stored full capsule-on-envelope FE runs (tests/data,
#: sample_curves) of each run's signed median Stage II error where the force exceeds 5 pN
#: (1.08 % with the session-9 table, 1.40 % before; docs/inversion_history.md sessions 8
#: and 9).
#: The fit marginalises the scale with this prior (stage23 ``systematic``), so that N and t_c
#: carry it instead of reading it as information.
CAPSULE_SCALE_ERROR = 0.011
#: and the tilt of that error along the capsule's depth: the rms over the 41 stored runs at
#: N >= 1e24 m^-3 (where Stage II stands above the noise) of the slope b of each run's signed
#: Stage II error against ln(d/d_III), d_III the run's Stage III onset (1.97 % per e-fold
#: with the session-9 table, 1.78 % before; docs/inversion_history.md sessions 8 and 9); the fit
#: marginalises ``capsule_tilt`` with it, the shape error a force scale cannot carry (it moves
#: t_c where the contact is not resolved)
CAPSULE_TILT_ERROR = 0.020
CAPSULE_FORWARD = "fe-capsule-t1"
#: the full FE's Stage III against the composition's, beyond the capsule's compaction
#: (docs/inversion.md, "Stage III under the compacted capsule", sessions 12 and 13): the
#: compacted capsule under the tip yields a little more, ``delta``, which fades as the envelope
#: deflects, over ``L``: the compacted capsule takes ``delta (1 - F_c/F) exp(-(w - w_c)/L)``
#: more depth (``w`` the envelope's deflection, ``w_c`` at the compaction), with
#: ``L = STAGE3_DECAY (t_c/200 nm)^STAGE3_DECAY_TC exp(-(K_III - 1)/STAGE3_DECAY_K3)``
#: (:func:`stage3_decay`). Per run (session 13: ``delta`` and ``L`` fitted to each of the
#: 131 stored full FE runs) ``delta`` is 0.72 nm (sd 0.13 nm) and ``ln L`` scatters by 0.43;
#: ``L`` correlates with ``K_III - 1`` (the capsule bending with the wall outside the tip) and
#: ``t_c``, which take that scatter to 0.28 (nothing else in the run's parameters, ``N``,
#: the strain, ``E_e``, ``R``, ``p``, the gel's ``E_c``, lowers it further). The four constants
#: are one relative least-squares fit over the 50 box-1 runs (tests/data/fe_box_runs.npz, from
#: the II -> III onset + 1 nm); the sample-curve, high-N, soft and dense runs are held out.
#: The bare-envelope FE is matched by the composition to 0.03 % in slope (session 11): this
#: is the capsule, not the envelope.
STAGE3_DELAY, STAGE3_DECAY = 0.67e-9, 8.5e-9
STAGE3_DECAY_TC, STAGE3_DECAY_K3 = 0.41, 0.0064
STAGE3_TC_REF = 200e-9


def stage3_decay(t_c: float, k3: float, decay: float = STAGE3_DECAY) -> float:
    """``L`` [m] of the Stage III correction (:data:`STAGE3_DELAY`) for a capsule ``t_c`` [m]
    on a wall of ``K_III`` (``decay``: ``L`` at ``t_c`` = 200 nm and ``K_III`` = 1)."""
    return decay * (float(t_c) / STAGE3_TC_REF) ** STAGE3_DECAY_TC * math.exp(
        -(float(k3) - 1.0) / STAGE3_DECAY_K3)


#: the parameters the capsule table is read at (CapsuleFilmReduction.reduce)
_CAPSULE_KEYS = ("N", "c0", "R_t", "t_c", "v_w", "T")


def envelope_table_path():
    return resources.files("afmcell").joinpath("data", ENVELOPE_TABLE)


def capsule_table_path():
    return resources.files("afmcell").joinpath("data", CAPSULE_TABLE)


def _load(path_fn, forward: str, settings: dict, method: str):
    from .surrogate_store import load
    expect = dict(settings, interpolation="pchip through (0, 0)")
    with resources.as_file(path_fn()) as path:
        return load(path, expect_forward=forward, expect_settings=expect, method=method)


@functools.lru_cache(maxsize=2)
def load_envelope_table(method: str = "cubic"):
    """The shipped Stage III table (hash and forward settings verified)."""
    from .surrogate_store import ENVELOPE_T1_SETTINGS
    return _load(envelope_table_path, ENVELOPE_FORWARD, ENVELOPE_T1_SETTINGS, method)


@functools.lru_cache(maxsize=2)
def load_capsule_table(method: str = "cubic"):
    """The shipped Stage II table (hash and forward settings verified)."""
    from .surrogate_store import CAPSULE_T1_SETTINGS
    return _load(capsule_table_path, CAPSULE_FORWARD, CAPSULE_T1_SETTINGS, method)


def turgor_strain(p: Mapping) -> float:
    """The envelope's turgor strain ``s = p R / (E_e t_e)`` of a parameter set (0 without
    ``p``): the envelope table's coordinate, the capsule thinning's, and the validated range's
    (fitting/_validity.S_VALID)."""
    return (float(p.get("p", 0.0)) * float(p.get("R", 0.0))
            / (float(p.get("E_e", 1.0)) * float(p.get("t_e", 1.0))))


class CellModel:
    """``model(params, depth) -> force`` [N]: the FE capsule table in series with the FE
    envelope table.

    ``params`` holds ``t_c``, ``N``, ``p``, ``E_e`` and ``R`` (others from the tables' base
    parameters: ``t_e``, ``nu``, ``v_w``, ``T``, the gel constants); ``c0`` the bath,
    ``R_t``/``half_angle`` the tip of the curve. Both tables are for a 15 deg half-angle; the
    capsule table scales exactly with ``R_t/t_c``, the envelope table is for Table 1's tip
    (recorded in :meth:`describe`). ``coupling``: the envelope's share stiffened by the
    capsule bonded on it (``K_II``, ``K_III``, module docstring; measured against the stored
    full FE runs in docs/highn_coupling.md), else the plain series. ``stage3``: ``(delta, L0)``
    of the Stage III correction (``L0``: ``L`` at ``t_c`` = 200 nm, ``K_III`` = 1,
    :func:`stage3_decay`), default :data:`STAGE3_DELAY`, :data:`STAGE3_DECAY` (``(0, 0)``:
    none).
    """

    def __init__(self, envelope=None, capsule=None, *, c0: float, R_t: float,
                 half_angle: float, n: int = 400, coupling: bool = True,
                 stage3: tuple | None = None):
        self.envelope = envelope if envelope is not None else load_envelope_table()
        self.capsule = capsule if capsule is not None else load_capsule_table()
        self.c0, self.R_t, self.half_angle, self.n = float(c0), float(R_t), float(half_angle), n
        self.coupling = bool(coupling)
        # (delta, L0) of the Stage III correction (STAGE3_DELAY, STAGE3_DECAY)
        if stage3 is None:
            stage3 = (STAGE3_DELAY, STAGE3_DECAY)
        if len(stage3) != 2 or not all(math.isfinite(float(v)) for v in stage3) or \
                float(stage3[1]) < 0:
            raise ParameterError(f"stage3 = {tuple(stage3)!r}: (delta, L0) [m], finite, L0 >= 0")
        self.stage3_delay, self.stage3_decay = float(stage3[0]), float(stage3[1])
        self.base = dict(self.capsule.base_params)
        for k in ("E_e", "p", "t_c"):
            self.base.pop(k, None)
        self.base.update(self.envelope.base_params)
        self.base.update(R_t=self.R_t, half_angle=self.half_angle, c0=self.c0)
        self.envelope_depth_max = float(self.envelope.u_axis.hi * self.base["t_e"])
        self._g_unit = np.geomspace(1e-4, 1.0, n)
        # the capsule's depth grid in units of t_c - h_f: dense at the start (a power law),
        # then uniform to 1 (the table's last node is 0.99; the last 1 % linear in force)
        self._v_unit = np.unique(np.concatenate([np.geomspace(1e-3, 0.2, 60),
                                                 np.linspace(0.2, 1.0, 161)]))
        # the tables' curves of the last few parameter points (a fit's finite differences
        # vary one parameter at a time: a step in p, E_e or the contact leaves the capsule's
        # curve as it was, a step in t_c or N the envelope's); keyed by everything the tables
        # are evaluated at, so a hit returns the very array the table would give
        self._memo_cap, self._memo_env = _Memo(), _Memo()
        # the same for the gel's moduli (a function of N) and the wall's stiffening
        self._memo_gel, self._memo_wall = _Memo(), _Memo()
        self._ramp = np.arange(n, dtype=float)            # for _linspace
        self._memo_depth = _Memo()
        cv = self.c0 * float(self.base["v_w"])
        ax = {a.name: a for a in self.capsule.axes}["cv"]
        if not (ax.lo * (1 - 1e-9) <= cv <= ax.hi * (1 + 1e-9)):
            raise ParameterError(f"the bath c0 v_w = {cv:.3g} is outside the capsule table's "
                                 f"range [{ax.lo:g}, {ax.hi:g}] (Milli-Q to 1 M)")

    def capsule_curve(self, params: Mapping):
        """The capsule's (depth, force) from the FE table, and its largest depth
        ``t_c - h_f`` (the tip meets the envelope through the film). ``params["capsule_scale"]``
        (default 1) multiplies the table's force, ``params["capsule_tilt"]`` (default 0) by
        ``(d/d_max)^tilt`` (``1 + tilt ln(d/d_max)`` to first order): the fit's handles on
        the table's systematic error (:data:`CAPSULE_SCALE_ERROR`,
        :data:`CAPSULE_TILT_ERROR`)."""
        p = {**self.base, **params}
        # keyed by what the table is read at (before the pull onto its edge), so a hit is the
        # very array the table would give: (force, t_c - h_f, t_c after the pull, all F > 0)
        key = tuple(float(p[k]) for k in _CAPSULE_KEYS)
        F, ds, t_c, all_kept = self._memo_cap.get(key, lambda: self._capsule_table(p))
        scale = float(p.get("capsule_scale", 1.0))
        if scale != 1.0:       # the table's force scale as a nuisance (CAPSULE_SCALE_ERROR)
            F, all_kept = F * scale, False
        tilt = float(p.get("capsule_tilt", 0.0))
        if tilt:      # and its tilt along the depth: (d/d_max)^tilt ~ 1 + tilt ln(d/d_max)
            F, all_kept = F * self._v_unit ** tilt, False
        # turgor stretches the envelope and thins the capsule bonded on it: the full FE's
        # II -> III onset comes earlier by THIN_S t_c s + THIN_0 (s = p R/(E_e t_e))
        s_t = turgor_strain(p)
        ds_eff = ds - THIN_S * t_c * s_t - THIN_0
        if not ds_eff > 0.5 * ds:
            raise ParameterError(f"turgor strain p R/(E_e t_e) = {s_t:.3g}: the capsule "
                                 "thinning correction is outside its measured range")
        d_c = self._v_unit * ds_eff
        if all_kept:                    # the table's own (read-only) array, every F > 0
            return d_c, F, ds_eff
        keep = (F > 0) & np.isfinite(F)
        return d_c[keep], F[keep], ds_eff

    def _capsule_table(self, p: dict):
        """The capsule table's force on ``_v_unit (t_c - h_f)`` (:meth:`capsule_curve`)."""
        try:
            coords, _, ds = self.capsule.reduction.reduce(p)
            p = self._onto_edge(p, coords)
            coords, fs, ds = self.capsule.reduction.reduce(p)
            self.capsule.coords_t(coords)
        except ParameterError as err:
            raise ParameterError(f"t_c = {float(p['t_c']):.4g} m, N = {float(p['N']):.4g} "
                                 f"m^-3 with a {self.R_t * 1e9:.3g} nm tip: outside the "
                                 f"capsule table ({err})") from None
        F = np.asarray(self.capsule.force(p, self._v_unit * ds), dtype=float)
        F.flags.writeable = False
        return F, ds, float(p["t_c"]), bool(np.all((F > 0) & np.isfinite(F)))

    def _onto_edge(self, p: dict, coords: Mapping) -> dict:
        """``N`` and ``t_c`` pulled back onto the capsule table's edge when a finite-difference
        step lands within 1 % beyond it (a fit's Jacobian at the bound of its box)."""
        out = dict(p)
        for a in self.capsule.axes:
            v = float(coords[a.name])
            edge = a.lo if v < a.lo else a.hi if v > a.hi else None
            if edge is None or abs(v / edge - 1) > 1e-2:
                continue
            if a.name == "Nv":
                out["N"] = edge / float(p["v_w"])
            elif a.name == "rt":
                out["t_c"] = float(p["R_t"]) / edge
        return out

    @property
    def s_max(self) -> float:
        """The table's largest turgor strain ``s = p R / (E_e t_e)``."""
        return float(self.envelope.axes[0].hi) ** 2

    def _clamped(self, params: Mapping) -> dict:
        """Parameters with ``p`` pulled back onto the table's edge when a finite-difference
        step lands within 1 % beyond it (a fit's Jacobian at the edge)."""
        p = {**self.base, **params}
        p_max = self.s_max * float(p["E_e"]) * float(p["t_e"]) / float(p["R"])
        if p_max < float(p["p"]) <= p_max * 1.01:
            p["p"] = p_max
        return p

    def wall(self, params: Mapping, d_compact: float | None = None) -> dict:
        """The wall's stiffening over the bare envelope: ``K_II`` (capsule intact) and
        ``K_III`` (capsule missing within the tip's contact radius at ``d_compact``, the
        capsule's compacted depth), with the gel's ``E_c``, ``nu_c`` (module docstring)."""
        p = {**self.base, **params}
        if not self.coupling:
            return {"K_II": 1.0, "K_III": 1.0}
        if d_compact is None:
            d_compact = self.capsule_curve(p)[2]
        gel = (p["N"], self.c0, p["chi"], p["z0"], p["C0"], p["v_w"], p["T"])
        E_c, nu_c = self._memo_gel.get(gel, lambda: gel_layer_moduli(
            p["N"], self.c0, chi=p["chi"], z0=p["z0"], C0=p["C0"], v_w=p["v_w"], T=p["T"]))
        args = (float(p["p"]), float(p["R"]) - 0.5 * float(p["t_e"]), float(p["E_e"]),
                float(p["t_e"]), float(p["nu"]), E_c, float(p["t_c"]), nu_c)
        a = contact_radius(float(d_compact), self.R_t, self.half_angle)

        def stiffening():
            w2, w3 = wall_stiffening(*args), wall_stiffening(*args, hole_radius=a)
            return {"K_II": w2["K"], "K_III": w3["K"], "E_c": E_c, "nu_c": nu_c,
                    "hole_radius": a, "bending_length": w2["ell"], "phi": w3["phi"]}
        return dict(self._memo_wall.get((*args, a), stiffening))

    def _envelope_on(self, p: dict, g: np.ndarray) -> np.ndarray:
        """The envelope table's force on the grid ``g`` (``top * _g_unit``), kept (_Memo) by
        what the table is read at (EnvelopeStrainReduction.reduce) and the grid's end."""
        key = (p["E_e"], p["t_e"], p["R"], p["nu"], p["p"], p["R_t"], float(g[-1]))
        return self._memo_env.get(tuple(map(float, key)),
                                  lambda: check_envelope(self.envelope.force(p, g)))

    def _compose(self, p: dict, dtop: float):
        """``ln F`` grid, the envelope's and the capsule's depth on it (module docstring) and
        the deflection at which the envelope table is read."""
        dc, Fc, dmax = self.capsule_curve(p)
        w = self.wall(p, dmax)
        k2, k3 = w["K_II"], w["K_III"]
        delay = self.stage3_delay if self.coupling else 0.0
        # the envelope on a grid to twice the depth: the compacted stage's increments start
        # from the envelope's deflection at F_c under K_III (beyond: the grid is widened)
        g = (2.0 * dtop if self.coupling else dtop) * self._g_unit
        Fe = self._envelope_on(p, g)
        lfc, ldc = np.log(Fc), np.log(dc)
        lF_c = float(lfc[-1])
        l2 = np.log(k2 * Fe)
        lg = np.log(g)
        gb, l3, lgb = g, np.log(k3 * Fe), lg
        for _ in range(6):   # the compacted stage must reach dtop beyond w(F_c/K_III)
            if not self.coupling or lF_c >= l2[-1] or (l3[-1] > lF_c and gb[-1] - math.exp(
                    _loglog_at(lF_c, l3, lgb)) >= dtop):
                break
            gb = 4.0 * gb
            l3 = np.log(k3 * self._envelope_on(p, gb))
            lgb = np.log(gb)
        top = l2[-1] if lF_c >= l2[-1] else l3[-1]
        lF = _linspace(math.log(min(k2 * Fe[0], Fc[0])), top, self._ramp)
        lFm = np.minimum(lF, lF_c)
        w2 = np.exp(_loglog_asc(lFm, l2, lg))
        w3 = np.exp(_loglog_asc(lF, l3, lgb))
        d_env = w2 + w3 - np.exp(_loglog_asc(lFm, l3, lgb))
        d_cap = np.exp(_loglog_asc(lF, lfc, ldc))
        beyond = lF > lF_c
        # compacted: no more depth but the capsule's yield STAGE3_DELAY (1 - F_c/F), fading
        # over L (stage3_decay) of the envelope's deflection beyond the compaction
        extra = 0.0
        decay = stage3_decay(p["t_c"], k3, self.stage3_decay) if delay else 0.0
        if decay > 1e-15:   # (no delay, or L below 1e-15 m from K_III - 1 of about 0.1: none)
            w3c = math.exp(_loglog_at(lF_c, l3, lgb)) if l3[0] < lF_c < l3[-1] else 0.0
            extra = delay * -np.expm1(np.minimum(lF_c - lF, 0.0)) * np.exp(
                -np.maximum(w3 - w3c, 0.0) / decay)
        d_cap = np.where(beyond, dmax + extra, d_cap)
        return lF, d_env, d_cap, np.where(beyond, w3, w2)   # the last: where w is read

    def __call__(self, params: Mapping, depth) -> np.ndarray:
        p = self._clamped(params)
        depth = np.asarray(depth, dtype=float)
        top, at = self._depths(depth)
        lF, d_env, d_cap, _ = self._compose(p, top)
        return force_from_series(depth, lF, d_env + d_cap, at=at)

    def _depths(self, depth: np.ndarray):
        """The deepest point (at least 1 nm) and ``(depth > 0, log of those)``, kept."""
        def make():
            pos = depth > 0
            return float(max(depth.max(), 1e-9)), (pos, np.log(depth[pos]))
        return self._memo_depth.get((depth.shape, depth.tobytes()), make)

    def envelope_depth(self, params: Mapping, depth) -> np.ndarray:
        """The envelope table's deflection read at the model's force (to flag a fit that uses
        the table beyond its deepest node): ``w(F/K_II)`` before the capsule's compaction,
        ``w(F/K_III)`` after; the plain series' envelope share with ``coupling=False``."""
        p = self._clamped(params)
        depth = np.asarray(depth, dtype=float)
        lF, d_env, d_cap, w_read = self._compose(p, float(max(depth.max(), 1e-9)))
        F = force_from_series(depth, lF, d_env + d_cap)
        return np.interp(np.log(np.maximum(F, 1e-300)), lF, w_read, left=0.0)

    def describe(self) -> dict:
        env = self.envelope
        cap = self.capsule
        return {"capsule": CAPSULE_LABEL,
                "capsule_model": f"FE table {cap.meta.get('forward')} (capsule on a rigid "
                                 f"sphere, R = {cap.base_params.get('R', 0) * 1e9:.0f} nm), "
                                 f"sha256 {str(cap.meta.get('sha256'))[:16]}",
                "envelope": f"FE table {env.meta.get('forward')} (sphere scene, t_c = 0), "
                            f"sha256 {str(env.meta.get('sha256'))[:16]}",
                "envelope_fixed": {k: env.base_params.get(k) for k in
                                   ("t_e", "nu", "R_t", "half_angle")},
                "envelope_depth_max": self.envelope_depth_max,
                "composition": ("series: d = d_capsule(F) + d_envelope(F), the envelope's "
                                "share stiffened by the capsule bonded on it (K_II, K_III: "
                                "two-layer plate, Vella's sphere)" if self.coupling else
                                "series: d = d_capsule(F) + d_envelope(F)"),
                "stage3": {"delay": self.stage3_delay, "decay_at_200nm": self.stage3_decay,
                           "unit": "m", "decay_t_c_exponent": STAGE3_DECAY_TC,
                           "decay_K_III_scale": STAGE3_DECAY_K3, "applied": self.coupling},
                "c0": self.c0, "R_t": self.R_t, "half_angle": self.half_angle}


def run_params(cell: Mapping, spec: Mapping) -> dict:
    """``t_c``, ``N``, ``p``, ``E_e``, ``R`` of a stored FE run: the drawn cell's, else the
    run's scene (a sample cell does not draw ``N``)."""
    return {k: float(cell[k]) if k in cell else float(spec[k])
            for k in ("t_c", "N", "p", "E_e", "R")}


def composition_errors(run: Mapping, cell: Mapping, c0: float, *, R_t: float = 20e-9,
                       half_angle: float = math.radians(15.0), min_force: float = 1e-12,
                       onset_margin: float = 3e-9, model: "CellModel | None" = None) -> dict:
    """The cell model against one full capsule-on-envelope FE run (its path ``depth``,
    ``force``, ``film_force``; ``cell``: ``t_c``, ``N``, ``p``, ``E_e``, ``R``).

    Relative force error per stage: Stage II before the film contact (the FE's II -> III
    onset) less ``onset_margin``, where the force exceeds ``min_force``; Stage III from the
    onset plus ``onset_margin``; and the onset itself (the depth at which the model's force
    first reaches the FE's force at the onset). Median and worst per stage."""
    m = model or CellModel(c0=c0, R_t=R_t, half_angle=half_angle)
    d = np.asarray(run["depth"], dtype=float)
    f = np.asarray(run["force"], dtype=float)
    film = np.asarray(run["film_force"], dtype=float)
    on = np.nonzero(film > 0)[0]
    d_on = float(d[on[0]]) if on.size else math.inf
    prm = run_params(cell, run.get("spec", {}))
    fm = m(prm, d)
    rel = np.abs(fm / np.maximum(f, 1e-300) - 1)
    out = {"onset_fe": d_on if on.size else None}
    for name, sel in (("II", (d < d_on - onset_margin) & (f > min_force)),
                      ("III", d > d_on + onset_margin)):
        out[name] = ({"median": float(np.median(rel[sel])), "worst": float(np.max(rel[sel])),
                      "n": int(sel.sum())} if sel.any() else None)
    if on.size:
        # where the model's force first reaches the FE's at the onset, on a 0.01 nm grid about
        # the onset (the FE's own outputs are 1-2 nm apart there: a crossing read on them is
        # quantised to that spacing)
        f_on = float(f[on[0]])
        fine = np.linspace(max(d_on - 10e-9, 1e-12), d_on + 10e-9, 2001)
        ff = m(prm, fine)
        k = int(np.argmax(ff >= f_on)) if np.any(ff >= f_on) else None
        out["onset_model"] = (None if k is None else float(fine[k]) if k == 0 else float(
            np.interp(f_on, ff[k - 1:k + 1], fine[k - 1:k + 1])))
    return out


class _CapsuleOnSpring:
    """The FE capsule (table) in series with a linear envelope spring ``k_e``: the contact
    model of :class:`CapsuleFEFamily` (``force(indentation)``, ``stage3_onset()``)."""

    def __init__(self, family: "CapsuleFEFamily", t_c: float, k_e: float):
        self.family, self.t_c, self.k_e = family, float(t_c), float(k_e)
        self._dc, self._fc, self._dmax, self._lfc, self._ldc = family._capsule_at(self.t_c)

    def force(self, indentation) -> np.ndarray:
        d = np.asarray(indentation, dtype=float)
        lf_c, ld_c = self._lfc, self._ldc
        f_hi = max(float(self._fc[-1]), 1e-12) * 1e6 + self.k_e * float(np.max(d, initial=0))
        lF = _linspace(lf_c[0], math.log(f_hi), self.family._ramp)
        d_cap = np.where(lF > lf_c[-1], self._dmax, np.exp(_loglog_asc(lF, lf_c, ld_c)))
        return force_from_series(d, lF, d_cap + np.exp(lF) / self.k_e)

    def stage3_onset(self) -> float:
        return self._dmax

    def describe(self) -> dict:
        return {"t_c": self.t_c, "k_e": self.k_e, **self.family.describe()}


class CapsuleFEFamily:
    """Model-based contact family (fitting/_model_contact.py) from the FE capsule table: the
    capsule at a fixed chain density ``N`` (Table 1's unless given) in the bath, in series with
    an envelope spring; ``t_c`` and ``k_e`` free. ``scaled(f)`` scales the capsule's force by
    about ``f`` (``N`` by ``f^(1/1.2)``: the force grows about as ``N^1.2``), the sensitivity
    check of the contact to the capsule material."""

    name = "capsule-fe"
    free = ("t_c", "k_e")

    def __init__(self, c0: float, R_t: float, half_angle: float, N: float | None = None,
                 source: str = ""):
        from ..params import PARAMS
        self.c0, self.R_t, self.half_angle = float(c0), float(R_t), float(half_angle)
        self.N = float(N if N is not None else PARAMS["N"].default)
        self.source = source
        self.model = CellModel(c0=self.c0, R_t=self.R_t, half_angle=self.half_angle)
        self._memo, self._ramp = _Memo(), np.arange(600, dtype=float)

    def _capsule_at(self, t_c: float):
        """The capsule's curve at ``t_c`` (and its logs), kept for the fit's next steps."""
        def curve():
            dc, fc, dmax = self.model.capsule_curve({"t_c": t_c, "N": self.N})
            return dc, fc, dmax, np.log(fc), np.log(dc)
        return self._memo.get(t_c, curve)

    def make(self, *, t_c: float, k_e: float) -> _CapsuleOnSpring:
        return _CapsuleOnSpring(self, t_c, k_e)

    def scaled(self, factor: float) -> "CapsuleFEFamily":
        return CapsuleFEFamily(self.c0, self.R_t, self.half_angle,
                               self.N * float(factor) ** (1.0 / 1.2), self.source)

    def describe(self) -> dict:
        return {"family": self.name, "N": self.N, "c0": self.c0, "R_t": self.R_t,
                "half_angle": self.half_angle, "source": self.source,
                "equation": "FE capsule table (fe-capsule-t1) in series with an envelope "
                            "spring", "free": list(self.free)}
