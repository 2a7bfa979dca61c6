"""Sparse direct solvers (fe/linsolve.py) on a real assembled FE tangent.

Every backend is compared with an independent solve (scipy's ``spsolve``, SuperLU with its
default COLAMD ordering) to 1e-10 relative, on the tangent of a sphere scene (envelope + gel
capsule, follower turgor, active contact, perturbed state), on a second matrix of the same
pattern (where the stored ordering / symbolic analysis is reused), on a symmetric-indefinite
shift of it and on a non-symmetric perturbation. PARDISO tests skip without pypardiso.
"""
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from afmcell.errors import ConvergenceError, ParameterError
from afmcell.fe import linsolve
from afmcell.fe.indent import Problem
from afmcell.fe.scenes import SceneSpec, build_materials, build_mesh, build_tip

HAVE_PARDISO = "pardiso" in linsolve.available()
needs_pardiso = pytest.mark.skipif(not HAVE_PARDISO, reason="pypardiso is not installed")
BACKENDS = ["scipy", pytest.param("pardiso", marks=needs_pardiso)]


@pytest.fixture(scope="module")
def tangent():
    """(A, b, A2): constrained tangent and residual of a sphere scene; A2 = another state."""
    spec = SceneSpec(t_c=60e-9, mesh=12e-9, depth=20e-9)
    m = build_mesh(spec)
    pb = Problem(m, build_materials(spec), build_tip(spec), pressure=spec.p)
    pb.pressure.p = spec.p
    rng = np.random.default_rng(11)
    mats = []
    for amp in (2e-10, 5e-10):
        u = rng.normal(size=pb.asm.ndof) * amp
        u[2 * m.node_sets["axis"]] = 0.0
        pb.contact_on = True
        pb.contact.set_penalty(pb.tangent_diag(u))
        a = int(m.node_sets["apex"][0])
        pb.contact.z_apex = m.nodes[a, 1] - 3e-9
        ev = pb.evaluate(u, 2)
        assert ev.status == 0
        pb.cons.apply(ev.R, ev.data)
        mats.append((pb.asm.matrix(ev.data.copy()), ev.R.copy()))
    assert pb.contact.n_active >= 2          # the contact terms are in the matrix
    (A, b), (A2, _) = mats
    return A, b, A2


def _ref(A, b):
    return spla.spsolve(sp.csc_matrix(A), b)


def _rel(x, y):
    return np.linalg.norm(x - y) / np.linalg.norm(y)


def test_the_tangent_is_symmetric_and_the_detector_sees_it(tangent):
    A, _, _ = tangent
    pat = linsolve._Pattern(A)
    assert pat.structurally_symmetric
    assert pat.is_symmetric(A.data)
    B = A.copy()
    k = int(np.flatnonzero(pat.indices != pat.rows)[B.nnz // 3])
    B.data[k] *= 1 + 1e-6                     # one off-diagonal entry
    assert not pat.is_symmetric(B.data)


@pytest.mark.parametrize("name", BACKENDS)
def test_solution_matches_superlu_and_analysis_is_reused(tangent, name):
    A, b, A2 = tangent
    fac = linsolve.get_solver(name)
    assert fac.backend == name
    x = fac(A)(b)
    assert _rel(x, _ref(A, b)) <= 1e-10
    fill = fac.last_fill
    # same pattern, other values (and the same matrix again): no new analysis
    x2 = fac(A2)(b)
    assert _rel(x2, _ref(A2, b)) <= 1e-10
    assert _rel(fac(A)(b), x) <= 1e-10
    assert fac.stats["analyses"] == 1 and fac.stats["factorisations"] == 3
    assert 0 < fac.last_fill <= 1.02 * fill          # the stored ordering is the good one
    if name == "scipy":                              # ... as good as SuperLU's own MMD
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A",
                       options={"SymmetricMode": True})
        assert fill <= 1.02 * (lu.L.nnz + lu.U.nnz)
        assert fill < 0.5 * (lambda f: f.L.nnz + f.U.nnz)(
            spla.splu(sp.csc_matrix(A), permc_spec="NATURAL"))
    # a different pattern (e.g. after rezoning) is detected and analysed anew
    C = sp.csr_matrix(A[:-2, :-2])
    C.sort_indices()
    xc = fac(C)(b[:-2])
    assert _rel(xc, _ref(C, b[:-2])) <= 1e-10
    assert fac.stats["analyses"] == 2


@pytest.mark.parametrize("name", BACKENDS)
def test_symmetric_indefinite_and_nonsymmetric_matrices(tangent, name):
    A, b, _ = tangent
    pat = linsolve._Pattern(A)
    # indefinite: shift the diagonal by 1.5x its own value on a third of the rows
    S = A.copy()
    rows = np.arange(0, A.shape[0], 3)
    S.data[pat.diag[rows]] *= -0.5
    fac = linsolve.get_solver(name)
    assert _rel(fac(S)(b), _ref(S, b)) <= 1e-10
    if name == "pardiso":
        pos, neg = fac.last_inertia
        assert neg > 0 and pos + neg == A.shape[0]
    # non-symmetric values on the same pattern: the general factorisation is used
    N = A.copy()
    off = np.flatnonzero(pat.indices > pat.rows)
    N.data[off] *= 1.0 + 0.01 * np.random.default_rng(3).uniform(size=off.size)
    fac = linsolve.get_solver(name)
    # this perturbed matrix is worse conditioned (measured 2.5e-10 with SuperLU, ~1e-13 with
    # PARDISO); a wrong solve is off by O(1)
    assert _rel(fac(N)(b), _ref(N, b)) <= 1e-8
    if name == "pardiso":
        assert -2 not in fac._handles and 11 in fac._handles


@pytest.mark.parametrize("name", BACKENDS)
def test_singular_matrix_is_a_convergence_error(tangent, name):
    A, b, _ = tangent
    pat = linsolve._Pattern(A)
    Z = A.copy()
    r = A.shape[0] // 2                       # zero one row and its column
    Z.data[(pat.rows == r) | (pat.indices == r)] = 0.0
    fac = linsolve.get_solver(name)
    with pytest.raises(ConvergenceError) as err:
        fac(Z)(b)
    assert err.value.reason == "singular"


@needs_pardiso
def test_pardiso_solve_of_a_superseded_factor_is_refused(tangent):
    A, b, A2 = tangent
    fac = linsolve.get_solver("pardiso")
    s1 = fac(A)
    fac(A2)
    with pytest.raises(RuntimeError):
        s1(b)


def test_auto_picks_the_fastest_installed_and_unknown_is_a_usage_error(monkeypatch):
    assert linsolve.resolve("auto") == ("pardiso" if HAVE_PARDISO else "scipy")
    monkeypatch.setattr(linsolve, "available", lambda: ["scipy"])
    assert linsolve.resolve("auto") == "scipy"
    with pytest.raises(ParameterError):
        linsolve.resolve("pardiso")
    with pytest.raises(ParameterError):
        linsolve.resolve("umfpack")


def test_solve_helper_on_a_small_matrix():
    A = sp.csr_matrix(np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]]))
    b = np.array([1.0, 2.0, 3.0])
    assert np.allclose(linsolve.solve(A, b, "scipy"), np.linalg.solve(A.toarray(), b),
                       rtol=1e-13, atol=0)
    assert not math.isnan(linsolve.solve(A, b)[0])


def test_solver_table_machinery_on_a_small_mesh():
    """bench_fe.solver_table: every solver solves the same real tangent (timings not tested)."""
    from afmcell.fe.bench_fe import solver_table, solver_table_markdown
    rows = solver_table(cases=("cacl2",), meshes=(12e-9,), reps=1)
    names = [r["solver"] for r in rows]
    assert names[:2] == ["scipy-each", "scipy"] and ("pardiso" in names) == HAVE_PARDISO
    assert all(r["diff"] <= 1e-10 and r["factor"] > 0 and r["speedup"] > 0 for r in rows)
    assert rows[1]["speedup"] == 1.0 and rows[0]["dofs"] == rows[-1]["dofs"] > 1000
    assert "| scipy-each |" in solver_table_markdown(rows)


def test_bench_cli_rejects_an_unknown_solver():
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "afmcell", "bench", "fe", "--solver", "umfpack",
                          "--no-jit"], capture_output=True, text=True)
    assert out.returncode == 2 and "unknown linear solver" in out.stderr
    assert "Traceback" not in out.stderr


@needs_pardiso
def test_pardiso_survives_a_change_of_thread_count():
    """MKL crashed (segfault) when the thread count changed between analysis and
    factorisation of the 5k-dof CaCl2 tangent: the handle re-analyses instead."""
    from afmcell.fe.bench_fe import _tangent, case_spec
    A, b = _tangent(case_spec("cacl2", mesh="coarse"))
    from afmcell.fe import threads
    A2 = A.copy()
    A2.data *= 1.5
    n0 = threads.fe_threads()
    try:
        # PARDISO follows the FE thread setting (fe/threads.py), read at every factorisation
        for first, then in ((2, 1), (1, 2)):
            threads.fe_threads(first)
            fac = linsolve.get_solver("pardiso")
            fac(A)(b)
            threads.fe_threads(then)
            assert _rel(fac(A2)(b), _ref(A2, b)) <= 1e-10
            assert fac.stats["analyses"] == 2
    finally:
        threads.fe_threads(n0)
