"""Q9 element: shape functions, patch test, material kernels against finite differences."""
import numpy as np
import pytest

from afmcell.fe import kernels as K
from afmcell.fe.assembly import Assembler, Constraints
from afmcell.fe.elements import Q9_LOCAL, q9_shape, quadrature
from afmcell.fe.materials import Gel, MaterialTable, NeoHookean
from afmcell.fe.mesh import flat_mesh
from afmcell.physics import gel as G
from afmcell.physics.gel_numpy import gel_energy_numpy, gel_point_numpy


def test_q9_shape_functions_interpolate_and_sum_to_one():
    n, d = q9_shape(Q9_LOCAL[:, 0], Q9_LOCAL[:, 1])
    assert np.allclose(n, np.eye(9), atol=1e-14)
    rng = np.random.default_rng(1)
    xi, eta = rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50)
    n, d = q9_shape(xi, eta)
    assert np.allclose(n.sum(axis=1), 1.0)
    assert np.allclose(d.sum(axis=1), 0.0, atol=1e-13)
    # quadratic completeness: x^2 y^2 is reproduced exactly
    f = (Q9_LOCAL[:, 0] ** 2) * (Q9_LOCAL[:, 1] ** 2)
    assert np.allclose(n @ f, xi ** 2 * eta ** 2)
    h = 1e-6
    n2, _ = q9_shape(xi + h, eta)
    n1, _ = q9_shape(xi - h, eta)
    assert np.allclose((n2 - n1) / (2 * h), d[..., 0], atol=1e-8)


def test_quadrature_integrates_exactly():
    q = quadrature()
    assert q.w.sum() == pytest.approx(4.0)
    assert q.ew.sum() == pytest.approx(2.0)
    assert np.allclose(q.eW.sum(axis=1), 1.0)
    # composite edge rule: hat weights integrate to 1/2, 1, 1/2 of the length 2
    assert np.allclose(q.eW.T @ q.ew, [0.5, 1.0, 0.5])


def _distorted_block(seed=0):
    m = flat_mesh([(40e-9, 0)], 40e-9, 10e-9, grading=1.0, near_width=40e-9)
    rng = np.random.default_rng(seed)
    X = m.nodes.copy()
    inner = (X[:, 0] > 1e-12) & (X[:, 0] < 40e-9 - 1e-12) & (X[:, 1] > 1e-12) & \
        (X[:, 1] < 40e-9 - 1e-12)
    X[inner] += rng.uniform(-1.5e-9, 1.5e-9, (inner.sum(), 2))
    # keep mid-side and centre nodes on straight sides (isoparametric map stays exact for
    # the linear field the patch test uses, any node positions work)
    m.nodes = X
    return m


@pytest.mark.parametrize("strain", [1e-4, 0.2])
def test_patch_homogeneous_deformation_is_equilibrium(strain):
    """u_r = a r, u_z = b z is homogeneous (F_tt = 1 + a): interior residual vanishes.

    (A uniform shear stress is not an axisymmetric equilibrium: sigma_rz / r remains.)
    """
    m = _distorted_block()
    asm = Assembler(m, MaterialTable({0: NeoHookean(1e6, 0.3)}))
    X = m.nodes
    a, b, c = strain, -0.7 * strain, 0.0
    u = np.empty(asm.ndof)
    u[0::2] = a * X[:, 0]
    u[1::2] = b * X[:, 1] + c * X[:, 0]
    ev = asm.assemble(u, 2)
    assert ev.status == 0
    bnd = (X[:, 0] < 1e-12) | (X[:, 0] > 40e-9 - 1e-12) | (X[:, 1] < 1e-12) | \
        (X[:, 1] > 40e-9 - 1e-12)
    interior = np.flatnonzero(~bnd)
    scale = np.abs(ev.R).max()
    assert scale > 0
    assert np.abs(ev.R.reshape(-1, 2)[interior]).max() <= 1e-9 * scale
    # the total force on the top face equals the homogeneous Kirchhoff stress / (1+a)
    lam, mu = NeoHookean(1e6, 0.3).lame
    F = np.array([[1 + a, 0, 0], [c, 1 + b, 0], [0, 0, 1 + a]])
    J = np.linalg.det(F)
    tau = mu * (F @ F.T - np.eye(3)) + lam * np.log(J) * np.eye(3)
    P = tau @ np.linalg.inv(F).T                 # nominal stress
    top = np.flatnonzero(X[:, 1] > 40e-9 - 1e-12)
    Fz = ev.R[2 * top + 1].sum()
    assert Fz == pytest.approx(P[1, 1] * np.pi * (40e-9) ** 2, rel=1e-9)


def _fd_element_checks(mat_table, mesh, amp, seed=2):
    asm = Assembler(mesh, mat_table)
    rng = np.random.default_rng(seed)
    u = rng.normal(size=asm.ndof) * amp
    u[2 * mesh.node_sets["axis"]] = 0
    ev = asm.assemble(u, 2)
    assert ev.status == 0
    Km = asm.matrix(ev.data)
    assert abs(Km - Km.T).max() <= 1e-12 * abs(Km).max()
    v = rng.normal(size=asm.ndof)
    v[2 * mesh.node_sets["axis"]] = 0
    h = amp * 1e-4
    p, m_ = asm.assemble(u + h * v, 1), asm.assemble(u - h * v, 1)
    kv = Km @ v
    assert np.linalg.norm((p.R - m_.R) / (2 * h) - kv) <= 1e-6 * np.linalg.norm(kv)
    dE = (p.energy - m_.energy) / (2 * h)
    assert dE == pytest.approx(ev.R @ v, rel=1e-6)


def test_neohookean_element_matches_finite_differences():
    m = flat_mesh([(50e-9, 0)], 60e-9, 10e-9, grading=1.3)
    _fd_element_checks(MaterialTable({0: NeoHookean(1e6, 0.3)}), m, 1e-9)


@pytest.mark.parametrize("vwc0", [1e-6, 2e-3])
def test_gel_element_matches_finite_differences(vwc0):
    m = flat_mesh([(50e-9, 1)], 60e-9, 10e-9, grading=1.3)
    _fd_element_checks(MaterialTable({1: Gel(vwc0 / 3e-29)}), m, 2e-10)


def _props(gel):
    props = np.zeros(8)
    p = gel.props()
    props[:p.size] = p
    return props


def test_gel_free_swollen_state_is_stress_free_and_small_strain_modulus():
    gel = Gel(2e-3 / 3e-29)
    props = _props(gel)
    W, tau, D, st = K.material_point(gel.code, props, np.array([1.0, 0, 0, 1.0, 1.0]))
    assert st == 0 and abs(W) <= 1e-12 * gel.params.p_scale
    scale = gel.params.p_scale * gel.params.n / gel.lambda0 ** 3
    assert np.abs(tau).max() <= 1e-9 * scale
    # small-strain shear modulus D[3,3] = G = N kT / lambda0 (theory.md 2.4)
    assert D[3, 3] == pytest.approx(gel.shear_modulus, rel=1e-9)
    # uniaxial-strain modulus -> E_c0 of physics.gel for the lateral-free case:
    # E = D11 - 2 D12^2 / (D11 + D12) (axisymmetric lateral-free compression)
    d11, d12 = D[1, 1], D[0, 1]
    E = d11 - 2 * d12 ** 2 / (d11 + d12)
    E0 = G.small_strain_modulus(gel.lambda0, gel.c0, gel.params)
    assert E == pytest.approx(float(E0), rel=1e-6)


_VOIGT = [(0, 0), (1, 1), (2, 2), (0, 1)]       # rr, zz, tt, rz (engineering shear)


def _F3(F5):
    """(Frr, Frz, Fzr, Fzz, Ftt) -> the 3x3 F' in the (r, z, theta) frame."""
    return np.array([[F5[0], F5[1], 0.0], [F5[2], F5[3], 0.0], [0.0, 0.0, F5[4]]])


@pytest.mark.parametrize("vwc0", [1e-6, 1e-4, 2e-3])
def test_element_gel_material_equals_numpy_twin(vwc0):
    """The element kernel's gel (material code MAT_GEL: Section 1's gel_axi with W(I) taken off)
    against the independent pure-numpy twin (physics.gel_numpy): stress, tangent, energy."""
    gel = Gel(vwc0 / 3e-29)
    props = _props(gel)
    prm = props[:6]                          # the twin's [n, chi, a, c, lambda0, kT/v_w]
    W0, st0 = gel_energy_numpy(np.eye(3), prm)
    assert st0 == 0
    rng = np.random.default_rng(3)
    for _ in range(20):
        F = np.array([1, 0, 0, 1, 1.0]) + rng.uniform(-0.4, 0.4, 5)
        F[[0, 3, 4]] = np.abs(F[[0, 3, 4]]) + 0.05
        Wk, tk, Dk, sk = K.material_point(gel.code, props, F)
        tau, cs, _, _, sn = gel_point_numpy(_F3(F), prm)
        Wn, _ = gel_energy_numpy(_F3(F), prm)
        assert sk == 0 and sn == 0
        tv = np.array([tau[i, j] for i, j in _VOIGT])
        Dv = np.array([[cs[i, j, k, l] for k, l in _VOIGT] for i, j in _VOIGT])
        sc = np.abs(tv).max() + gel.shear_modulus
        # observed: 4e-16, 9e-16, 9e-15
        assert np.allclose(tk, tv, rtol=0, atol=1e-12 * sc)
        assert np.allclose(Dk, Dv, rtol=0, atol=1e-12 * np.abs(Dv).max())
        assert Wk == pytest.approx(Wn - W0, rel=1e-10, abs=1e-12 * gel.shear_modulus)


def test_gel_barrier_and_inversion_status():
    gel = Gel(1e-6 / 3e-29)
    j_dry = 1.0 / gel.lambda0 ** 3
    s = j_dry ** 0.5 * 0.99   # J' = s^2 < dry
    F5 = np.array([s, 0, 0, s, 1.0])
    *_, st = K.material_point(gel.code, _props(gel), F5)
    assert st == 2
    # the numpy twin agrees that this state is past the dry barrier (its status 3)
    *_, st_np = gel_point_numpy(_F3(F5), _props(gel)[:6])
    assert st_np == 3
    *_, st = K.material_point(K.MAT_NEOHOOKE, np.array([1.0, 1.0, 0, 0, 0, 0, 0, 0]),
                              np.array([-1.0, 0, 0, 1.0, 1.0]))
    assert st == 1


def test_point_location_and_interpolation_in_a_deformed_mesh():
    """kernels.locate_points / interpolate_at (for rezoning): recover material points."""
    m = flat_mesh([(40e-9, 0)], 40e-9, 10e-9, grading=1.0, near_width=40e-9)
    X = m.nodes
    u = np.empty(X.size)
    u[0::2] = 0.2 * X[:, 0] * (1 + X[:, 1] / 40e-9)       # a smooth non-affine map
    u[1::2] = -0.3 * X[:, 1] * (1 - 0.5 * X[:, 0] / 40e-9)
    x = X + u.reshape(-1, 2)
    rng = np.random.default_rng(4)
    e = rng.integers(0, m.elems.shape[0], 30)
    xi = rng.uniform(-0.9, 0.9, (30, 2))
    Xp = np.empty((30, 2))
    xp = np.empty((30, 2))
    K.interpolate_at(X, m.elems, e, xi, Xp)
    K.interpolate_at(x, m.elems, e, xi, xp)
    oe = np.empty(30, dtype=np.int64)
    ox = np.empty((30, 2))
    assert K.locate_points(xp, x, m.elems, oe, ox) == 0
    back = np.empty((30, 2))
    K.interpolate_at(X, m.elems, oe, ox, back)
    assert np.allclose(back, Xp, atol=1e-15, rtol=0)
    out = np.array([[100e-9, 10e-9]])
    assert K.locate_points(out, x, m.elems, oe[:1], ox[:1]) == 1
