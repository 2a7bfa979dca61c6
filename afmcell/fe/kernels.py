"""All numba-compiled kernels of afmcell, in one module.

Keeping every jitted function in this file avoids numba's cache holding stale code of a
callee edited in another file. Kernels take plain arrays and scalars, never raise, and return
a status code (0 = ok) where something can fail; the Python layer checks input and raises.
``fastmath`` is off everywhere. ``cache=True`` everywhere.

Sections:
  1. capsule gel material (charged polyelectrolyte gel, theory.md §2.4, fe_notes.md)
  2. element kernels, assembly and contact (the FE model)
  3. follower pressure (turgor on the envelope's inner face; H4b)
  4. JIT accounting (plain Python: how long numba spent compiling or loading from its cache)
"""

from __future__ import annotations

import contextlib
import time

import numba.core.event as _nev
import numpy as np
from numba import njit

JIT = dict(cache=True, nogil=True, fastmath=False)


# =====================================================================================
# Section 1: capsule gel material
# =====================================================================================

# Parameter vector of the gel material, ``prm`` (float64[6]), all normalised by kT/v_w except
# ``scale``: prm = [n = N v_w, chi, a = |z0| C0 v_w, c = c0 v_w, lambda0, scale = kT/v_w (Pa)].
# The deformation gradient F' is measured from the free-swollen state (A.12: F = lambda0 F');
# components in any orthonormal frame, e.g. axisymmetric (r, z, theta) with F'_thth = r/R.
# Status codes: 0 ok, 1 non-finite input, 2 det F' <= 0 (inverted), 3 J <= 1 (at or past the
# dry state), 4 non-finite result.

GEL_OK = 0
GEL_NONFINITE_INPUT = 1
GEL_INVERTED = 2
GEL_DRY = 3
GEL_NONFINITE_OUTPUT = 4


_GEL_RODD = np.array([1.0 / (2.0 * k + 1.0) for k in range(1, 41)])  # 1/3, 1/5, ..., 1/81


@njit(**JIT)
def _gel_H(x):
    """H(x) = -log1p(-x) - x - x^2/2 = sum_{k>=3} x^k/k, 0 <= x < 1. For x <= 1/2, with
    y = x/(2-x) <= 1/3: -log1p(-x) = 2 atanh(y), and 2y - x - x^2/2 = x^3/(2(2-x)) exactly, so
    H = x^3/(2(2-x)) + 2 sum_{k>=1} y^(2k+1)/(2k+1): positive terms, ratio y^2 <= 1/9."""
    if x > 0.5:
        return -np.log1p(-x) - x - 0.5 * x * x
    y = x / (2.0 - x)
    y2 = y * y
    p = y * y2
    s = 0.0
    for k in range(40):
        t = p * _GEL_RODD[k]
        s += t
        if t <= 1e-17 * s:
            break
        p *= y2
    return 0.5 * x * x * x / (2.0 - x) + 2.0 * s


@njit(**JIT)
def _gel_ppol(J, Jm1, x, chi, H):
    """Normalised Pi_pol (A.21) and dPi_pol/dJ, given x = 1/J and H(x)."""
    if x > 0.5:
        ppol = np.log(J) - np.log(Jm1) - x - chi * x * x
    else:
        ppol = (0.5 - chi) * x * x + H
    return ppol, -1.0 / (J * J * Jm1) + 2.0 * chi * x * x * x


@njit(**JIT)
def _gel_pion(Jm1, a, c):
    """Normalised Pi_ion (A.23) and dPi_ion/dJ (rationalised)."""
    if a > 0.0:
        q = a / Jm1
        S = np.hypot(q, 2.0 * c)
        return q * (q / (S + 2.0 * c)), -(q / Jm1) * (q / S)
    return 0.0, 0.0


@njit(**JIT)
def _gel_pi(J, Jm1, chi, a, c):
    """Normalised Pi(J) = Pi_pol + Pi_ion (A.21 + A.23) and dPi/dJ."""
    x = 1.0 / J
    H = _gel_H(x) if x <= 0.5 else 0.0
    ppol, dpol = _gel_ppol(J, Jm1, x, chi, H)
    pion, dion = _gel_pion(Jm1, a, c)
    return ppol + pion, dpol + dion


@njit(**JIT)
def _gel_fvol_H(J, Jm1, x, chi, a, c, H):
    """Normalised volumetric energy f_pol + W_ion (d/dJ = -Pi), up to a constant, given H(x).
    f_pol = (J-1) ln(1-1/J) + 1 - chi/J = x/2 + x^2/2 - (1-x) H/x - chi x for x <= 1/2
    (x/2 dominates: no cancellation)."""
    if x > 0.5:
        f = Jm1 * (np.log(Jm1) - np.log(J)) + 1.0 - chi * x
    else:
        f = 0.5 * x + 0.5 * x * x - (1.0 - x) * (H / x) - chi * x
    if a > 0.0:
        if c > 0.0:
            b = 2.0 * c * Jm1
            S = np.hypot(a, b)
            if a >= b:
                ash = np.log(a + S) - np.log(b)
            else:
                ash = np.arcsinh(a / b)
            f += a * ash - a * a / (S + b)
        else:
            f += -a * np.log(Jm1)
    return f


@njit(**JIT)
def _gel_fvol(J, Jm1, chi, a, c):
    """Normalised volumetric energy f_pol + W_ion (d/dJ = -Pi), up to a constant."""
    x = 1.0 / J
    H = _gel_H(x) if x <= 0.5 else 0.0
    return _gel_fvol_H(J, Jm1, x, chi, a, c, H)


@njit(**JIT)
def _gel_vol(J, Jm1, chi, a, c):
    """(Pi, dPi/dJ, f_pol + W_ion), normalised, sharing one evaluation of H(1/J) and, with
    salt (c > 0), one hypot and one logarithm for Pi_ion and W_ion (the element kernel's form;
    equal to :func:`_gel_pi` and :func:`_gel_fvol` to round-off: hypot(a/(J-1), 2c) =
    hypot(a, b)/(J-1) with b = 2c(J-1); asinh(a/b) = ln((a + S)/b) for a >= b, and
    log1p(t + t^2/(1 + S/b)) with t = a/b < 1, S = hypot(a, b))."""
    x = 1.0 / J
    H = _gel_H(x) if x <= 0.5 else 0.0
    ppol, dpol = _gel_ppol(J, Jm1, x, chi, H)
    if not (a > 0.0 and c > 0.0):
        pion, dion = _gel_pion(Jm1, a, c)
        return ppol + pion, dpol + dion, _gel_fvol_H(J, Jm1, x, chi, a, c, H)
    if x > 0.5:
        f = Jm1 * (np.log(Jm1) - np.log(J)) + 1.0 - chi * x
    else:
        f = 0.5 * x + 0.5 * x * x - (1.0 - x) * (H / x) - chi * x
    b = 2.0 * c * Jm1
    S = np.hypot(a, b)
    q = a / Jm1
    Sq = S / Jm1
    pion = q * (q / (Sq + 2.0 * c))
    dion = -(q / Jm1) * (q / Sq)
    if a >= b:
        rr = (a + S) / b
        ash = np.log(rr) if rr < 1e300 else np.log(a + S) - np.log(b)
    else:
        t = a / b
        ash = np.log1p(t + t * t / (1.0 + S / b))
    f += a * ash - a * a / (S + b)
    return ppol + pion, dpol + dion, f


@njit(**JIT)
def _gel_kin(F, lam0, Fd, Fi):
    """Dry-state F = lam0 F' into Fd, its inverse into Fi; returns (J, J - 1, status)."""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(F[i, j]):
                return 0.0, 0.0, GEL_NONFINITE_INPUT
    for i in range(3):
        for j in range(3):
            Fd[i, j] = lam0 * F[i, j]
    c00 = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    c01 = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    c02 = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    det = F[0, 0] * c00 + F[0, 1] * c01 + F[0, 2] * c02
    if not det > 0.0:
        return 0.0, 0.0, GEL_INVERTED
    J = lam0 * lam0 * lam0 * det
    Jm1 = J - 1.0
    if not Jm1 > 0.0:
        return J, Jm1, GEL_DRY
    s = 1.0 / (lam0 * det)
    Fi[0, 0] = c00 * s
    Fi[1, 0] = c01 * s
    Fi[2, 0] = c02 * s
    Fi[0, 1] = (F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]) * s
    Fi[1, 1] = (F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]) * s
    Fi[2, 1] = (F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]) * s
    Fi[0, 2] = (F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]) * s
    Fi[1, 2] = (F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]) * s
    Fi[2, 2] = (F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]) * s
    return J, Jm1, GEL_OK


@njit(**JIT)
def gel_point(F, prm, tau, cs, P, A):
    """Capsule gel at one point; see :func:`gel_point_ws` (this one allocates its workspace)."""
    return gel_point_ws(F, prm, tau, cs, P, A, np.empty((2, 3, 3)))


@njit(**JIT)
def gel_point_ws(F, prm, tau, cs, P, A, wk):
    """Capsule gel at one point (A.11-A.13, fe_notes.md), swollen reference.

    Writes the Kirchhoff stress ``tau`` (3x3, Pa, per swollen reference volume; Cauchy = tau/J'),
    the spatial tangent ``cs`` (3x3x3x3) of the Truesdell rate of tau, the first Piola stress
    ``P`` (3x3) and the total-Lagrangian tangent ``A[i,J,k,L] = dP_iJ/dF'_kL``. ``wk`` is a
    (2, 3, 3) float64 workspace (no allocation inside). Returns a status; on status != 0 the
    outputs are left untouched.
    """
    nv, chi, a, c, lam0, scale = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    Fd, Fi = wk[0], wk[1]
    J, Jm1, st = _gel_kin(F, lam0, Fd, Fi)
    if st != GEL_OK:
        return st
    pi, dpi = _gel_pi(J, Jm1, chi, a, c)
    Jp = J * pi
    k1 = -Jp - J * J * dpi      # J f' + J^2 f''
    k2 = nv + Jp                # Nv - J f'
    s3 = scale / (lam0 * lam0 * lam0)
    sP = scale / (lam0 * lam0)
    sA = scale / lam0
    for i in range(3):
        for j in range(3):
            b = 0.0
            for k in range(3):
                b += Fd[i, k] * Fd[j, k]
            dij = 1.0 if i == j else 0.0
            tau[i, j] = s3 * (nv * (b - dij) - Jp * dij)
            P[i, j] = sP * (nv * (Fd[i, j] - Fi[j, i]) - Jp * Fi[j, i])
    a1, a2 = sA * k2, sA * k1
    for i in range(3):
        for j in range(3):
            f_ji = a2 * Fi[j, i]
            for k in range(3):
                f_jk = a1 * Fi[j, k]
                for l in range(3):
                    cs[i, j, k, l] = 0.0
                    A[i, j, k, l] = Fi[l, i] * f_jk + f_ji * Fi[l, k]
    c1, c2, an = s3 * k1, s3 * k2, sA * nv
    for i in range(3):
        for k in range(3):
            A[i, k, i, k] += an                     # nv d_ik d_JL
            cs[i, i, k, k] += c1                    # k1 d_ij d_kl
            cs[i, k, i, k] += c2                    # k2 d_ik d_jl
            cs[i, k, k, i] += c2                    # k2 d_il d_jk
    for i in range(3):
        for j in range(3):
            if not (np.isfinite(tau[i, j]) and np.isfinite(P[i, j])):
                return GEL_NONFINITE_OUTPUT
    return GEL_OK


@njit(**JIT)
def gel_energy(F, prm):
    """Strain energy per swollen reference volume W'(F') = W(lambda0 F')/lambda0^3 [Pa],
    up to a constant (network + mixing + ionic potential). Returns (W, status)."""
    nv, chi, a, c, lam0, scale = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    wk = np.empty((2, 3, 3))
    Fd = wk[0]
    J, Jm1, st = _gel_kin(F, lam0, Fd, wk[1])
    if st != GEL_OK:
        return np.nan, st
    I1 = 0.0
    for i in range(3):
        for j in range(3):
            I1 += Fd[i, j] * Fd[i, j]
    w = 0.5 * nv * (I1 - 3.0 - 2.0 * np.log(J)) + _gel_fvol(J, Jm1, chi, a, c)
    w *= scale / (lam0 * lam0 * lam0)
    if not np.isfinite(w):
        return w, GEL_NONFINITE_OUTPUT
    return w, GEL_OK


@njit(**JIT)
def gel_batch(Fs, prm, taus, css, Ps, As, status):
    """gel_point over many points (Fs: n x 3 x 3); status[n]. Returns the number of failures."""
    nbad = 0
    wk = np.empty((2, 3, 3))
    for e in range(Fs.shape[0]):
        status[e] = gel_point_ws(Fs[e], prm, taus[e], css[e], Ps[e], As[e], wk)
        if status[e] != 0:
            nbad += 1
    return nbad


@njit(**JIT)
def gel_batch_energy(Fs, prm, W, status):
    """gel_energy over many points. Returns the number of failures."""
    nbad = 0
    for e in range(Fs.shape[0]):
        W[e], status[e] = gel_energy(Fs[e], prm)
        if status[e] != 0:
            nbad += 1
    return nbad


@njit(**JIT)
def gel_pi_batch(J, Jm1, chi, a, c, pi, dpi):
    """Normalised Pi(J) and dPi/dJ over arrays (for tests against the numpy twin)."""
    for e in range(J.shape[0]):
        pi[e], dpi[e] = _gel_pi(J[e], Jm1[e], chi, a, c)


@njit(**JIT)
def _isotropic_tangent(D, lam, mu):
    """``D (4, 4)`` in (rr, zz, thth, rz) Voigt order, engineering shear: ``lam`` on the
    normal block, ``+ 2 mu`` on its diagonal, ``mu`` for shear (both materials' tangents)."""
    for i in range(4):
        for j in range(4):
            D[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            D[i, j] = lam
        D[i, i] += 2.0 * mu
    D[3, 3] = mu


@njit(**JIT)
def gel_axi(prm, frr, frz, fzr, fzz, ftt, tau, D):
    """Compact axisymmetric form of :func:`gel_point` for element loops (no allocation).

    F' = [[frr, frz, 0], [fzr, fzz, 0], [0, 0, ftt]] from the free-swollen state. Writes the
    Kirchhoff stress ``tau`` = (rr, zz, tt, rz) [Pa, per swollen volume] and the 4x4 Voigt spatial
    tangent ``D`` (same order, engineering shear: D[3, 3] = n - J f'). Returns (W', J', status)
    with W' the energy per swollen volume (up to a constant) and the status codes above.
    """
    W, Jp, st, k1, k2 = gel_axi_lm(prm, frr, frz, fzr, fzz, ftt, tau)
    if st == GEL_OK or st == GEL_NONFINITE_OUTPUT:
        _isotropic_tangent(D, k1, k2)
    return W, Jp, st


@njit(**JIT)
def gel_axi_lm(prm, frr, frz, fzr, fzz, ftt, tau):
    """:func:`gel_axi` with the tangent as its two scalars: returns (W', J', status, k1, k2),
    ``D = _isotropic_tangent(k1, k2)`` (k1 = J f' + J^2 f'', k2 = n - J f', both x kT/v_w/lam0^3)."""
    nv, chi, a, c, lam0, scale = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    if not (np.isfinite(frr) and np.isfinite(frz) and np.isfinite(fzr) and np.isfinite(fzz)
            and np.isfinite(ftt)):
        return np.nan, np.nan, GEL_NONFINITE_INPUT, 0.0, 0.0
    J2 = frr * fzz - frz * fzr
    Jp = J2 * ftt
    if not (Jp > 0.0 and ftt > 0.0):
        return np.nan, Jp, GEL_INVERTED, 0.0, 0.0
    l2 = lam0 * lam0
    J = l2 * lam0 * Jp
    Jm1 = J - 1.0
    if not Jm1 > 0.0:
        return np.nan, Jp, GEL_DRY, 0.0, 0.0
    pi, dpi, fv = _gel_vol(J, Jm1, chi, a, c)
    s3 = scale / (l2 * lam0)
    Jpi = J * pi
    k1 = s3 * (-Jpi - J * J * dpi)
    k2 = s3 * (nv + Jpi)
    mun = s3 * nv
    jf1 = -s3 * Jpi
    brr = l2 * (frr * frr + frz * frz)
    bzz = l2 * (fzr * fzr + fzz * fzz)
    btt = l2 * ftt * ftt
    tau[0] = mun * (brr - 1.0) + jf1
    tau[1] = mun * (bzz - 1.0) + jf1
    tau[2] = mun * (btt - 1.0) + jf1
    tau[3] = mun * l2 * (frr * fzr + frz * fzz)
    W = s3 * (0.5 * nv * (brr + bzz + btt - 3.0 - 2.0 * np.log(J)) + fv)
    if not (np.isfinite(W) and np.isfinite(tau[0]) and np.isfinite(tau[1])
            and np.isfinite(tau[2]) and np.isfinite(k1 + 2.0 * k2)):
        return W, Jp, GEL_NONFINITE_OUTPUT, k1, k2
    return W, Jp, GEL_OK, k1, k2


@njit(**JIT)
def gel_axi_batch(F5, prm, taus, Ds, W, status):
    """gel_axi over rows of F5 = (frr, frz, fzr, fzz, ftt). Returns the number of failures."""
    nbad = 0
    for e in range(F5.shape[0]):
        W[e], _, status[e] = gel_axi(prm, F5[e, 0], F5[e, 1], F5[e, 2], F5[e, 3], F5[e, 4],
                                     taus[e], Ds[e])
        if status[e] != 0:
            nbad += 1
    return nbad


@njit(**JIT)
def gel_bench_baseline(Fs, out):
    """Benchmark baseline: b = F F^T per point (same memory traffic pattern, trivial work)."""
    for e in range(Fs.shape[0]):
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += Fs[e, i, k] * Fs[e, j, k]
                out[e, i, j] = s
    return 0


@njit(**JIT)
def gel_bench_noop(F, out):
    """Benchmark baseline for the per-call cost: a jitted call that does nothing useful."""
    out[0, 0] = F[0, 0]
    return 0


# (end of section 1)


# =====================================================================================
# Section 2: element kernels, assembly and contact
# =====================================================================================

# Material codes understood by the element kernel (afmcell/fe/materials.py builds ``props``):
#   MAT_NEOHOOKE = 0: compressible neo-Hookean, props = (lambda, mu) [Pa]
#       W = mu/2 (I1 - 3 - 2 ln J) + lambda/2 (ln J)^2; same small-strain E, nu as Hooke.
#   MAT_GEL = 1: the capsule gel of Section 1 (gel_axi, H3), props = its prm + (W_ref,) so that
#       the energy is zero in the free-swollen state (keeps the line search's energy small).
#   (Section 1 is checked against the independent numpy twin afmcell/physics/gel_numpy.py.)
# Both have the form tau = mu_n (b - I) + J f'(J) I, whose spatial (Kirchhoff) tangent is
#   c = (J f' + J^2 f'') I(x)I + (mu_n - J f') (d_ik d_jl + d_il d_jk),
# so the 4x4 Voigt matrix (rr, zz, tt, rz; engineering shear) has one form (gel_axi builds its own).
MAT_NEOHOOKE = 0
MAT_GEL = 1

TWO_PI = 2.0 * np.pi


@njit(**JIT)
def _material_lm(code, props, frr, frz, fzr, fzz, ftt, tau):
    """Energy per reference volume and Kirchhoff stress ``tau`` (rr, zz, tt, rz); the tangent
    as its two scalars, ``D = _isotropic_tangent(lam, mu)``.

    Returns (W, J, status, lam, mu); status 0 ok, 1 inverted (J <= 0), 2 past the dry barrier.
    """
    J2 = frr * fzz - frz * fzr
    J = J2 * ftt
    if not (J > 0.0 and ftt > 0.0 and J2 > 0.0):
        return np.inf, J, 1, 0.0, 0.0
    if code == MAT_GEL:  # Section 1 (H3): prm = (n, chi, a, c, lambda0, kT/v_w), W_ref
        W, Jp, st, k1, k2 = gel_axi_lm(props, frr, frz, fzr, fzz, ftt, tau)
        if st != 0:
            return np.inf, Jp, 1 if st == GEL_INVERTED else 2, 0.0, 0.0
        return W - props[6], Jp, 0, k1, k2
    # MAT_NEOHOOKE
    brr = frr * frr + frz * frz
    bzz = fzr * fzr + fzz * fzz
    brz = frr * fzr + frz * fzz
    btt = ftt * ftt
    lam = props[0]
    mun = props[1]
    lnJ = np.log(J)
    jf1 = lam * lnJ
    jf2 = lam * (1.0 - lnJ)
    W = 0.5 * mun * (brr + bzz + btt - 3.0 - 2.0 * lnJ) + 0.5 * lam * lnJ * lnJ
    # tau = mu_n (b - I) + J f' I
    tau[0] = mun * (brr - 1.0) + jf1
    tau[1] = mun * (bzz - 1.0) + jf1
    tau[2] = mun * (btt - 1.0) + jf1
    tau[3] = mun * brz
    return W, J, 0, jf1 + jf2, mun - jf1


@njit(**JIT)
def _material(code, props, frr, frz, fzr, fzz, ftt, tau, D):
    """:func:`_material_lm` with the 4x4 Voigt tangent ``D`` written out: (W, J, status)."""
    W, J, st, lam, mu = _material_lm(code, props, frr, frz, fzr, fzz, ftt, tau)
    if st == 0:
        _isotropic_tangent(D, lam, mu)
    return W, J, st


@njit(**JIT)
def material_point(code, props, F5):
    """Test helper: (W, tau(4), D(4,4), status) at F5 = (Frr, Frz, Fzr, Fzz, Ftt)."""
    tau = np.zeros(4)
    D = np.zeros((4, 4))
    W, J, st = _material(code, props, F5[0], F5[1], F5[2], F5[3], F5[4], tau, D)
    return W, tau, D, st


@njit(**JIT)
def elements_kernel(X, u, elems, mat, mcode, mprops, N, dN, w, emap, R, data, mode, jmin):
    """Energy (return), residual ``R`` and tangent ``data`` of all elements, in place.

    Total Lagrangian on the reference mesh ``X``; stress and tangent are pushed forward
    (Kirchhoff stress, spatial tangent, spatial B with the hoop term N / r), which is the
    same discrete operator as the nominal-stress form. ``mode``: 0 energy, 1 + residual,
    2 + tangent. ``jmin[0]`` receives the minimum J; returns (energy, status, bad element).

    Both materials' spatial tangents are isotropic, ``D = lam 1 (x) 1 + mu (2 I)`` on the
    normal block and ``mu`` in shear, so ``B^T D B`` is formed per node pair (a, b >= a) from
    the two scalars as the 2x2 block (rr, rz; zr, zz), with the geometric stiffness folded in:
    about 2.5x fewer operations than the dense 4x18 product ``B^T D B`` it replaced (the same
    operator, equal to round-off: tests/test_fe_kernel_blocks.py compares it with that product).
    """
    m = elems.shape[0]
    ngp = w.shape[0]
    xe = np.empty((9, 2))
    ue = np.empty((9, 2))
    dNdX = np.empty((9, 2))
    xs = np.empty(9)        # d N_a / dr (current), d N_a / dz, N_a / r, and premultiplied
    ys = np.empty(9)
    ns = np.empty(9)
    ss = np.empty(9)
    c_a1 = np.empty(9)
    c_a2 = np.empty(9)
    c_p = np.empty(9)
    c_q = np.empty(9)
    c_s = np.empty(9)
    c_mx = np.empty(9)
    c_my = np.empty(9)
    c_z1 = np.empty(9)
    c_z2 = np.empty(9)
    tau = np.empty(4)
    fe = np.empty(18)
    Krr = np.empty((9, 9))
    Krz = np.empty((9, 9))
    Kzr = np.empty((9, 9))
    Kzz = np.empty((9, 9))
    energy = 0.0
    jm = np.inf
    for e in range(m):
        code = mcode[mat[e]]
        props = mprops[mat[e]]
        for a in range(9):
            n = elems[e, a]
            xe[a, 0] = X[n, 0]
            xe[a, 1] = X[n, 1]
            ue[a, 0] = u[2 * n]
            ue[a, 1] = u[2 * n + 1]
        if mode >= 1:
            fe[:] = 0.0
        if mode >= 2:
            Krr[:, :] = 0.0
            Krz[:, :] = 0.0
            Kzr[:, :] = 0.0
            Kzz[:, :] = 0.0
        for g in range(ngp):
            j00 = 0.0
            j01 = 0.0
            j10 = 0.0
            j11 = 0.0
            R0 = 0.0
            ur = 0.0
            for a in range(9):
                j00 += xe[a, 0] * dN[g, a, 0]
                j01 += xe[a, 0] * dN[g, a, 1]
                j10 += xe[a, 1] * dN[g, a, 0]
                j11 += xe[a, 1] * dN[g, a, 1]
                R0 += N[g, a] * xe[a, 0]
                ur += N[g, a] * ue[a, 0]
            det0 = j00 * j11 - j01 * j10
            if not det0 > 0.0:
                return np.inf, 3, e
            i00 = j11 / det0
            i01 = -j01 / det0
            i10 = -j10 / det0
            i11 = j00 / det0
            frr = 1.0
            frz = 0.0
            fzr = 0.0
            fzz = 1.0
            for a in range(9):
                dNdX[a, 0] = dN[g, a, 0] * i00 + dN[g, a, 1] * i10
                dNdX[a, 1] = dN[g, a, 0] * i01 + dN[g, a, 1] * i11
                frr += ue[a, 0] * dNdX[a, 0]
                frz += ue[a, 0] * dNdX[a, 1]
                fzr += ue[a, 1] * dNdX[a, 0]
                fzz += ue[a, 1] * dNdX[a, 1]
            ftt = 1.0 + ur / R0
            W, J, st, lam, mu = _material_lm(code, props, frr, frz, fzr, fzz, ftt, tau)
            if st != 0:
                return np.inf, st, e
            if J < jm:
                jm = J
            dV = TWO_PI * R0 * det0 * w[g]
            energy += W * dV
            if mode == 0:
                continue
            dF = frr * fzz - frz * fzr
            f00 = fzz / dF
            f01 = -frz / dF
            f10 = -fzr / dF
            f11 = frr / dF
            r = R0 + ur
            t0 = tau[0] * dV
            t1 = tau[1] * dV
            t2 = tau[2] * dV
            t3 = tau[3] * dV
            for a in range(9):
                x = dNdX[a, 0] * f00 + dNdX[a, 1] * f10
                y = dNdX[a, 0] * f01 + dNdX[a, 1] * f11
                nr = N[g, a] / r
                xs[a] = x
                ys[a] = y
                ns[a] = nr
                fe[2 * a] += x * t0 + nr * t2 + y * t3
                fe[2 * a + 1] += y * t1 + x * t3
            if mode < 2:
                continue
            lv = lam * dV
            mv = mu * dV
            for a in range(9):
                x = xs[a]
                y = ys[a]
                nr = ns[a]
                gx = t0 * x + t3 * y
                gy = t3 * x + t1 * y
                ss[a] = x + nr
                c_a1[a] = lv * (x + nr)
                c_a2[a] = lv * y
                c_mx[a] = mv * x
                c_my[a] = mv * y
                c_p[a] = 2.0 * mv * x + gx
                c_q[a] = mv * y + gy
                c_s[a] = 2.0 * mv * nr + t2 * nr
                c_z1[a] = lv * y + 2.0 * mv * y + gy
                c_z2[a] = mv * x + gx
            for a in range(9):
                a1 = c_a1[a]
                a2 = c_a2[a]
                p_ = c_p[a]
                q_ = c_q[a]
                s_ = c_s[a]
                mx = c_mx[a]
                my = c_my[a]
                z1 = c_z1[a]
                z2 = c_z2[a]
                for b in range(a, 9):
                    Krr[a, b] += a1 * ss[b] + p_ * xs[b] + q_ * ys[b] + s_ * ns[b]
                    Krz[a, b] += a1 * ys[b] + my * xs[b]
                    Kzr[a, b] += a2 * ss[b] + mx * ys[b]
                    Kzz[a, b] += z1 * ys[b] + z2 * xs[b]
        if mode >= 1:
            for a in range(9):
                n = elems[e, a]
                R[2 * n] += fe[2 * a]
                R[2 * n + 1] += fe[2 * a + 1]
        if mode >= 2:
            for a in range(9):
                i = 2 * a
                for b in range(a, 9):
                    j = 2 * b
                    v = Krr[a, b]
                    data[emap[e, i, j]] += v
                    v = Krz[a, b]
                    data[emap[e, i, j + 1]] += v
                    data[emap[e, j + 1, i]] += v
                    v = Kzz[a, b]
                    data[emap[e, i + 1, j + 1]] += v
                    if b != a:
                        data[emap[e, j, i]] += Krr[a, b]
                        v = Kzr[a, b]
                        data[emap[e, i + 1, j]] += v
                        data[emap[e, j, i + 1]] += v
                        data[emap[e, j + 1, i + 1]] += Kzz[a, b]
    jmin[0] = jm
    return energy, 0, -1


@njit(**JIT)
def tip_distance(r, z, zapex, Rt, sa, ca):
    """Signed distance from (r, z) to the sphere-capped cone (positive outside the tip).

    Apex on the axis at ``zapex``, cap radius ``Rt``, cone half-angle with sin/cos ``sa, ca``.
    Returns (d, n_r, n_z, kappa): unit normal = grad d (pointing away from the tip) and the
    curvature factor of the Hessian, Hess d = kappa (I - n n^T) (1/|x - c| on the cap, 0 on
    the cone). The profile is C1, so d and n are continuous across the cap-cone junction.
    """
    zc = zapex + Rt
    vr = r
    vz = z - zc
    if vr * sa + vz * ca <= 0.0:  # within the cap's sector
        L = np.sqrt(vr * vr + vz * vz)
        if L <= 0.0:
            return -Rt, 0.0, -1.0, 0.0
        return L - Rt, vr / L, vz / L, 1.0 / L
    # cone line through B = c + Rt (ca, -sa), outward normal m = (ca, -sa)
    d = vr * ca - vz * sa - Rt
    return d, ca, -sa, 0.0


@njit(**JIT)
def _edge_point(X, u, edges, eN, edN, ew, e, g, r0=0.0):
    """Reference area weight and current position of Gauss point g of edge e."""
    X0r = 0.0
    tr = 0.0
    tz = 0.0
    xr = 0.0
    xz = 0.0
    for a in range(3):
        n = edges[e, a]
        X0r += eN[g, a] * X[n, 0]
        tr += edN[g, a] * X[n, 0]
        tz += edN[g, a] * X[n, 1]
        xr += eN[g, a] * (X[n, 0] + u[2 * n])
        xz += eN[g, a] * (X[n, 1] + u[2 * n + 1])
    return TWO_PI * (X0r + r0) * np.sqrt(tr * tr + tz * tz) * ew[g], xr, xz


@njit(**JIT)
def contact_kernel(X, u, edges, eN, edN, ew, eW, sidx, gpos, gnodes, garea, zapex, Rt, sa,
                   ca, lam, eps, gmap, emap, R, data, mode, pres, gap, G, dG, kscale=1.0,
                   r0=0.0):
    """Augmented-Lagrangian frictionless contact of the rigid tip, weighted nodal gaps.

    Each surface node ``s`` carries a weighted mean signed distance
    ``gbar_s = (1/A_s) int W_s d(x) dA0`` (``W_s`` the piecewise-linear hat of ``s`` on the
    half-edges, ``A_s = int W_s dA0``), integrated with Gauss points on both half-edges (so the
    tip cannot slip between nodes), and one pressure ``t_s = max(0, lam_s - eps_s gbar_s)``
    (one constraint per node: no over-constraint, no pressure oscillation between Gauss
    points). Energy ``sum_s A_s / (2 eps_s) (t_s^2 - lam_s^2)``; residual ``-t_s dG_s/du``;
    tangent ``(eps_s / A_s) dG_s dG_s^T - t_s int W_s N_a N_b kappa (I - n n^T) dA0`` (the
    second, negative term is the curvature of the cap). ``gnodes (ns, 5)`` are the nodes of
    the two edges around ``s`` (-1 padded), ``gpos (k, 3, 3)`` the slot of edge node b in the
    group of edge node a, ``gmap (ns, 10, 10)`` CSR positions of the group. ``G``, ``dG`` are
    scratch. Fills ``pres`` (t_s) and ``gap`` (gbar_s); returns (energy, force on the tip
    along +z, number of active nodes). ``kscale`` scales the curvature term of the tangent
    only (1: exact tangent; < 1: a modified Newton that keeps the residual exact). ``r0 > 0``
    weights the gaps by ``2 pi (R + r0) dS`` instead of the area ``2 pi R dS``, so that the
    axis node's gap does not lose its weight at R = 0 (the pressures are then per weighted
    area; the force on the tip stays the exact reaction).
    """
    k = edges.shape[0]
    ng = ew.shape[0]
    ns = G.shape[0]
    for s in range(ns):
        G[s] = 0.0
        for i in range(10):
            dG[s, i] = 0.0
    for e in range(k):
        for g in range(ng):
            dA, xr, xz = _edge_point(X, u, edges, eN, edN, ew, e, g, r0)
            d, nr, nz, kap = tip_distance(xr, xz, zapex, Rt, sa, ca)
            for a in range(3):
                wa = eW[g, a] * dA
                if wa == 0.0:
                    continue
                s = sidx[e, a]
                G[s] += wa * d
                for b in range(3):
                    sl = gpos[e, a, b]
                    dG[s, 2 * sl] += wa * eN[g, b] * nr
                    dG[s, 2 * sl + 1] += wa * eN[g, b] * nz
    energy = 0.0
    nact = 0
    for s in range(ns):
        gb = G[s] / garea[s]
        gap[s] = gb
        t = lam[s] - eps[s] * gb
        if t > 0.0:
            pres[s] = t
            nact += 1
            energy += garea[s] * (t * t - lam[s] * lam[s]) / (2.0 * eps[s])
            if mode >= 1:
                for i in range(5):
                    n = gnodes[s, i]
                    if n < 0:
                        continue
                    R[2 * n] -= t * dG[s, 2 * i]
                    R[2 * n + 1] -= t * dG[s, 2 * i + 1]
            if mode >= 2:
                c = eps[s] / garea[s]
                for i in range(10):
                    if gnodes[s, i // 2] < 0:
                        continue
                    for j in range(10):
                        if gnodes[s, j // 2] < 0:
                            continue
                        data[gmap[s, i, j]] += c * dG[s, i] * dG[s, j]
        else:
            pres[s] = 0.0
            energy -= garea[s] * lam[s] * lam[s] / (2.0 * eps[s])
    # force on the tip and the curvature part of the tangent, per edge
    fz = 0.0
    Ke = np.empty((6, 6))
    for e in range(k):
        tmax = max(pres[sidx[e, 0]], pres[sidx[e, 1]], pres[sidx[e, 2]])
        if tmax <= 0.0:
            continue
        Ke[:, :] = 0.0
        for g in range(ng):
            dA, xr, xz = _edge_point(X, u, edges, eN, edN, ew, e, g, r0)
            d, nr, nz, kap = tip_distance(xr, xz, zapex, Rt, sa, ca)
            tw = 0.0
            for a in range(3):
                tw += pres[sidx[e, a]] * eW[g, a]
            fz -= tw * nz * dA
            if mode < 2 or kap == 0.0 or tw == 0.0:
                continue
            kk = kap * kscale
            k00 = -tw * kk * (1.0 - nr * nr) * dA
            k01 = tw * kk * nr * nz * dA
            k11 = -tw * kk * (1.0 - nz * nz) * dA
            for a in range(3):
                for b in range(3):
                    sab = eN[g, a] * eN[g, b]
                    Ke[2 * a, 2 * b] += k00 * sab
                    Ke[2 * a, 2 * b + 1] += k01 * sab
                    Ke[2 * a + 1, 2 * b] += k01 * sab
                    Ke[2 * a + 1, 2 * b + 1] += k11 * sab
        if mode >= 2:
            for i in range(6):
                for j in range(6):
                    data[emap[e, i, j]] += Ke[i, j]
    return energy, fz, nact


@njit(**JIT)
def scatter_edges(Kedge, emap, data):
    """Add edge matrices ``Kedge (k, 6, 6)`` into CSR ``data`` through ``emap``."""
    for e in range(Kedge.shape[0]):
        for i in range(6):
            for j in range(6):
                data[emap[e, i, j]] += Kedge[e, i, j]


@njit(**JIT)
def csr_element_map(indptr, indices, dofs):
    """Positions in CSR ``data`` of every (i, j) pair of each row of ``dofs (m, k)``."""
    m, kk = dofs.shape
    out = np.empty((m, kk, kk), dtype=np.int64)
    for e in range(m):
        for i in range(kk):
            row = dofs[e, i]
            lo = indptr[row]
            hi = indptr[row + 1]
            for j in range(kk):
                col = dofs[e, j]
                # binary search in the sorted column indices of the row
                a = lo
                b = hi - 1
                pos = -1
                while a <= b:
                    mid = (a + b) // 2
                    v = indices[mid]
                    if v == col:
                        pos = mid
                        break
                    elif v < col:
                        a = mid + 1
                    else:
                        b = mid - 1
                out[e, i, j] = pos
    return out


@njit(**JIT)
def _q9_eval(xi, eta, N, dN):
    """Q9 shape functions and derivatives at one point (node order of elements.py)."""
    lx = np.array([0.5 * xi * (xi - 1.0), 1.0 - xi * xi, 0.5 * xi * (xi + 1.0)])
    ly = np.array([0.5 * eta * (eta - 1.0), 1.0 - eta * eta, 0.5 * eta * (eta + 1.0)])
    dx = np.array([xi - 0.5, -2.0 * xi, xi + 0.5])
    dy = np.array([eta - 0.5, -2.0 * eta, eta + 0.5])
    ii = (0, 2, 2, 0, 1, 2, 1, 0, 1)
    jj = (0, 0, 2, 2, 0, 1, 2, 1, 1)
    for a in range(9):
        N[a] = lx[ii[a]] * ly[jj[a]]
        dN[a, 0] = dx[ii[a]] * ly[jj[a]]
        dN[a, 1] = lx[ii[a]] * dy[jj[a]]


@njit(**JIT)
def locate_points(xq, xc, elems, out_e, out_xi):
    """Element and natural coordinates of points ``xq (p, 2)`` in the Q9 mesh with node
    positions ``xc``; ``out_e = -1`` where not found. Returns the number not found."""
    m = elems.shape[0]
    N = np.empty(9)
    dN = np.empty((9, 2))
    lo = np.empty((m, 2))
    hi = np.empty((m, 2))
    for e in range(m):
        for k in range(2):
            lo[e, k] = np.inf
            hi[e, k] = -np.inf
        for a in range(9):
            for k in range(2):
                v = xc[elems[e, a], k]
                lo[e, k] = min(lo[e, k], v)
                hi[e, k] = max(hi[e, k], v)
    nf = 0
    for p in range(xq.shape[0]):
        out_e[p] = -1
        best = np.inf
        for e in range(m):
            tol0 = 1e-6 * (hi[e, 0] - lo[e, 0] + hi[e, 1] - lo[e, 1])
            if (xq[p, 0] < lo[e, 0] - tol0 or xq[p, 0] > hi[e, 0] + tol0
                    or xq[p, 1] < lo[e, 1] - tol0 or xq[p, 1] > hi[e, 1] + tol0):
                continue
            for start in range(9):
                xi = 0.7 * (start % 3 - 1)
                eta = 0.7 * (start // 3 - 1)
                dxi = 1.0
                deta = 1.0
                for it in range(40):
                    _q9_eval(xi, eta, N, dN)
                    fr = -xq[p, 0]
                    fz = -xq[p, 1]
                    a00 = 0.0
                    a01 = 0.0
                    a10 = 0.0
                    a11 = 0.0
                    for a in range(9):
                        n = elems[e, a]
                        fr += N[a] * xc[n, 0]
                        fz += N[a] * xc[n, 1]
                        a00 += dN[a, 0] * xc[n, 0]
                        a01 += dN[a, 1] * xc[n, 0]
                        a10 += dN[a, 0] * xc[n, 1]
                        a11 += dN[a, 1] * xc[n, 1]
                    det = a00 * a11 - a01 * a10
                    if det == 0.0:
                        break
                    dxi = (a11 * fr - a01 * fz) / det
                    deta = (-a10 * fr + a00 * fz) / det
                    sc = min(1.0, 0.5 / max(abs(dxi) + abs(deta), 1e-300))
                    xi -= sc * dxi
                    eta -= sc * deta
                    if abs(xi) > 3.0 or abs(eta) > 3.0:
                        break
                    if abs(dxi) + abs(deta) < 1e-13:
                        break
                viol = max(abs(xi), abs(eta))
                if viol < best and viol <= 1.0 + 1e-7 and abs(dxi) + abs(deta) < 1e-9:
                    best = viol
                    out_e[p] = e
                    out_xi[p, 0] = min(max(xi, -1.0), 1.0)
                    out_xi[p, 1] = min(max(eta, -1.0), 1.0)
                if best <= 1.0:
                    break
        if out_e[p] < 0:
            nf += 1
    return nf


@njit(**JIT)
def interpolate_at(values, elems, e_idx, xis, out):
    """Q9 interpolation of nodal ``values (n, k)`` at located points."""
    N = np.empty(9)
    dN = np.empty((9, 2))
    for p in range(e_idx.shape[0]):
        _q9_eval(xis[p, 0], xis[p, 1], N, dN)
        for k in range(values.shape[1]):
            s = 0.0
            for a in range(9):
                s += N[a] * values[elems[e_idx[p], a], k]
            out[p, k] = s


# (end of section 2)


# =====================================================================================
# Section 3: follower pressure
# =====================================================================================
# Turgor on the envelope's inner face ('pressure' edges, body to the left of end0 -> end1,
# FE_CONTRACT.md), as a deformation-dependent (follower) load in axisymmetry. The loaded
# surface, closed by the axis (and by the plane z = 0 whose nodes have u_z = 0), encloses
#     V(x) = -pi * sum_edges int_{-1}^{1} r(xi)^2 z'(xi) dxi
# (disk method; integrand of degree 5, exact with 3 Gauss points). The pressure potential is
# -p V(x): residual (internal-force sign) R_a = -p dV/dx_a, tangent K = -p d2V/dx2, which is
# symmetric (a closed volume makes the follower load conservative). With N_a the edge shape
# functions: dV/dr_a = -2 pi int r N_a z', dV/dz_a = -pi int r^2 N_a',
# d2V/dr_a dr_b = -2 pi int N_a N_b z', d2V/dr_a dz_b = -2 pi int r N_a N_b', d2V/dz dz = 0.
# dV/dz_a differs from the traction form 2 pi int p N_a r r' only by the end term
# pi p r^2 N_a at an end off the axis, which sits on a node with u_z = 0 (equator).

_G3 = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_W3 = np.array([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])


@njit(**JIT)
def _edge_volume(xr, xz, mode, g, H):
    """Enclosed-volume share of one edge with nodes (xr, xz) (end, mid, end); fills the
    gradient g (6,) [r0 z0 rm zm r1 z1] if mode >= 1 and the Hessian H (6, 6) if mode >= 2."""
    v = 0.0
    if mode >= 1:
        g[:] = 0.0
    if mode >= 2:
        H[:, :] = 0.0
    Nn = np.empty(3)
    dN = np.empty(3)
    for q in range(3):
        s = _G3[q]
        w = _W3[q]
        Nn[0] = 0.5 * s * (s - 1.0)
        Nn[1] = 1.0 - s * s
        Nn[2] = 0.5 * s * (s + 1.0)
        dN[0] = s - 0.5
        dN[1] = -2.0 * s
        dN[2] = s + 0.5
        r = Nn[0] * xr[0] + Nn[1] * xr[1] + Nn[2] * xr[2]
        dz = dN[0] * xz[0] + dN[1] * xz[1] + dN[2] * xz[2]
        v -= np.pi * r * r * dz * w
        if mode >= 1:
            for a in range(3):
                g[2 * a] -= 2.0 * np.pi * r * Nn[a] * dz * w
                g[2 * a + 1] -= np.pi * r * r * dN[a] * w
        if mode >= 2:
            for a in range(3):
                for b in range(3):
                    hrr = -2.0 * np.pi * Nn[a] * Nn[b] * dz * w
                    hrz = -2.0 * np.pi * r * Nn[a] * dN[b] * w
                    H[2 * a, 2 * b] += hrr
                    H[2 * a, 2 * b + 1] += hrz
                    H[2 * b + 1, 2 * a] += hrz
    return v


@njit(**JIT)
def enclosed_volume(X, u, edges):
    """Volume [m^3] enclosed by the edges in the current configuration X + u."""
    xr = np.empty(3)
    xz = np.empty(3)
    g = np.empty(6)
    H = np.empty((6, 6))
    v = 0.0
    for e in range(edges.shape[0]):
        for a in range(3):
            n = edges[e, a]
            xr[a] = X[n, 0] + u[2 * n]
            xz[a] = X[n, 1] + u[2 * n + 1]
        v += _edge_volume(xr, xz, 0, g, H)
    return v


@njit(**JIT)
def pressure_kernel(X, u, edges, p, emap, R, data, mode):
    """Follower pressure ``p`` [Pa] on ``edges``: adds the residual ``-p dV/du`` to ``R``
    (mode >= 1) and the tangent ``-p d2V/du2`` through ``emap (k, 6, 6)`` into the CSR
    ``data`` (mode >= 2); returns the potential ``-p (V(X + u) - V(X))`` [J]."""
    xr = np.empty(3)
    xz = np.empty(3)
    Xr = np.empty(3)
    Xz = np.empty(3)
    g = np.empty(6)
    H = np.empty((6, 6))
    g0 = np.empty(6)
    H0 = np.empty((6, 6))
    energy = 0.0
    for e in range(edges.shape[0]):
        for a in range(3):
            n = edges[e, a]
            Xr[a] = X[n, 0]
            Xz[a] = X[n, 1]
            xr[a] = X[n, 0] + u[2 * n]
            xz[a] = X[n, 1] + u[2 * n + 1]
        v = _edge_volume(xr, xz, mode, g, H)
        v0 = _edge_volume(Xr, Xz, 0, g0, H0)
        energy -= p * (v - v0)
        if mode >= 1:
            for a in range(3):
                n = edges[e, a]
                R[2 * n] -= p * g[2 * a]
                R[2 * n + 1] -= p * g[2 * a + 1]
        if mode >= 2:
            for i in range(6):
                for j in range(6):
                    data[emap[e, i, j]] -= p * H[i, j]
    return energy


# (end of section 3)


# =====================================================================================
# Section 4: JIT accounting
# =====================================================================================
# numba holds its (re-entrant) global compiler lock while it compiles a new signature or loads
# one from the on-disk cache, and broadcasts "numba:compiler_lock" around it, "numba:compile"
# around a real compile only. A call of an already loaded signature takes neither.


class _Outermost(_nev.Listener):
    """numba event listener: time and count of the outermost START..END spans."""

    def __init__(self):
        self.depth, self.count, self.seconds, self._t = 0, 0, 0.0, 0.0

    def on_start(self, event):
        if self.depth == 0:
            self._t = time.perf_counter()
        self.depth += 1

    def on_end(self, event):
        self.depth -= 1
        if self.depth == 0:
            self.seconds += time.perf_counter() - self._t
            self.count += 1


class JitTime:
    """What :func:`jit_timer` measured [s]: ``total`` = ``compile`` + ``cache_load``."""

    def __init__(self, lock: _Outermost, comp: _Outermost):
        self._lock, self._comp = lock, comp

    @property
    def total(self) -> float:
        return self._lock.seconds

    @property
    def compile(self) -> float:
        return min(self._comp.seconds, self._lock.seconds)

    @property
    def cache_load(self) -> float:
        return max(self._lock.seconds - self._comp.seconds, 0.0)

    @property
    def compiled(self) -> int:
        """Number of (outermost) signatures compiled, not found in the cache."""
        return self._comp.count

    def as_dict(self) -> dict:
        return {"jit": self.total, "jit_compile": self.compile,
                "jit_cache_load": self.cache_load}


@contextlib.contextmanager
def jit_timer():
    """``with jit_timer() as t: ...``: JIT time of every numba function first called inside the
    block (compile, or load from the cache); ``t.total`` is 0 when all were already loaded."""
    lock, comp = _Outermost(), _Outermost()
    _nev.register("numba:compiler_lock", lock)
    _nev.register("numba:compile", comp)
    try:
        yield JitTime(lock, comp)
    finally:
        _nev.unregister("numba:compile", comp)
        _nev.unregister("numba:compiler_lock", lock)


# (end of section 4)
