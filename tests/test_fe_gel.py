"""The capsule gel through the whole FE pipeline: homogeneous compression equals Eq. (27)."""
import numpy as np
import pytest

from afmcell.fe.assembly import Assembler, Constraints
from afmcell.fe.linsolve import get_solver
from afmcell.fe.materials import Gel, MaterialTable
from afmcell.fe.mesh import flat_mesh
from afmcell.fe.newton import Evaluation, NewtonOptions, newton
from afmcell.physics import gel as G
from afmcell.physics.gel_numpy import gel_point_numpy

H, W = 100e-9, 60e-9


def _compress(vwc0, eps, n_steps=4):
    """Block [0, W] x [0, H]: bottom u_z = 0, top u_z = -eps H (permeable frictionless platens),
    axis u_r = 0, side free; returns (sigma_zz from the top reaction, lateral stretch ratio)."""
    m = flat_mesh([(H, 1)], W, 20e-9, grading=1.2, near_width=20e-9)
    gel = Gel(vwc0 / 3e-29)
    asm = Assembler(m, MaterialTable({1: gel}))
    X = m.nodes
    top = np.flatnonzero(np.isclose(X[:, 1], H))
    bot = np.flatnonzero(np.isclose(X[:, 1], 0.0))
    fixed = np.concatenate([2 * m.node_sets["axis"], 2 * bot + 1, 2 * top + 1])
    cons = Constraints(asm.pattern, fixed)

    def evaluate(u, mode):
        a = asm.assemble(u, mode)
        return Evaluation(a.energy, a.R, a.data, a.status, a.jmin)

    u = np.zeros(asm.ndof)
    fref = gel.shear_modulus * np.pi * W ** 2  # force scale of the block
    opts = NewtonOptions(f_ref=fref, rtol=1e-12, atol=0.0, maxit=40)
    fac = get_solver("scipy")
    for k in range(1, n_steps + 1):
        # prescribed top displacement; the interior starts from the affine guess
        e_k = eps * k / n_steps
        u_prev = u.copy()
        u[1::2] = u_prev[1::2] * 0 - e_k * X[:, 1]
        u[0::2] = u_prev[0::2] * (1.0 if k > 1 else 0.0)
        u, ev, st = newton(evaluate, u, cons, fac, opts=opts, matrix=asm.matrix)
        assert st.converged, st
    a = asm.assemble(u, 1)
    fz = a.R[2 * top + 1].sum()           # force on the top platen (internal-force sign)
    sigma = fz / (np.pi * W ** 2)         # per reference (swollen) area: nominal stress
    side = np.flatnonzero(np.isclose(X[:, 0], W))
    lat = 1.0 + u[2 * side] / W
    return sigma, lat, gel


@pytest.mark.parametrize("vwc0,eps", [(1e-6, 0.3), (2e-3, 0.5), (1e-4, 0.8)])
def test_homogeneous_compression_equals_eq27(vwc0, eps):
    sigma, lat, gel = _compress(vwc0, eps)
    ref = G.compress(eps, vwc0 / 3e-29, gel.params)
    lam0 = float(np.ravel(ref.lambda0)[0])
    lam_rel = float(np.ravel(ref.lam)[0]) / lam0       # lateral stretch from the swollen state
    assert np.allclose(lat, lam_rel, rtol=1e-6, atol=0)
    # Eq. (27) is a Cauchy stress; the FE reaction per swollen area is the nominal stress
    # P_zz = sigma_zz * (lateral stretch)^2 (area change of the loaded face)
    sig_c = float(np.ravel(ref.sigma_c)[0])
    assert sigma / lam_rel ** 2 == pytest.approx(sig_c, rel=1e-6)
    assert sig_c < 0


def test_compression_equals_numpy_twin_nominal_stress():
    """The FE block (Section 1 kernel) against the independent numpy twin at the same
    homogeneous F' = diag(lateral, 1 - eps, lateral): the platen's stress per swollen area is
    the twin's first Piola P'_zz, and the free side carries P'_rr = 0."""
    eps = 0.4
    sigma, lat, gel = _compress(2e-3, eps, n_steps=2)
    lam = float(np.mean(lat))
    assert np.allclose(lat, lam, rtol=1e-10, atol=0)        # homogeneous
    prm = gel.props()[:6]
    _, _, P, _, st = gel_point_numpy(np.diag([lam, 1.0 - eps, lam]), prm)
    assert st == 0
    assert sigma == pytest.approx(P[1, 1], rel=1e-9)
    assert abs(P[0, 0]) <= 1e-9 * abs(P[1, 1])
