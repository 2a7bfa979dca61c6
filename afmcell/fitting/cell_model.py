"""The Stage II/III forward model of ``afmcell fit``: the capsule in series with the envelope.

- **Stage III, FE-based**: the envelope alone (sphere FE scene, ``t_c = 0``) tabulated at
  Table 1's tip and envelope thickness (``fe-envelope-t1``,
  :class:`~afmcell.fitting.surrogate_cell.EnvelopeStrainReduction`: force over Vella's
  stiffness times ``t_e`` in ``s = p R/(E_e t_e)``, ``rho = R/t_e`` and ``d/t_e``), shipped as
  package data (``afmcell/data/envelope_fe_t1.npz``, hash-checked on load).
- **Stage II, a stand-in**: ``capsule: analytic gel model, FE table pending``. The capsule is
  the Winkler gel bed of :mod:`afmcell.physics.forward` (strain-stiffening, capped-cone tip)
  with ``E_c`` (at 40 % strain) and the free-swelling stretch ``lambda0`` from the gel model
  (theory.md §2.2-2.3) for the bath ``c0`` and the chain density ``N``; the FE capsule table
  replaces it when the capsule-on-envelope FE reaches Stage III (issue 4).

The two act in series, ``d = d_capsule(F) + d_envelope(F)`` (docs/inversion.md, the
composition measured there on closed forms); :class:`CellModel` is a
``model(params, depth) -> force`` callable for :func:`~afmcell.fitting.stage23.fit_stage23`.
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from typing import Mapping

import numpy as np

from ..errors import ParameterError
from ..physics.forward import winkler_force
from .surrogate_cell import _loglog, check_envelope, force_from_series

CAPSULE_LABEL = "capsule: analytic gel model, FE table pending"
ENVELOPE_TABLE = "envelope_fe_t1.npz"
ENVELOPE_FORWARD = "fe-envelope-t1"
#: gel-model grid in log10 N for the capsule material (the issue's N box, 1e22-1e27 m^-3)
_LOG_N = np.linspace(22.0, 27.0, 11)


def envelope_table_path():
    return resources.files("afmcell").joinpath("data", ENVELOPE_TABLE)


@functools.lru_cache(maxsize=2)
def load_envelope_table(method: str = "cubic"):
    """The shipped Stage III table (hash and forward settings verified)."""
    from .surrogate_store import ENVELOPE_T1_SETTINGS, load
    expect = dict(ENVELOPE_T1_SETTINGS, interpolation="pchip through (0, 0)")
    with resources.as_file(envelope_table_path()) as path:
        return load(path, expect_forward=ENVELOPE_FORWARD, expect_settings=expect,
                    method=method)


@functools.lru_cache(maxsize=8)
def gel_material(c0: float):
    """``(ln E_c, ln lambda0)`` cubic splines in ``log10 N`` for the bath ``c0`` [m^-3]
    (gel model, theory.md §2.2-2.3; the same quantities as
    :func:`~afmcell.fitting.contact_model.capsule_family`, tabulated because one gel solve
    takes ~50 ms)."""
    from scipy.interpolate import CubicSpline
    from ..physics import gel as g
    from .contact_model import EPS_REF
    lE, ll = [], []
    for lgN in _LOG_N:
        gp = g.GelParams(N=10.0 ** lgN)
        ll.append(math.log(float(np.ravel(g.free_swelling(c0, gp).lambda0)[0])))
        lE.append(math.log(float(np.ravel(g.compress(EPS_REF, c0, gp).E_c)[0])))
    return CubicSpline(_LOG_N, lE), CubicSpline(_LOG_N, ll)


class CellModel:
    """``model(params, depth) -> force`` [N]: the gel capsule in series with the FE envelope.

    ``params`` holds ``t_c``, ``N``, ``p``, ``E_e`` and ``R`` (others from the envelope
    table's base parameters: ``t_e``, ``nu``); ``c0`` the bath, ``R_t``/``half_angle`` the tip
    of the curve (the envelope table's tip is Table 1's, recorded in :meth:`describe`).
    """

    def __init__(self, envelope=None, *, c0: float, R_t: float, half_angle: float,
                 n: int = 400):
        self.envelope = envelope if envelope is not None else load_envelope_table()
        self.c0, self.R_t, self.half_angle, self.n = float(c0), float(R_t), float(half_angle), n
        self._lE, self._ll = gel_material(self.c0)
        self.base = dict(self.envelope.base_params)
        self.envelope_depth_max = float(self.envelope.u_axis.hi * self.base["t_e"])
        self._g_unit = np.geomspace(1e-4, 1.0, n)
        # composition grids: 400 forces and 400 capsule depths keep the series composition
        # within 0.25 % of an exact one (root-finding) from 1 pN up; 120 + 70 points gave 3.4 %
        self._dc_unit = np.unique(np.concatenate([np.geomspace(1e-4, 0.5, 120),
                                                  1.0 - np.geomspace(0.5, 1e-7, 280)]))

    def material(self, N: float):
        lg = math.log10(N)
        if not (_LOG_N[0] - 1e-3 <= lg <= _LOG_N[-1] + 1e-3):
            raise ParameterError(f"N = {N:g} m^-3 is outside the capsule model's range "
                                 "1e22-1e27 m^-3")
        lg = min(max(lg, _LOG_N[0]), _LOG_N[-1])      # a bounded optimiser's round-off
        return math.exp(float(self._lE(lg))), math.exp(float(self._ll(lg)))

    def capsule_curve(self, params: Mapping):
        """The capsule's (depth, force) on a grid dense toward its dry-state limit."""
        t_c = float(params["t_c"])
        E_c, lam0 = self.material(float(params["N"]))
        em = 1.0 - 1.0 / lam0
        dmax = em * t_c
        d_c = dmax * self._dc_unit
        F = winkler_force(d_c, t_c=t_c, E_c=E_c, eps_max=em, R_t=self.R_t,
                          half_angle=self.half_angle)
        keep = (F > 0) & np.isfinite(F)
        return d_c[keep], F[keep], dmax

    @property
    def s_max(self) -> float:
        """The table's largest turgor strain ``s = p R / (E_e t_e)``."""
        return float(self.envelope.axes[0].hi) ** 2

    def _clamped(self, params: Mapping) -> dict:
        """Parameters with ``p`` pulled back onto the table's edge when a finite-difference
        step lands within 0.2 % beyond it (a fit's Jacobian at the edge)."""
        p = {**self.base, **params}
        p_max = self.s_max * float(p["E_e"]) * float(p["t_e"]) / float(p["R"])
        if p_max < float(p["p"]) <= p_max * 1.002:
            p["p"] = p_max
        return p

    def __call__(self, params: Mapping, depth) -> np.ndarray:
        p = self._clamped(params)
        depth = np.asarray(depth, dtype=float)
        dtop = float(max(depth.max(), 1e-9))
        g = dtop * self._g_unit
        Fe = check_envelope(self.envelope.force(p, g))
        dc, Fc, dmax = self.capsule_curve(p)
        lF = np.linspace(math.log(min(Fe[0], Fc[0])), math.log(Fe[-1]), self.n)
        d_env = np.exp(_loglog(lF, np.log(Fe), np.log(g)))
        lfc, ldc = np.log(Fc), np.log(dc)
        d_cap = np.exp(_loglog(lF, lfc, ldc))
        d_cap = np.where(lF > lfc[-1], dmax, d_cap)       # compacted: no more depth
        return force_from_series(depth, lF, d_env + d_cap)

    def envelope_depth(self, params: Mapping, depth) -> np.ndarray:
        """The envelope's share of the depth at the model's force (to flag a fit that uses the
        table beyond its deepest node)."""
        p = self._clamped(params)
        F = self(p, depth)
        g = np.geomspace(1e-11, max(float(np.max(depth)), 1e-9), self.n)
        Fe = np.asarray(self.envelope.force(p, g), dtype=float)
        return np.interp(F, Fe, g)

    def describe(self) -> dict:
        env = self.envelope
        return {"capsule": CAPSULE_LABEL,
                "capsule_model": "Winkler gel bed, sigma = E_c eps/(1-eps/eps_max)^3, "
                                 "E_c(N, c0) at 40 % strain and lambda0(N, c0) from the gel "
                                 "model (afmcell.physics.forward / gel)",
                "envelope": f"FE table {env.meta.get('forward')} (sphere scene, t_c = 0), "
                            f"sha256 {str(env.meta.get('sha256'))[:16]}",
                "envelope_fixed": {k: env.base_params.get(k) for k in
                                   ("t_e", "nu", "R_t", "half_angle")},
                "envelope_depth_max": self.envelope_depth_max,
                "composition": "series: d = d_capsule(F) + d_envelope(F)",
                "c0": self.c0, "R_t": self.R_t, "half_angle": self.half_angle}
