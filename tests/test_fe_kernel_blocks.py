"""The element kernel's 2x2-block tangent equals the dense B^T D B form it replaced.

``kernels.elements_kernel`` builds the element tangent per node pair from the two scalars of
the isotropic spatial tangent (session 4, docs/fe_bench.md). This test recomputes energy,
residual and tangent element by element in numpy with the dense spatial B (4 x 18, hoop row
N / r), the 4x4 Voigt tangent of ``kernels.material_point`` and the geometric stiffness
(grad N . tau . grad N, plus tau_tt N_a N_b / r^2 for u_r): the formulation of the kernel
before the change. Both layers' materials, a deformed state with shear and hoop strain.
"""
import numpy as np
import pytest

from afmcell.fe import kernels as K
from afmcell.fe.assembly import Assembler
from afmcell.fe.materials import Gel, MaterialTable, NeoHookean
from afmcell.fe.mesh import flat_mesh


def _dense_reference(asm, u):
    """(energy, R, K dense) by the dense B^T D B product, element by element (numpy)."""
    q = asm.quad
    n = asm.ndof
    Kd = np.zeros((n, n))
    R = np.zeros(n)
    energy = 0.0
    for e, conn in enumerate(asm.elems):
        code = asm.mcode[asm.mat[e]]
        props = asm.mprops[asm.mat[e]]
        xe = asm.X[conn]
        ue = np.stack([u[2 * conn], u[2 * conn + 1]], axis=1)
        dofs = np.ravel(np.stack([2 * conn, 2 * conn + 1], axis=1))
        fe = np.zeros(18)
        Ke = np.zeros((18, 18))
        for g in range(q.w.size):
            Jm = xe.T @ q.dN[g]                       # [[dr/dxi, dr/deta], [dz/dxi, dz/deta]]
            det0 = np.linalg.det(Jm)
            dNdX = q.dN[g] @ np.linalg.inv(Jm)        # (9, 2)
            R0 = q.N[g] @ xe[:, 0]
            ur = q.N[g] @ ue[:, 0]
            F2 = np.eye(2) + ue.T @ dNdX              # [[frr, frz], [fzr, fzz]]
            F5 = np.array([F2[0, 0], F2[0, 1], F2[1, 0], F2[1, 1], 1.0 + ur / R0])
            W, tau, D, st = K.material_point(code, props, F5)
            assert st == 0
            dV = 2.0 * np.pi * R0 * det0 * q.w[g]
            energy += W * dV
            dNdx = dNdX @ np.linalg.inv(F2)
            r = R0 + ur
            B = np.zeros((4, 18))
            B[0, 0::2] = dNdx[:, 0]
            B[1, 1::2] = dNdx[:, 1]
            B[2, 0::2] = q.N[g] / r
            B[3, 0::2] = dNdx[:, 1]
            B[3, 1::2] = dNdx[:, 0]
            fe += B.T @ tau * dV
            T2 = np.array([[tau[0], tau[3]], [tau[3], tau[1]]])
            G = dNdx @ T2 @ dNdx.T
            Kg = np.zeros((18, 18))
            Kg[0::2, 0::2] = G + tau[2] * np.outer(q.N[g], q.N[g]) / r ** 2
            Kg[1::2, 1::2] = G
            Ke += (B.T @ D @ B + Kg) * dV
        R[dofs] += fe
        Kd[np.ix_(dofs, dofs)] += Ke
    return energy, R, Kd


@pytest.mark.parametrize("vwc0", [1e-6, 2e-3])
def test_block_tangent_equals_dense_form(vwc0):
    # a gel layer on a neo-Hookean layer, 2 x 2 elements each
    m = flat_mesh([(20e-9, 0), (30e-9, 1)], 40e-9, 20e-9, grading=1.0, near_width=40e-9)
    asm = Assembler(m, MaterialTable({0: NeoHookean(1e6, 0.3), 1: Gel(vwc0 / 3e-29)}))
    X = asm.X
    top = X[:, 1].max()
    u = np.zeros(asm.ndof)
    # compression under the axis, radial bulge, shear: a smooth, strongly deformed state
    u[1::2] = -0.25 * (X[:, 1] - 20e-9).clip(0) * np.exp(-(X[:, 0] / 30e-9) ** 2)
    u[0::2] = 0.08 * X[:, 0] * (X[:, 1] / top) ** 2
    ev = asm.assemble(u, 2)
    assert ev.status == 0
    E_ref, R_ref, K_ref = _dense_reference(asm, u)
    Km = asm.matrix(ev.data).toarray()
    assert ev.energy == pytest.approx(E_ref, rel=1e-12)
    assert np.max(np.abs(ev.R - R_ref)) <= 1e-12 * np.max(np.abs(R_ref))
    scale = np.max(np.abs(K_ref))
    assert np.max(np.abs(Km - K_ref)) <= 1e-12 * scale
    # and per block, against each block's own size (the envelope is 1e4x stiffer)
    for blk in (np.s_[0::2, 0::2], np.s_[0::2, 1::2], np.s_[1::2, 1::2]):
        assert np.max(np.abs(Km[blk] - K_ref[blk])) <= 1e-12 * np.max(np.abs(K_ref[blk]))
    # residual-only and energy-only modes give the same numbers as the full call
    e1 = asm.assemble(u, 1)
    assert np.array_equal(e1.R, ev.R) and e1.energy == ev.energy
    assert asm.assemble(u, 0).energy == ev.energy
