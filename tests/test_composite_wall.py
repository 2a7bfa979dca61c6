"""The capsule-on-envelope wall (physics/composite_wall.py): closed forms against exact
limits, an independent quadrature and the gel's own compression."""

from __future__ import annotations

import math

import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.physics import composite_wall as cw
from afmcell.physics.gel import GelParams, compress
from afmcell.physics.shell import vella_ratio


def test_two_layer_plate_of_one_material_is_the_plate_of_their_sum():
    """Two bonded layers of the same material bend as one plate: B = E' t^3/12, Y = E' t."""
    E, nu, t1, t2 = 2e8, 0.3, 26e-9, 140e-9
    B, Y = cw.two_layer_plate(E, t1, nu, E, t2, nu)
    Ep = E / (1 - nu ** 2)
    assert B == pytest.approx(Ep * (t1 + t2) ** 3 / 12, rel=1e-12)
    assert Y == pytest.approx(Ep * (t1 + t2), rel=1e-12)


def test_two_layer_plate_without_the_capsule_is_the_envelope():
    B, Y = cw.two_layer_plate(1e8, 26e-9, 0.3, 0.0, 200e-9, 0.2)
    assert B == pytest.approx(1e8 * 26e-9 ** 3 / (12 * 0.91), rel=1e-12)
    assert Y == pytest.approx(1e8 * 26e-9 / 0.91, rel=1e-12)
    with pytest.raises(ParameterError):
        cw.two_layer_plate(-1.0, 26e-9, 0.3, 1e5, 200e-9, 0.2)


def test_thick_soft_capsule_bends_about_the_envelope():
    """A soft layer (E_c t_c << E_e t_e) leaves the neutral axis in the envelope, so it adds
    its bending about the envelope's face: E_c' t_c^3/3 for t_c >> t_e (parallel axes)."""
    Ee, te, Ec, tc = 1e8, 26e-9, 1e4, 2.6e-6          # Y_c/Y_e = 1e-2, t_c = 100 t_e
    B, _ = cw.two_layer_plate(Ee, te, 0.3, Ec, tc, 0.25)
    Be = Ee * te ** 3 / (12 * 0.91)
    assert (B - Be) / (Ec / (1 - 0.25 ** 2) * tc ** 3 / 3) == pytest.approx(1.0, abs=0.02)


def test_bending_fraction_against_quadrature():
    from scipy.integrate import quad
    from scipy.special import ker
    for x in (1e-3, 0.1, 0.5, 0.84, 2.0, 6.0):
        ref = quad(lambda t: t * ker(t) ** 2, 0.0, x, limit=200)[0] / (math.pi / 8)
        assert cw.reissner_bending_fraction(x) == pytest.approx(ref, rel=1e-5, abs=1e-9)
    assert cw.reissner_bending_fraction(60.0) == 1.0 and cw.reissner_bending_fraction(0.0) == 0.0
    # the normalisation: int_0^inf x ker(x)^2 dx = pi/8 (so Phi -> 1)
    assert quad(lambda t: t * ker(t) ** 2, 0, 40, limit=400)[0] == pytest.approx(math.pi / 8,
                                                                                   rel=1e-7)
    arr = cw.reissner_bending_fraction(np.array([0.1, 0.5]))
    assert arr.shape == (2,) and np.all(np.diff(arr) > 0)


def test_vella_ratio_scalar_is_the_shell_formula():
    for tau in (1e-6, 0.05, 0.5, 0.9995, 1.0, 1.0004, 3.0, 1e4):
        assert cw.vella_ratio_scalar(tau) == pytest.approx(float(vella_ratio(tau)[0]),
                                                           rel=1e-13)
    assert cw.vella_ratio_scalar(0.0) == 1.0


def test_wall_stiffening_limits():
    args = (0.0, 350e-9, 1e8, 26e-9, 0.3, 3e5, 250e-9, 0.22)
    w = cw.wall_stiffening(*args)
    # no turgor: Reissner, k0 ~ sqrt(B Y)
    assert w["K"] == pytest.approx(math.sqrt(w["B"] * w["Y"] / (w["B_e"] * w["Y_e"])),
                                   rel=1e-12)
    assert w["ell"] == pytest.approx((w["B"] * 350e-9 ** 2 / w["Y"]) ** 0.25, rel=1e-12)
    # a hole much wider than the bending length leaves the bare envelope's stiffness (the
    # capsule's stretching share, E_c t_c / E_e t_e ~ 3 %, is kept: sqrt(Y/Y_e))
    far = cw.wall_stiffening(*args, hole_radius=50 * w["ell"])
    assert far["K"] == pytest.approx(math.sqrt(w["Y"] / w["Y_e"]), rel=1e-6)
    mid = cw.wall_stiffening(*args, hole_radius=w["ell"])
    assert far["K"] < mid["K"] < w["K"]
    # without the capsule the wall is the envelope, with turgor too
    assert cw.wall_stiffening(8e4, 350e-9, 1e8, 26e-9, 0.3, 0.0, 0.0, 0.2)["K"] == 1.0


def test_gel_layer_moduli_against_the_gel_itself():
    """E_c: the spline through exact nodes against the exact value between nodes; nu_c:
    the linearised closed form against the gel's uniaxial compression at a small strain."""
    c0 = 6.6667e25
    gel = GelParams()
    for N in (3.7e23, 2.2e25, 4.1e26):
        E, nu = cw.gel_layer_moduli(N, c0, chi=gel.chi, z0=gel.z0, C0=gel.C0, v_w=gel.v_w,
                                    T=gel.T)
        Ex, nux = cw._gel_moduli_exact(N, c0, gel)
        assert E == pytest.approx(Ex, rel=1e-3) and nu == pytest.approx(nux, abs=1e-3)
        c = compress(np.array([1e-5]), c0, gel.with_(N=N))
        nu_c = -math.log(float(c.lam[0] / c.lambda0[0])) / math.log1p(-1e-5)
        assert nu == pytest.approx(nu_c, abs=1e-3)
        assert 0.0 < nu < 0.5
    with pytest.raises(ParameterError, match="gel-modulus table"):
        cw.gel_layer_moduli(1e29, c0, chi=gel.chi, z0=gel.z0, C0=gel.C0, v_w=gel.v_w, T=gel.T)
