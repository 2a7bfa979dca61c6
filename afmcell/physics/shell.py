"""Closed forms for the envelope: thin spherical shells under a point load, thick sphere (Lamé).

References (theory.md §8):

- Reissner (1946/47), unpressurised thin spherical shell under a point load:
  ``k0 = 8 sqrt(B Y) / R = 4 E t^2 / (R sqrt(3 (1 - nu^2)))``, with the bending stiffness
  ``B = E t^3 / (12 (1 - nu^2))`` and the stretching stiffness ``Y = E t``.
- Vella, Ajdari, Vaziri, Boudaoud (2012), J R Soc Interface 9:448, Eq. (3.4): pressurised thin
  sphere, ``tau = p R^2 / (4 sqrt(B Y))``:
  ``k = k0 (pi/2) sqrt(tau^2 - 1) / artanh(sqrt(1 - 1/tau^2))`` for ``tau > 1`` and
  ``k = k0 (pi/2) sqrt(1 - tau^2) / arctan(sqrt(1/tau^2 - 1))`` for ``tau < 1``;
  ``tau >> 1``: ``k ~ pi p R / ln(2 tau)``.
- Lamé, thick-walled sphere (inner radius a, outer b) under internal pressure p, linear
  elasticity: ``u(r) = p a^3 / (E (b^3 - a^3)) [(1 - 2 nu) r + (1 + nu) b^3 / (2 r^2)]``;
  ``sigma_rr = p a^3 / (b^3 - a^3) (1 - b^3 / r^3)``,
  ``sigma_tt = p a^3 / (b^3 - a^3) (1 + b^3 / (2 r^3))``.

All arguments SI (E, p in Pa; t, R, r in m); stiffnesses in N/m; functions accept numpy arrays.
``R`` is the shell's mid-surface radius in the thin-shell formulas.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError


def bending_stiffness(E, t, nu):
    """B = E t^3 / (12 (1 - nu^2)) [N m]."""
    return np.asarray(E) * np.asarray(t) ** 3 / (12.0 * (1.0 - np.asarray(nu) ** 2))


def _check(**kw):
    for k, v in kw.items():
        if not np.all(np.asarray(v) > 0):
            raise ParameterError(f"{k} must be positive, got {v!r}")


def reissner_stiffness(E, t, R, nu):
    """Point-load stiffness of an unpressurised thin spherical shell (Reissner), N/m.

    ``k0 = 4 E t^2 / (R sqrt(3 (1 - nu^2)))`` (= 8 sqrt(B Y)/R).
    """
    _check(E=E, t=t, R=R)
    nu = np.asarray(nu, dtype=float)
    return 4.0 * np.asarray(E) * np.asarray(t) ** 2 / (np.asarray(R) * np.sqrt(3.0 * (1.0 - nu ** 2)))


def vella_tau(p, E, t, R, nu):
    """Dimensionless pressure ``tau = p R^2 / (4 sqrt(B Y))`` of Vella et al. (2012)."""
    _check(E=E, t=t, R=R)
    sqrt_by = np.asarray(E) * np.asarray(t) ** 2 / np.sqrt(12.0 * (1.0 - np.asarray(nu) ** 2))
    return np.asarray(p) * np.asarray(R) ** 2 / (4.0 * sqrt_by)


def _h(tau):
    """h(x) = arctan(sqrt x)/sqrt x (x > 0) or artanh(sqrt(-x))/sqrt(-x) (x < 0), x = 1/tau^2 - 1.

    Both branches of Vella's formula are ``k/k0 = (pi/2) tau / h(x)``; near tau = 1 the
    series ``1 - x/3 + x^2/5 - x^3/7 + x^4/9`` joins them smoothly. x is formed as
    (1 - tau)(1 + tau)/tau^2 and 1 - y by a rationalised difference, so no digits are lost.
    """
    tau = np.asarray(tau, dtype=float)
    x = (1.0 - tau) * (1.0 + tau) / tau ** 2
    out = np.empty_like(x)
    small = np.abs(x) < 1e-3
    xs = x[small]
    out[small] = 1.0 - xs / 3.0 + xs ** 2 / 5.0 - xs ** 3 / 7.0 + xs ** 4 / 9.0
    pos = (~small) & (x > 0)
    sp = np.sqrt(x[pos])
    out[pos] = np.arctan(sp) / sp
    neg = (~small) & (x < 0)
    tn = tau[neg]
    y = np.sqrt((tn - 1.0) * (tn + 1.0)) / tn                 # sqrt(1 - 1/tau^2) in [0, 1)
    one_minus_y = (1.0 / tn ** 2) / (1.0 + y)                 # 1 - y without cancellation
    out[neg] = 0.5 * (np.log1p(y) - np.log(one_minus_y)) / y  # artanh(y) / y
    return out


def vella_stiffness(p, E, t, R, nu):
    """Point-load stiffness of a pressurised thin spherical shell (Vella et al. 2012), N/m.

    ``k = k0 (pi/2) tau / h(1/tau^2 - 1)`` (both branches of their Eq. 3.4 in one stable
    form, see :func:`_h`); ``p = 0`` gives Reissner's ``k0``.
    """
    k0 = reissner_stiffness(E, t, R, nu)
    p = np.asarray(p, dtype=float)
    if np.any(p < 0):
        raise ParameterError("pressure must be non-negative")
    tau = np.atleast_1d(vella_tau(np.maximum(p, 0.0), E, t, R, nu)).astype(float)
    ratio = np.ones_like(tau)
    nz = tau > 0
    ratio[nz] = 0.5 * np.pi * tau[nz] / _h(tau[nz])
    k = k0 * ratio.reshape(np.shape(vella_tau(p, E, t, R, nu)))
    return k if np.ndim(k) else float(k)


def vella_ratio(tau):
    """k / k0 as a function of tau alone (Vella et al. 2012)."""
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    out = np.ones_like(tau)
    nz = tau > 0
    out[nz] = 0.5 * np.pi * tau[nz] / _h(tau[nz])
    return out


def vella_large_tau(p, R, tau):
    """Asymptote ``k ~ pi p R / ln(2 tau)`` for tau >> 1, N/m."""
    return np.pi * np.asarray(p) * np.asarray(R) / np.log(2.0 * np.asarray(tau))


def lame_sphere_displacement(r, a, b, p, E, nu):
    """Radial displacement u(r) of a thick sphere (a <= r <= b) under internal pressure p, m."""
    _check(a=a, E=E)
    if not np.all(np.asarray(b) > np.asarray(a)):
        raise ParameterError("Lamé sphere needs b > a")
    r = np.asarray(r, dtype=float)
    c = p * a ** 3 / (E * (b ** 3 - a ** 3))
    return c * ((1.0 - 2.0 * nu) * r + (1.0 + nu) * b ** 3 / (2.0 * r ** 2))


def lame_sphere_stresses(r, a, b, p):
    """(sigma_rr, sigma_thetatheta) of the Lamé sphere under internal pressure p, Pa."""
    r = np.asarray(r, dtype=float)
    c = p * a ** 3 / (b ** 3 - a ** 3)
    return c * (1.0 - b ** 3 / r ** 3), c * (1.0 + b ** 3 / (2.0 * r ** 3))


def membrane_inflation_limit(E, nu, t, R):
    """Largest pressure [Pa] a thin neo-Hookean spherical membrane can hold (inflation limit).

    Incompressible thin neo-Hookean membrane (Treloar; Müller & Strehlow 2004):
    ``p R / (mu t) = 2 (lambda^-1 - lambda^-7)``, maximal at ``lambda = 7^(1/6)`` where it is
    ``2 (7^(-1/6) - 7^(-7/6)) = 1.2407``; ``mu = E / (2 (1 + nu))``, ``R`` the unloaded radius.
    Beyond it no inflated equilibrium exists (the balloon instability). An estimate for the
    compressible, finite-thickness envelope of the FE model.
    """
    _check(E=E, t=t, R=R)
    mu = np.asarray(E) / (2.0 * (1.0 + np.asarray(nu)))
    peak = 2.0 * (7.0 ** (-1.0 / 6.0) - 7.0 ** (-7.0 / 6.0))
    return peak * mu * np.asarray(t) / np.asarray(R)


def vella_ratio_scalar(tau: float) -> float:
    """:func:`~afmcell.physics.shell.vella_ratio` for one ``tau`` (the same stable branches,
    without numpy's per-call cost): ``k/k0 = (pi/2) tau / h(1/tau^2 - 1)``."""
    if not tau > 0:
        return 1.0
    x = (1.0 - tau) * (1.0 + tau) / (tau * tau)
    if abs(x) < 1e-3:
        h = 1.0 - x / 3.0 + x * x / 5.0 - x ** 3 / 7.0 + x ** 4 / 9.0
    elif x > 0:
        h = math.atan(math.sqrt(x)) / math.sqrt(x)
    else:
        y = math.sqrt((tau - 1.0) * (tau + 1.0)) / tau
        h = 0.5 * (math.log1p(y) - math.log((1.0 / tau ** 2) / (1.0 + y))) / y
    return 0.5 * math.pi * tau / h
