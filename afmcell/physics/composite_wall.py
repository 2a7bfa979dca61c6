"""The capsule bonded on the envelope as one wall: its point-load stiffness against the bare
envelope's (docs/highn_coupling.md).

A stiff, thick capsule (``N`` above ~1e25 m^-3) bends with the envelope it is bonded to, so
the wall under the tip is stiffer than the bare envelope. Closed forms used:

- **Two-layer plate** (envelope ``E_e, t_e, nu_e``; capsule ``E_c, t_c, nu_c`` on its outer
  face), plate moduli ``E' = E/(1 - nu^2)``: stretching stiffness ``Y = E_e' t_e + E_c' t_c``;
  neutral axis at ``z_n = E_c' t_c (t_e + t_c)/(2 Y)`` above the envelope's mid-plane; bending
  stiffness about it ``B = E_e' (t_e^3/12 + t_e z_n^2) + E_c' (t_c^3/12 + t_c ((t_e + t_c)/2
  - z_n)^2)`` [N m]. ``t_c = 0`` gives the envelope's ``B_e = E_e' t_e^3/12``, ``Y_e = E_e' t_e``.
- **Point-load stiffness** of the pressurised thin sphere (Vella et al. 2012, theory.md §8),
  :func:`~afmcell.physics.shell.vella_ratio` with ``k0 = 8 sqrt(B Y)/R``,
  ``tau = p R^2/(4 sqrt(B Y))``; the stiffening of the wall is
  ``K = k(B, Y)/k(B_e, Y_e)`` (dimensionless).
- **A hole in the capsule under the tip.** Once the tip has compacted the capsule down to the
  envelope, the capsule is missing within the tip's contact radius ``a``. Reissner's
  point-load solution of the shallow shell has ``w ~ kei(r/l)``, ``l = (B R^2/Y)^(1/4)``, and
  its bending energy density ``~ (lap w)^2 ~ ker(r/l)^2``; the share of the bending energy
  within ``r < a`` is ``Phi(a/l) = (8/pi) int_0^(a/l) x ker(x)^2 dx`` (``int_0^inf x ker^2 dx
  = pi/8``). The capsule's part of the bending stiffness is weighted by what lies outside:
  ``B_eff = B_e + (B - B_e) (1 - Phi(a/l))``. No constant is fitted.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import ParameterError
from .shell import vella_ratio_scalar


def two_layer_plate(E_e, t_e, nu_e, E_c, t_c, nu_c) -> tuple[float, float]:
    """``(B, Y)`` of the envelope with the capsule bonded on it: bending stiffness about the
    neutral axis [N m] and stretching stiffness [N/m] (module docstring)."""
    if not (E_e > 0 and t_e > 0 and E_c >= 0 and t_c >= 0):
        raise ParameterError("two-layer plate: moduli and thicknesses must be positive")
    Ee, Ec = E_e / (1.0 - nu_e ** 2), E_c / (1.0 - nu_c ** 2)
    Y = Ee * t_e + Ec * t_c
    zn = Ec * t_c * 0.5 * (t_e + t_c) / Y
    B = (Ee * (t_e ** 3 / 12.0 + t_e * zn ** 2)
         + Ec * (t_c ** 3 / 12.0 + t_c * (0.5 * (t_e + t_c) - zn) ** 2))
    return float(B), float(Y)


@functools.lru_cache(maxsize=1)
def _phi_table():
    """``Phi`` tabulated on ``x`` in [1e-8, 40] (log grid, 4001 points, Simpson's rule in
    ``ln x`` of ``x^2 ker(x)^2``); ``1 - Phi(40)`` is below 1e-30."""
    from scipy.special import ker
    u = np.linspace(math.log(1e-8), math.log(40.0), 4001)
    x = np.exp(u)
    f = x * x * ker(x) ** 2
    h = u[1] - u[0]
    # cumulative Simpson on pairs of intervals, the odd nodes by the trapezoid correction
    cum = np.zeros_like(u)
    cum[2::2] = np.cumsum(h / 3.0 * (f[0:-2:2] + 4.0 * f[1:-1:2] + f[2::2]))
    cum[1::2] = cum[0:-1:2] + 0.5 * h * (f[0:-1:2] + f[1::2])
    # below 1e-8: x^2 ker^2 ~ x^2 ln(x)^2, integral < 1e-15
    return u, cum / (math.pi / 8.0)


def reissner_bending_fraction(x) -> np.ndarray:
    """``Phi(x) = (8/pi) int_0^x t ker(t)^2 dt``: the share of a point-loaded shallow shell's
    bending energy within ``r < x l`` (Reissner's solution; ``Phi(inf) = 1``)."""
    u, phi = _phi_table()
    if isinstance(x, float):
        return float(np.interp(math.log(x), u, phi, left=0.0, right=1.0)) if x > 0 else 0.0
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore"):
        lx = np.log(np.maximum(x, 1e-300))
    return np.clip(np.interp(lx, u, phi, left=0.0, right=1.0), 0.0, 1.0)


def wall_stiffening(p, R, E_e, t_e, nu_e, E_c, t_c, nu_c, hole_radius: float = 0.0) -> dict:
    """The wall's point-load stiffness over the bare envelope's, ``K`` (Vella's pressurised
    sphere, ``R`` the mid-surface radius), with the capsule missing within ``hole_radius``.

    Returns ``K``, ``B``, ``Y``, ``B_e``, ``Y_e``, ``B_eff``, the bending length ``l`` and
    ``Phi(hole_radius/l)``."""
    B, Y = two_layer_plate(E_e, t_e, nu_e, E_c, t_c, nu_c)
    B_e, Y_e = two_layer_plate(E_e, t_e, nu_e, 0.0, 0.0, 0.0)
    ell = (B * R * R / Y) ** 0.25
    phi = reissner_bending_fraction(float(hole_radius / ell)) if hole_radius > 0 else 0.0
    B_eff = B_e + (B - B_e) * (1.0 - phi)

    def k(Bv, Yv):
        s = math.sqrt(Bv * Yv)
        return 8.0 * s / R * vella_ratio_scalar(p * R * R / (4.0 * s))

    return {"K": k(B_eff, Y) / k(B_e, Y_e), "B": B, "Y": Y, "B_e": B_e, "Y_e": Y_e,
            "B_eff": B_eff, "ell": ell, "phi": phi}


def _gel_moduli_exact(N, c0, gel) -> tuple[float, float]:
    """``E_c`` [Pa] and ``nu_c`` of the free-swollen gel, from its free-swelling stretch."""
    from .gel import _dpi
    from .gel_equilibrium import free_swelling, small_strain_modulus
    g = gel.with_(N=N)
    l0 = float(free_swelling(c0, g).lambda0[0])
    J0 = l0 ** 3
    D = g.n / l0 ** 6 - float(_dpi(J0, J0 - 1.0, g.chi, g.a, c0 * g.v_w))
    return float(small_strain_modulus(l0, c0, g)), 0.5 * (1.0 - g.n / (l0 ** 4 * D))


#: the nodes of the gel-modulus table in ``log10 N`` [m^-3] (3 a decade)
GEL_TABLE_LOG10_N = np.linspace(21.0, 28.0, 22)


@functools.lru_cache(maxsize=8)
def _gel_table(c0, chi, z0, C0, v_w, T):
    from scipy.interpolate import CubicSpline
    from .gel import GelParams
    gel = GelParams(chi=chi, z0=z0, C0=C0, v_w=v_w, T=T)
    vals = np.array([_gel_moduli_exact(10.0 ** x, c0, gel) for x in GEL_TABLE_LOG10_N])
    return (CubicSpline(GEL_TABLE_LOG10_N, np.log(vals[:, 0])),
            CubicSpline(GEL_TABLE_LOG10_N, vals[:, 1]))


def gel_layer_moduli(N, c0, *, chi, z0, C0, v_w, T) -> tuple[float, float]:
    """The free-swollen capsule's small-strain Young's modulus ``E_c`` [Pa]
    (:func:`~afmcell.physics.gel_equilibrium.small_strain_modulus`) and Poisson ratio (Eq. 25
    linearised about the free state, lateral faces free:
    ``nu_c = (1 - n/(lambda0^4 D))/2``, ``D = n/lambda0^6 - pi'(lambda0^3)``; an
    incompressible gel gives 1/2), by a cubic spline in ``log10 N`` through 22 exact nodes
    (1e21-1e28 m^-3, built once per bath and gel; within 1e-3 of the exact values)."""
    x = math.log10(float(N))
    if not GEL_TABLE_LOG10_N[0] <= x <= GEL_TABLE_LOG10_N[-1]:
        raise ParameterError(f"N = {float(N):.3g} m^-3 is outside the gel-modulus table "
                             "(1e21-1e28 m^-3)")
    lE, nu = _gel_table(float(c0), float(chi), float(z0), float(C0), float(v_w), float(T))
    return float(math.exp(lE(x))), float(nu(x))
