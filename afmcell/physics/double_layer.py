"""Stage I: the electrostatic double-layer force between the AFM tip and the capsule.

Three models, all SI, all plain numpy (theory.md §4 and §8):

``eq20``
    The paper's Eq. (20): sphere (tip apex, radius ``R_t``) against a flat, Derjaguin
    approximation, constant charge, weak overlap, low potential::

        F(h) = (R_t Z / lambda_D) exp(-h / lambda_D),  Z = 4 pi sigma_c sigma_t lambda_D^2 / eps

``superposition``
    The nonlinear linear-superposition form (Israelachvili, *Intermolecular and Surface
    Forces*, ch. 14; Butt, Cappella & Kappl 2005): the same exponential with
    ``Z = 64 pi eps (kT/e)^2 tanh(e psi_c / 4kT) tanh(e psi_t / 4kT)`` and the surface
    potentials ``psi`` from Grahame's equation for a symmetric 1:1 electrolyte of the same Debye
    length, ``sigma = (2 eps kT / (e lambda_D)) sinh(e psi / 2kT)``. In the low-potential limit it
    reduces to Eq. (20) exactly; for large charges it saturates at ``Z_max = 64 pi eps (kT/e)^2``.

``blunted-cone``
    Surface-element integration (SEI) of the flat-plate pressure ``P(D) = P0 exp(-D/lambda_D)``
    over a tip made of a spherical cap (radius ``R``) meeting a cone of half-angle ``a``
    tangentially (theory.md §8). ``P0 = Z / (2 pi lambda_D^2)``, so that for ``lambda_D << R`` it
    returns the sphere. ``Z`` is taken from Eq. (20) (``potential="linear"``) or from the
    Grahame potentials (``potential="grahame"``).

Validity (:func:`validity`): the low-potential condition ``|sigma lambda_D / eps| << kT/e``
(about 25 mV), Derjaguin ``R_t >> lambda_D``, weak overlap ``h > lambda_D``. With Table 1,
Eq. (20) is far outside the first two (tip potential about -4.6 V, ``R_t/lambda_D = 0.2``): the
fitted ``sigma_c`` is then an *effective* amplitude. The functions never refuse; they report.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import E_CHARGE, EPS_0, K_B, PARAMS, debye_length, medium as get_medium

LOW_POTENTIAL_LIMIT = 0.025   # V, "a few tens of mV" (about kT/e)
MODELS = ("eq20", "superposition", "blunted-cone")
EQUATIONS = {"eq20": "Eq. (20)", "superposition": "theory.md §8 (linear superposition, Grahame)",
             "blunted-cone": "theory.md §8 (blunted cone, surface-element integration)"}


def permittivity(eps_r: float | None = None) -> float:
    """Absolute permittivity ``eps = eps_r eps_0`` [F/m] (default eps_r from params)."""
    return (PARAMS["eps_r"].default if eps_r is None else eps_r) * EPS_0


def thermal_voltage(T: float | None = None) -> float:
    """kT/e [V] at temperature T [K] (Table 1's k_B)."""
    return K_B * (PARAMS["T"].default if T is None else T) / E_CHARGE


def resolve_debye_length(*, debye_length_m: float | None = None,
                         ionic_strength: float | None = None,
                         medium: str | None = None) -> tuple[float, str]:
    """Debye length [m] and where it came from: explicit > ionic strength [mol/L] > medium preset.

    Falls back to the params default (the paper's Milli-Q value, 100 nm).
    """
    if debye_length_m is not None:
        return float(PARAMS["lambda_D"].check(debye_length_m)), "given"
    if ionic_strength is not None:
        return debye_length(ionic_strength), f"ionic strength {ionic_strength:g} M"
    if medium is not None:
        m = get_medium(medium)
        return m.debye_length, f"medium preset {m.name!r} ({m.source})"
    return PARAMS["lambda_D"].default, "default (" + PARAMS["lambda_D"].source + ")"


# ----------------------------------------------------------------------------- amplitudes

def z_linear(sigma_c, sigma_t, lambda_D, eps):
    """Eq. (20) interaction constant ``Z = 4 pi sigma_c sigma_t lambda_D^2 / eps`` [J/m... N]."""
    return 4.0 * math.pi * np.asarray(sigma_c) * sigma_t * lambda_D ** 2 / eps


def grahame_potential(sigma, lambda_D, eps, T: float | None = None):
    """Surface potential [V] from the charge density [C/m^2], Grahame's equation (1:1 salt).

    ``sigma = (2 eps kT / (e lambda_D)) sinh(e psi / 2kT)``, i.e.
    ``psi = (2kT/e) asinh(sigma e lambda_D / (2 eps kT))``; the 1:1 electrolyte is the one whose
    Debye length is ``lambda_D`` (for a 2:1 salt this is an approximation).
    """
    vt = thermal_voltage(T)
    return 2.0 * vt * np.arcsinh(np.asarray(sigma) * lambda_D / (2.0 * eps * vt))


def z_superposition(sigma_c, sigma_t, lambda_D, eps, T: float | None = None):
    """``Z = 64 pi eps (kT/e)^2 tanh(e psi_c/4kT) tanh(e psi_t/4kT)`` with Grahame potentials."""
    vt = thermal_voltage(T)
    psi_c = grahame_potential(sigma_c, lambda_D, eps, T)
    psi_t = grahame_potential(sigma_t, lambda_D, eps, T)
    return 64.0 * math.pi * eps * vt ** 2 * np.tanh(psi_c / (4 * vt)) * np.tanh(psi_t / (4 * vt))


def z_max(eps, T: float | None = None) -> float:
    """Saturated superposition constant ``64 pi eps (kT/e)^2``."""
    return 64.0 * math.pi * eps * thermal_voltage(T) ** 2


# ----------------------------------------------------------------------------- forces

def force_eq20(h, sigma_c, lambda_D, *, sigma_t=None, R_t=None, eps_r=None):
    """Eq. (20): ``F = (R_t Z / lambda_D) exp(-h/lambda_D)`` [N] at distance ``h`` [m].

    ``sigma_c``, ``sigma_t`` [C/m^2], ``lambda_D``, ``R_t`` [m]; defaults from Table 1.
    Positive force = repulsive (like charges).
    """
    sigma_t = PARAMS["sigma_t"].default if sigma_t is None else sigma_t
    R_t = PARAMS["R_t"].default if R_t is None else R_t
    eps = permittivity(eps_r)
    Z = z_linear(sigma_c, sigma_t, lambda_D, eps)
    return R_t * Z / lambda_D * np.exp(-np.asarray(h, dtype=float) / lambda_D)


def force_superposition(h, sigma_c, lambda_D, *, sigma_t=None, R_t=None, eps_r=None, T=None):
    """Sphere–flat linear-superposition force with Grahame potentials [N] (theory.md §8)."""
    sigma_t = PARAMS["sigma_t"].default if sigma_t is None else sigma_t
    R_t = PARAMS["R_t"].default if R_t is None else R_t
    eps = permittivity(eps_r)
    Z = z_superposition(sigma_c, sigma_t, lambda_D, eps, T)
    return R_t * Z / lambda_D * np.exp(-np.asarray(h, dtype=float) / lambda_D)


def blunted_cone_factor(lambda_D, R, half_angle):
    """Geometric factor ``G`` [m^2] of the blunted cone: ``F(D) = P0 exp(-D/lambda) G``.

    ``G = 2 pi { R (1 - E) l - [1 - E (1 + z_t/l)] l^2 + tan(a) E [r_t l + tan(a) l^2] }``,
    ``E = exp(-z_t/l)``, ``z_t = R (1 - sin a)``, ``r_t = R cos a`` (theory.md §8). Written
    with ``expm1`` so that it keeps its digits for ``lambda << z_t`` and ``lambda >> z_t``.
    """
    lam = float(lambda_D)
    z_t = R * (1.0 - math.sin(half_angle))
    r_t = R * math.cos(half_angle)
    ta = math.tan(half_angle)
    x = z_t / lam
    one_minus_E = -math.expm1(-x)                  # 1 - e^{-x}
    E = math.exp(-x)
    # 1 - e^{-x}(1 + x) = (1 - e^{-x}) - x e^{-x}: fine for x not tiny; series for small x
    if x < 1e-3:
        bracket = x * x / 2.0 - x ** 3 / 3.0
    else:
        bracket = one_minus_E - x * E
    cap = R * one_minus_E * lam - bracket * lam ** 2
    cone = ta * E * (r_t * lam + ta * lam ** 2)
    return 2.0 * math.pi * (cap + cone)


def force_blunted_cone(h, sigma_c, lambda_D, *, sigma_t=None, R_t=None, half_angle=None,
                       eps_r=None, T=None, potential: str = "linear"):
    """Blunted-cone SEI force [N] at apex distance ``h`` [m] (theory.md §8).

    ``P0 = Z / (2 pi lambda_D^2)`` with ``Z`` from Eq. (20) (``potential="linear"``, so that
    ``lambda_D << R_t`` gives Eq. (20)) or from the Grahame potentials (``"grahame"``).
    ``half_angle`` is the *half*-angle of the cone [rad].
    """
    sigma_t = PARAMS["sigma_t"].default if sigma_t is None else sigma_t
    R_t = PARAMS["R_t"].default if R_t is None else R_t
    half_angle = PARAMS["half_angle"].default if half_angle is None else half_angle
    eps = permittivity(eps_r)
    if potential == "linear":
        Z = z_linear(sigma_c, sigma_t, lambda_D, eps)
    elif potential == "grahame":
        Z = z_superposition(sigma_c, sigma_t, lambda_D, eps, T)
    else:
        raise ValueError(f"potential must be 'linear' or 'grahame', got {potential!r}")
    P0 = Z / (2.0 * math.pi * lambda_D ** 2)
    G = blunted_cone_factor(lambda_D, R_t, half_angle)
    return P0 * G * np.exp(-np.asarray(h, dtype=float) / lambda_D)


def blunted_cone_sei_numeric(h, lambda_D, R, half_angle, P0=1.0, r_max_factor=60.0):
    """Slow reference: numerical SEI ``F = int 2 pi r P(h + z(r)) dr`` over the tip profile.

    Only for verification of :func:`blunted_cone_factor`.
    """
    from scipy.integrate import quad
    z_t = R * (1 - math.sin(half_angle))
    r_t = R * math.cos(half_angle)

    def z(r):
        if r <= r_t:
            return R - math.sqrt(max(R * R - r * r, 0.0))
        return z_t + (r - r_t) / math.tan(half_angle)

    f = lambda r: 2 * math.pi * r * P0 * math.exp(-(h + z(r)) / lambda_D)  # noqa: E731
    r_max = r_t + r_max_factor * lambda_D * math.tan(half_angle) + 10 * R
    a, _ = quad(f, 0.0, r_t, limit=200, epsabs=0, epsrel=1e-11)
    b, _ = quad(f, r_t, r_max, limit=400, epsabs=0, epsrel=1e-11)
    return a + b


def force(model: str, h, sigma_c, lambda_D, **kw):
    """Dispatch on the model name (``eq20``, ``superposition``, ``blunted-cone``)."""
    if model == "eq20":
        kw.pop("half_angle", None)
        kw.pop("T", None)
        kw.pop("potential", None)
        return force_eq20(h, sigma_c, lambda_D, **kw)
    if model == "superposition":
        kw.pop("half_angle", None)
        kw.pop("potential", None)
        return force_superposition(h, sigma_c, lambda_D, **kw)
    if model == "blunted-cone":
        return force_blunted_cone(h, sigma_c, lambda_D, **kw)
    raise ValueError(f"unknown double-layer model {model!r}; known: {', '.join(MODELS)}")


def sigma_for_contact_force(model: str, F0: float, lambda_D: float, **kw) -> float:
    """The capsule charge ``sigma_c`` [C/m^2] whose ``model`` force at contact (``h = 0``) is
    ``F0`` [N]: the inverse of :func:`force` in ``sigma_c`` (same sign as Table 1's
    ``sigma_c`` for a repulsive ``F0 > 0`` against a tip of Table 1's sign).

    Eq. (20) and the blunted cone with linear potentials are linear in ``sigma_c``
    (``sigma_c = sigma_ref F0 / F(sigma_ref)``); the Grahame superposition is monotone and
    saturates (``tanh``), so it is solved by a bracketed root (Brent) in ``log |sigma_c|`` and
    raises
    ``ValueError`` when ``F0`` exceeds its saturated force."""
    ref = float(PARAMS["sigma_c"].default)
    f1 = float(force(model, 0.0, ref, lambda_D, **kw))
    f2 = float(force(model, 0.0, 2.0 * ref, lambda_D, **kw))
    if not (f1 != 0.0 and math.isfinite(f1)):
        raise ValueError(f"the {model} force at contact is {f1!r} for sigma_c = {ref:g}")
    if abs(f2 - 2.0 * f1) <= 1e-9 * abs(f1):
        return ref * float(F0) / f1
    from scipy.optimize import brentq
    if F0 == 0:
        return 0.0
    g = lambda u: float(force(model, 0.0, ref * math.exp(u), lambda_D, **kw)) - F0  # noqa
    lo, hi = -40.0, 10.0
    if not g(lo) * g(hi) < 0:
        raise ValueError(f"no sigma_c gives a {model} force of {F0:.4g} N at contact "
                         "(beyond its saturated force)")
    return ref * math.exp(brentq(g, lo, hi, xtol=1e-12))


# ----------------------------------------------------------------------------- validity

def validity(model: str, *, sigma_c, lambda_D, sigma_t=None, R_t=None, eps_r=None,
             h_min: float | None = None, T=None) -> list[str]:
    """Warnings (plain sentences) when ``model`` is used outside its range of validity.

    Checks: low potential ``|sigma lambda_D / eps|`` against ~25 mV (Eq. (20), and the linear
    amplitude of the blunted cone), Derjaguin ``R_t >> lambda_D`` (Eq. (20), superposition),
    weak overlap ``h > lambda_D`` over the fitted range (all three), and, for Eq. (20), whether
    its force exceeds the saturated superposition ceiling.
    """
    sigma_t = PARAMS["sigma_t"].default if sigma_t is None else sigma_t
    R_t = PARAMS["R_t"].default if R_t is None else R_t
    eps = permittivity(eps_r)
    out: list[str] = []
    linear = model in ("eq20", "blunted-cone")
    if linear:
        for name, s in (("tip", sigma_t), ("capsule", sigma_c)):
            psi = abs(s) * lambda_D / eps
            if psi > LOW_POTENTIAL_LIMIT:
                out.append(f"{model}: low-potential condition violated for the {name}: "
                           f"|sigma lambda_D/eps| = {psi * 1e3:.3g} mV > "
                           f"{LOW_POTENTIAL_LIMIT * 1e3:.0f} mV; the fitted sigma_c is an "
                           "effective amplitude")
    if model in ("eq20", "superposition") and R_t < 5.0 * lambda_D:
        out.append(f"{model}: Derjaguin approximation needs R_t >> lambda_D, but "
                   f"R_t/lambda_D = {R_t / lambda_D:.3g}")
    if h_min is not None and h_min < lambda_D:
        out.append(f"{model}: weak-overlap condition h > lambda_D not met over the whole fitted "
                   f"range (h down to {h_min * 1e9:.3g} nm, lambda_D = {lambda_D * 1e9:.3g} nm)")
    if model == "eq20":
        zl = abs(float(z_linear(sigma_c, sigma_t, lambda_D, eps)))
        zm = z_max(eps, T)
        if zl > zm:
            out.append(f"eq20: its amplitude exceeds the saturated superposition ceiling "
                       f"64 pi eps (kT/e)^2 by {zl / zm:.3g}x")
    return out
