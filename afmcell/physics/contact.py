"""Classic axisymmetric elastic contact models (Hertz, Sneddon) as plain numpy closed forms.

All arguments SI: indentation depth ``d`` [m] (>= 0; negative depths give zero force),
``E`` Young's modulus [Pa], ``nu`` Poisson's ratio, radii [m], angles [rad]. Every function
returns the force [N] on a rigid indenter pressed into an elastic half-space, frictionless,
non-adhesive, small strain. ``E* = E / (1 - nu^2)`` (rigid tip). ``half_angle`` is the
*half* opening angle of the cone (axis to flank).

Sneddon (1965), Int. J. Engng Sci. 3:47, for a rigid axisymmetric punch of profile ``f(r)``
(height of the tip surface above its apex) and contact radius ``a``, with ``x = r/a``:

    d = int_0^1 f'(x) / sqrt(1 - x^2) dx                 (depth)          (S1)
    F = 2 E* a int_0^1 x^2 f'(x) / sqrt(1 - x^2) dx      (force)          (S2)

where ``f'(x) = d f(a x) / dx``. :func:`sneddon_punch` evaluates (S1)/(S2) by quadrature for any
profile (slow; the independent reference the tests use); the closed forms below follow from it:

- paraboloid ``f = r^2/(2R)`` -> Hertz ``F = 4/3 E* sqrt(R) d^(3/2)``;
- cone ``f = r cot(alpha)`` -> ``F = (2/pi) E* tan(alpha) d^2``;
- sphere ``f = R - sqrt(R^2 - r^2)`` -> ``d = a/2 ln((R+a)/(R-a))``,
  ``F = E*/2 [(a^2 + R^2) ln((R+a)/(R-a)) - 2 a R]`` (valid for ``a < R``);
- sphere-capped cone (Briscoe, Sebastian & Adams 1994, J. Phys. D 27:1156, geometry): a
  spherical cap of radius ``R`` meeting a cone of half-angle ``alpha`` tangentially at
  ``b = R cos(alpha)``. Integrating (S1)/(S2) exactly over the *spherical* cap (Briscoe et al.
  approximate the cap by a paraboloid) gives, for ``a >= b``, with ``s = sqrt(a^2 - b^2)``,
  ``L = ln((a + R) / (s + R sin(alpha)))``:

      d = a L + a cot(alpha) arccos(b/a)                                      (C1)
      F = E* [ (R^2 + a^2) L - a R + (R / sin(alpha)) s + a^2 cot(alpha) arccos(b/a) ]  (C2)

  and the exact sphere for ``a < b``. It tends to Hertz for ``d << R`` and to the cone for
  ``d >> R``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import ConvergenceError, ParameterError

__all__ = ["reduced_modulus", "hertz_paraboloid", "sneddon_cone", "sneddon_sphere",
           "sphere_contact_radius", "capped_cone", "capped_cone_contact_radius",
           "dimitriadis_correction", "dimitriadis_bonded_coefficients",
           "dimitriadis_bonded_correction", "hertz_bonded_layer", "hertz_thin_layer",
           "bonded_layer_factor_numeric", "sneddon_punch", "MODELS"]


def reduced_modulus(E, nu=0.5):
    """``E* = E / (1 - nu^2)`` [Pa] for a rigid indenter; ``-1 < nu <= 0.5``."""
    if not -1.0 < nu <= 0.5:
        raise ParameterError(f"Poisson's ratio must be in (-1, 0.5], got {nu:g}")
    return E / (1.0 - nu * nu)


def _depth(d):
    d = np.asarray(d, dtype=float)
    return np.where(d > 0.0, d, 0.0)


def _check_pos(name, value):
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be positive, got {value!r}")


def _check_angle(alpha):
    if not (np.isfinite(alpha) and 0.0 < alpha < math.pi / 2):
        raise ParameterError(f"half_angle must be in (0, 90) deg, got {math.degrees(alpha):g} deg")


def hertz_paraboloid(d, E, R, nu=0.5):
    """Hertz paraboloid of apex radius ``R``: ``F = 4/3 E* sqrt(R) d^(3/2)`` [N] (Hertz 1882)."""
    _check_pos("tip_radius", R)
    return 4.0 / 3.0 * reduced_modulus(E, nu) * math.sqrt(R) * _depth(d) ** 1.5


def sneddon_cone(d, E, half_angle, nu=0.5):
    """Sneddon cone, half-angle ``alpha``: ``F = (2/pi) E* tan(alpha) d^2`` [N] (Sneddon 1965)."""
    _check_angle(half_angle)
    return 2.0 / math.pi * reduced_modulus(E, nu) * math.tan(half_angle) * _depth(d) ** 2


def _solve_increasing(fun, target, lo, hi, *, what, tol=1e-14, maxiter=200, dfun=None,
                      x0=None):
    """Vectorised bracketed root of an increasing ``fun(x) = target``.

    ``fun(lo) <= target <= fun(hi)`` element-wise. With a derivative ``dfun``: Newton from
    ``x0`` (default mid-bracket), a step leaving the bracket replaced by bisection, the bracket
    kept by the sign of each residual. Without: regula falsi alternating with bisection.
    Returns x; raises ConvergenceError if it does not converge to ``tol`` (relative) in
    ``maxiter`` steps.
    """
    lo = np.array(lo, dtype=float)
    hi = np.array(hi, dtype=float)
    flo = fun(lo) - target
    fhi = fun(hi) - target
    if np.any(flo > 0) or np.any(fhi < 0):
        raise ConvergenceError(f"{what}: root not bracketed", reason="bracket")
    if dfun is not None:
        x = 0.5 * (lo + hi) if x0 is None else np.clip(np.asarray(x0, dtype=float), lo, hi)
        for _ in range(maxiter):
            fx = fun(x) - target
            left = fx < 0
            lo = np.where(left, x, lo)
            hi = np.where(left, hi, x)
            with np.errstate(invalid="ignore", divide="ignore"):
                xn = x - fx / dfun(x)
            bad = ~np.isfinite(xn) | (xn < lo) | (xn > hi)   # converged: xn == x may == lo
            xn = np.where(bad, 0.5 * (lo + hi), xn)
            done = (np.abs(xn - x) <= tol * np.maximum(np.abs(xn), 1e-300)) | (fx == 0)
            x = np.where(fx == 0, x, xn)
            if np.all(done):
                return x
        raise ConvergenceError(f"{what}: no convergence in {maxiter} steps", reason="maxiter")
    for it in range(maxiter):
        # secant (regula falsi, Illinois-free) guess, kept inside the bracket, else midpoint
        with np.errstate(invalid="ignore", divide="ignore"):
            x = lo - flo * (hi - lo) / (fhi - flo)
        mid = 0.5 * (lo + hi)
        bad = ~np.isfinite(x) | (x <= lo) | (x >= hi)
        # alternate: bisection guarantees the bracket halves at least every other step
        x = np.where(bad | (it % 2 == 1), mid, x)
        fx = fun(x) - target
        left = fx < 0
        lo = np.where(left, x, lo)
        flo = np.where(left, fx, flo)
        hi = np.where(left, hi, x)
        fhi = np.where(left, fhi, fx)
        if np.all(hi - lo <= tol * np.maximum(np.abs(hi), 1e-300)):
            break
    else:
        raise ConvergenceError(f"{what}: no convergence in {maxiter} steps", reason="maxiter")
    return np.where(np.abs(flo) < np.abs(fhi), lo, hi)


def sphere_contact_radius(d, R):
    """Contact radius ``a`` [m] of a rigid sphere: root of ``d = a artanh(a/R)`` (Sneddon 1965).

    Solved for ``w = artanh(a/R)`` from ``w tanh(w) = d/R`` (increasing in ``w``), bracketed in
    ``[sqrt(d/R)/2, d/R + 1 + sqrt(d/R)]``, so ``a/R = tanh(w) < 1`` for every finite depth.
    """
    _check_pos("tip_radius", R)
    delta = np.atleast_1d(_depth(d) / R)
    w = np.zeros_like(delta)
    pos = delta > 0
    if np.any(pos):
        dl = delta[pos]
        lo = 0.5 * np.sqrt(dl)   # w tanh w <= w^2
        hi = dl + 1.0 + np.sqrt(dl)
        w0 = np.where(dl < 1.0, np.sqrt(dl), dl)
        w[pos] = _solve_increasing(lambda x: x * np.tanh(x), dl, lo, hi, what="sphere contact",
                                   dfun=lambda x: np.tanh(x) + x / np.cosh(np.minimum(x, 350)) ** 2,
                                   x0=w0)
    a = R * np.tanh(w)
    return a.reshape(np.shape(d)) if np.ndim(d) else float(a[0])


def _sphere_force_t(t, delta, Es, R):
    """``F = E* R^2 [(1 + t^2) artanh(t) - t]`` with ``artanh t = delta/t`` (t = a/R)."""
    out = np.empty_like(t)
    small = t < 0.1
    ts = t[small]
    t2 = ts * ts
    # series sum_k>=1 t^(2k+1) 4k/(4k^2-1): no cancellation for small t
    acc = np.zeros_like(ts)
    p = ts * t2
    for k in range(1, 14):
        acc += p * (4.0 * k / (4.0 * k * k - 1.0))
        p = p * t2
    out[small] = acc
    tb = t[~small]
    out[~small] = (1.0 + tb * tb) * delta[~small] / tb - tb
    return Es * R * R * out


def sneddon_sphere(d, E, R, nu=0.5):
    """Exact Sneddon sphere of radius ``R`` [N] (Sneddon 1965; theory.md §8).

    ``a`` from ``d = a/2 ln((R+a)/(R-a))``; ``F = E*/2 [(a^2 + R^2) ln((R+a)/(R-a)) - 2 a R]``,
    evaluated as ``E* R^2 [(1 + t^2) artanh(t) - t]``, ``t = a/R``, using ``artanh(t) = d/a`` (no
    logarithm of a near-zero number) and the power series for ``t < 0.1`` (Hertz limit
    ``4/3 E* sqrt(R) d^1.5`` to relative order ``d/R``). Contact radius stays below ``R``.
    """
    Es = reduced_modulus(E, nu)
    dd = np.atleast_1d(_depth(d))
    a = np.atleast_1d(sphere_contact_radius(dd, R))
    t = a / R
    F = np.zeros_like(dd)
    pos = t > 0
    F[pos] = _sphere_force_t(t[pos], dd[pos] / R, Es, R)
    return F.reshape(np.shape(d)) if np.ndim(d) else float(F[0])


def _cc_depth(a, R, alpha):
    """(C1) for ``a >= b = R cos(alpha)``."""
    b = R * math.cos(alpha)
    s = np.sqrt(np.maximum(a * a - b * b, 0.0))
    L = np.log((a + R) / (s + R * math.sin(alpha)))
    return a * L + a / math.tan(alpha) * np.arccos(np.minimum(b / a, 1.0))


def _cc_slope(a, R, alpha):
    """d(C1)/da, singular terms combined: ``L + a/(a+R) + (R cos^2 - s sin)/(sin (s + R sin))
    + cot(alpha) arccos(b/a)``; equals the sphere's ``artanh(t) + t/(1-t^2)`` at ``a = b``."""
    b = R * math.cos(alpha)
    sa = math.sin(alpha)
    s = np.sqrt(np.maximum(a * a - b * b, 0.0))
    L = np.log((a + R) / (s + R * sa))
    return (L + a / (a + R) + (R * math.cos(alpha) ** 2 - s * sa) / (sa * (s + R * sa))
            + np.arccos(np.minimum(b / a, 1.0)) / math.tan(alpha))


def capped_cone_contact_radius(d, R, half_angle):
    """Contact radius [m] of the sphere-capped cone: exact sphere for ``d <= d_b``, else (C1)."""
    _check_pos("tip_radius", R)
    _check_angle(half_angle)
    dd = np.atleast_1d(_depth(d))
    b = R * math.cos(half_angle)
    d_b = b * math.atanh(math.cos(half_angle))
    a = np.atleast_1d(sphere_contact_radius(np.minimum(dd, d_b), R))
    big = dd > d_b
    if np.any(big):
        db = dd[big]
        cot = 1.0 / math.tan(half_angle)
        # d(a) >= a cot(alpha) pi/3 for a >= 2b: the upper bound brackets the root
        hi = np.maximum(2.0 * b, 1.01 * 3.0 * db / (math.pi * cot))
        lo = np.full_like(db, b)
        a0 = np.maximum(b, 2.0 * db * math.tan(half_angle) / math.pi)
        a[big] = _solve_increasing(lambda x: _cc_depth(x, R, half_angle), db, lo, hi,
                                   what="capped-cone contact",
                                   dfun=lambda x: _cc_slope(x, R, half_angle), x0=a0)
    return a.reshape(np.shape(d)) if np.ndim(d) else float(a[0])


def capped_cone(d, E, R, half_angle, nu=0.5):
    """Sphere-capped cone [N]: cap radius ``R`` tangent to a cone of half-angle ``alpha``.

    Exact Sneddon sphere while ``a < b = R cos(alpha)``; (C1)/(C2) of the module docstring beyond
    (geometry of Briscoe et al. 1994, spherical cap integrated exactly). Hertz for ``d << R``,
    Sneddon cone for ``d >> R``.
    """
    Es = reduced_modulus(E, nu)
    dd = np.atleast_1d(_depth(d))
    a = np.atleast_1d(capped_cone_contact_radius(dd, R, half_angle))
    b = R * math.cos(half_angle)
    F = np.zeros_like(dd)
    sph = (a < b) & (a > 0)
    if np.any(sph):
        F[sph] = _sphere_force_t(a[sph] / R, dd[sph] / R, Es, R)
    cc = a >= b
    if np.any(cc):
        ac = a[cc]
        s = np.sqrt(np.maximum(ac * ac - b * b, 0.0))
        sa, ca = math.sin(half_angle), math.cos(half_angle)
        L = np.log((ac + R) / (s + R * sa))
        F[cc] = Es * ((R * R + ac * ac) * L - ac * R + R / sa * s
                      + ac * ac * ca / sa * np.arccos(np.minimum(b / ac, 1.0)))
    return F.reshape(np.shape(d)) if np.ndim(d) else float(F[0])


# Dimitriadis et al. 2002, Biophys. J. 82:2798, Eqs. (12) (bonded) and (13) (not bonded),
# incompressible layer (nu = 0.5), the coefficients as published (x^1..x^3 and the non-bonded
# x^4 follow from the paper's alpha0, beta0; the bonded x^4 term is printed +0.0975, the
# general expression gives -0.0975: afmcell uses the printed Eq. 12; tests check the rest).
_DIMITRIADIS = {True: (1.133, 1.283, 0.769, 0.0975), False: (0.884, 0.781, 0.386, 0.0048)}


def dimitriadis_correction(d, R, thickness, *, bonded=True):
    """Finite-thickness factor of Dimitriadis et al. 2002 for a paraboloid on a layer (nu=0.5).

    ``1 + c1 x + c2 x^2 + c3 x^3 + c4 x^4``, ``x = sqrt(R d)/h``; bonded layer (Eq. 12):
    ``c = (1.133, 1.283, 0.769, 0.0975)``; layer free to slide on the substrate (Eq. 13):
    ``c = (0.884, 0.781, 0.386, 0.0048)``. Valid for ``x`` up to about 1 (the paper's range).
    """
    _check_pos("tip_radius", R)
    _check_pos("thickness", thickness)
    x = np.sqrt(R * _depth(d)) / thickness
    c1, c2, c3, c4 = _DIMITRIADIS[bool(bonded)]
    return 1.0 + x * (c1 + x * (c2 + x * (c3 + x * c4)))


def hertz_thin_layer(d, E, R, thickness, *, bonded=True):
    """Hertz paraboloid on an incompressible layer of thickness ``h`` (Dimitriadis 2002) [N].

    ``F = 16/9 E sqrt(R) d^1.5 * dimitriadis_correction`` (nu = 0.5 is built into the
    coefficients, so it is not an argument).
    """
    return hertz_paraboloid(d, E, R, 0.5) * dimitriadis_correction(d, R, thickness,
                                                                    bonded=bonded)


def dimitriadis_bonded_coefficients(nu):
    """Series coefficients ``(c1..c4)`` of the bonded-layer factor at Poisson ratio ``nu``.

    Dimitriadis et al. 2002 (Biophys. J. 82:2798), general-``nu`` bonded case, from their fit
    of the Chen-Engel/Yang asymptotics: ``alpha0 = -(1.2876 - 1.4678 nu + 1.3442 nu^2)/(1 - nu)``,
    ``beta0 = (0.6387 - 1.0277 nu + 1.5164 nu^2)/(1 - nu)`` and

        c1 = -2 alpha0/pi,  c2 = 4 alpha0^2/pi^2,  c3 = -8/pi^3 (alpha0^3 + 4 pi^2 beta0/15),
        c4 = 16 alpha0/pi^4 (alpha0^3 + 3 pi^2 beta0/5).

    At ``nu = 0.5``: ``(1.133, 1.283, 0.769, -0.0975)`` (the printed Eq. 12 has ``+0.0975``).
    """
    if not 0.0 <= nu <= 0.5:
        raise ParameterError(f"Poisson's ratio must be in [0, 0.5] for the layer series, "
                             f"got {nu:g}")
    a = -(1.2876 - 1.4678 * nu + 1.3442 * nu * nu) / (1.0 - nu)
    b = (0.6387 - 1.0277 * nu + 1.5164 * nu * nu) / (1.0 - nu)
    pi = math.pi
    return (-2.0 * a / pi, 4.0 * a * a / pi**2,
            -8.0 / pi**3 * (a**3 + 4.0 * pi**2 * b / 15.0),
            16.0 * a / pi**4 * (a**3 + 3.0 * pi**2 * b / 5.0))


def dimitriadis_bonded_correction(d, R, thickness, nu):
    """Bonded-layer factor ``1 + c1 x + ... + c4 x^4`` at Poisson ratio ``nu``, ``x = sqrt(R d)/h``.

    Coefficients from :func:`dimitriadis_bonded_coefficients` (the paper's general expression,
    so its x^4 term at ``nu = 0.5`` is ``-0.0975``, not the printed ``+0.0975``). Valid for ``x``
    up to about 1.
    """
    _check_pos("tip_radius", R)
    _check_pos("thickness", thickness)
    x = np.sqrt(R * _depth(d)) / thickness
    c1, c2, c3, c4 = dimitriadis_bonded_coefficients(nu)
    return 1.0 + x * (c1 + x * (c2 + x * (c3 + x * c4)))


def hertz_bonded_layer(d, E, R, thickness, nu):
    """Paraboloid on a layer of thickness ``h`` bonded to a rigid base, any ``nu`` [N].

    ``F = 4/3 E/(1 - nu^2) sqrt(R) d^1.5 * dimitriadis_bonded_correction`` (Dimitriadis 2002).
    """
    return hertz_paraboloid(d, E, R, nu) * dimitriadis_bonded_correction(d, R, thickness, nu)


def _layer_compliance(y, nu):
    """``L(y)``, y = xi h: surface-compliance factor of a layer bonded to a rigid base.

    ``w(xi) = 2 (1 - nu^2)/E p(xi)/xi L(xi h)`` (Hankel transforms),
    ``L = (k sinh 2y - 2y)/(k cosh 2y + 2y^2 + (1 + k^2)/2)``, ``k = 3 - 4 nu``; L -> 1 for
    y -> oo (half-space), L ~ y (1 - 2 nu)/(2 (1 - nu)^2) for y -> 0 (thin compressible layer).
    """
    k = 3.0 - 4.0 * nu
    sech = 1.0 / np.cosh(np.minimum(2.0 * y, 700.0))
    return (k * np.tanh(2.0 * y) - 2.0 * y * sech) / (k + (2.0 * y * y + 0.5 * (1 + k * k)) * sech)


@functools.lru_cache(maxsize=8)
def _layer_kernel_nodes(nu, n, ymax):
    """Composite Gauss-Legendre nodes on ``[0, ymax]`` and weights times ``1 - L(y)``."""
    z, w = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0.0, ymax, n // 16 + 1)
    half = 0.5 * np.diff(edges)
    y = (edges[:-1, None] + half[:, None] * (z[None, :] + 1.0)).ravel()
    w = (half[:, None] * w[None, :]).ravel()
    return y, w * (1.0 - _layer_compliance(y, nu))


def _layer_kernel(u, nu, n=1600, ymax=40.0):
    """``K(u) = int_0^oo (1 - L(y)) cos(y u) dy`` (lengths in units of h), Gauss-Legendre.

    ``1 - L`` decays like ``y e^(-2y)``: ``ymax = 40`` leaves < 1e-30; 16-point panels of
    width 0.4 resolve ``cos(y u)`` for ``|u| <= 2a`` with ``a`` up to a few h.
    """
    y, wk = _layer_kernel_nodes(float(nu), n, ymax)
    return np.cos(np.multiply.outer(u, y)) @ wk


def _layer_kernel_pair(s, t, nu, n=1600, ymax=40.0):
    """``K(s_i - t_j) + K(s_i + t_j)`` for all i, j: the same quadrature as
    :func:`_layer_kernel`, summed through ``cos(y (s - t)) + cos(y (s + t)) = 2 cos(y s)
    cos(y t)``: ``len(s) + len(t)`` rows of cosines and one matrix product instead of
    ``2 len(s) len(t)`` rows (equal to rounding; tests/test_contact_models.py)."""
    y, wk = _layer_kernel_nodes(float(nu), n, ymax)
    cs = np.cos(np.multiply.outer(s, y))
    ct = cs if t is s else np.cos(np.multiply.outer(t, y))
    return 2.0 * (cs * wk) @ ct.T


def _layer_solve(a, nu, m):
    """Nystrom solution of the Fredholm equation for contact radius ``a`` (units of h, R = h)."""
    t, w = np.polynomial.legendre.leggauss(m)
    t, w = 0.5 * a * (t + 1.0), 0.5 * a * w
    ker = lambda s: _layer_kernel_pair(s, t, nu) * w / math.pi  # noqa: E731
    A = np.eye(m) - ker(t)
    g = np.stack([np.full(m, 2.0 / math.pi), 2.0 * t * t / math.pi], axis=1)
    phi = np.linalg.solve(A, g)
    edge = ker(np.array([a]))[0] @ phi + np.array([2.0 / math.pi, 2.0 * a * a / math.pi])
    d = edge[1] / edge[0]                     # phi(a) = 0: no edge singularity (smooth tip)
    F = math.pi * (w @ (d * phi[:, 0] - phi[:, 1]))   # / E*, with R = h = 1
    return d, F


def bonded_layer_factor_numeric(x, nu, *, m=48):
    """Slow reference: exact small-strain ``F / F_Hertz`` of a paraboloid on a bonded layer.

    Linear elasticity, frictionless paraboloid of radius ``R`` on a layer of thickness ``h``
    perfectly bonded to a rigid base, ``x = sqrt(R d)/h``. With Copson's representation
    ``p`` <- ``phi(t)`` on ``0 < t < a`` the mixed problem becomes the Fredholm equation
    ``phi(t) - 1/pi int_0^a phi(s) [K(t - s) + K(t + s)] ds = 2/pi (d - t^2/R)`` with the
    kernel of :func:`_layer_kernel`; ``F = pi E* int_0^a phi dt``; ``a`` from ``phi(a) = 0``.
    Solved by Gauss-Legendre Nystrom (``m`` nodes); ``a`` found by brentq on ``x``. Depends
    only on ``(x, nu)`` (scale-free); the independent check of :func:`dimitriadis_bonded_correction`.
    """
    from scipy import optimize

    if not (np.isfinite(x) and x > 0):
        raise ParameterError(f"x = sqrt(R d)/h must be positive, got {x!r}")
    if not 0.0 <= nu < 0.5:
        raise ParameterError(f"Poisson's ratio must be in [0, 0.5) here, got {nu:g}")
    xa = lambda a: math.sqrt(_layer_solve(a, nu, m)[0]) - x  # noqa: E731
    lo, hi = 0.5 * x, 2.0 * x
    while xa(hi) < 0:
        lo, hi = hi, 2.0 * hi
    a = optimize.brentq(xa, lo, hi, xtol=1e-12, rtol=1e-12)
    d, F = _layer_solve(a, nu, m)
    return F / (4.0 / 3.0 * d ** 1.5)


def sneddon_punch(d, E, profile_slope, nu=0.5, *, a_max):
    """Slow reference: Sneddon's general formulas (S1)/(S2) by quadrature, scalar ``d`` [m].

    ``profile_slope(r)`` is ``df/dr`` of the tip profile (rigid, axisymmetric, smooth or with
    kinks). The contact radius is found by brentq on (S1) in ``(0, a_max]``. Uses the
    substitution ``x = sin(theta)``, which removes the endpoint singularity.
    """
    import warnings

    from scipy import integrate, optimize

    if d <= 0:
        return 0.0
    Es = reduced_modulus(E, nu)

    def _int(a, weight):
        g = lambda th: a * profile_slope(a * math.sin(th)) * weight(math.sin(th))  # noqa: E731
        with warnings.catch_warnings():  # brentq probes near-singular a ~ R for the sphere
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            val, _ = integrate.quad(g, 0.0, math.pi / 2, limit=400, epsabs=0, epsrel=1e-12)
        return val

    depth = lambda a: _int(a, lambda x: 1.0) - d  # noqa: E731
    a = optimize.brentq(depth, 1e-30, a_max, xtol=1e-30, rtol=1e-14, maxiter=500)
    return 2.0 * Es * a * _int(a, lambda x: x * x)


# id -> (function, human name, geometry parameters it needs)
MODELS = {
    "hertz": (hertz_paraboloid, "Hertz paraboloid", ("tip_radius",)),
    "cone": (sneddon_cone, "Sneddon cone", ("half_angle",)),
    "sphere": (sneddon_sphere, "Sneddon sphere (exact)", ("tip_radius",)),
    "capped_cone": (capped_cone, "Sphere-capped cone", ("tip_radius", "half_angle")),
}
