"""Two-thread FE runs (session 5): the split element loop, PARDISO's thread count, pools.

The element loop runs two element sets that share no node at once, then the elements between
them (fe/assembly.py ``split_elements``). Its sums differ from the serial loop's only in the
order of additions at the separator's nodes, so energy, residual and tangent must agree to
round-off, and a failing element must be reported as the serial loop reports it.
"""
import multiprocessing

import numpy as np
import pytest

from afmcell.fe import assembly, linsolve, scenes, threads
from afmcell.fe.assembly import Assembler, split_elements
from afmcell.params import MEDIA


@pytest.fixture
def restore_threads():
    old = threads._N
    yield
    threads._N = old


def _scene(tc=320e-9, medium="milliq", mesh="default", geometry="sphere"):
    spec = scenes.SceneSpec(t_c=tc, c0=MEDIA[medium].c0, depth=tc + 50e-9, mesh=mesh,
                            geometry=geometry, t_e=26e-9 if geometry == "sphere" else 0.0)
    return scenes.build_mesh(spec), scenes.build_materials(spec)


@pytest.mark.parametrize("geometry", ["sphere", "flat"])
def test_split_covers_every_element_once_and_the_halves_share_no_node(geometry):
    m, _ = _scene(geometry=geometry)
    a, b, s = split_elements(m.nodes, m.elems)
    allidx = np.concatenate([a, b, s])
    assert np.array_equal(np.sort(allidx), np.arange(len(m.elems)))
    assert not np.intersect1d(m.elems[a].ravel(), m.elems[b].ravel()).size
    # balanced halves and a thin separator (Milli-Q sphere, measured: 511 / 506 / 19)
    assert abs(a.size - b.size) <= 0.05 * len(m.elems)
    assert s.size <= 0.08 * len(m.elems)


def _deformed(asm, seed=0):
    """A deformed state: radial and axial stretch, shear and hoop strain, some scatter;
    u_r vanishes on the axis (no inversion)."""
    X = asm.X
    rng = np.random.default_rng(seed)
    L = float(np.ptp(X[:, 1]))
    u = np.zeros(asm.ndof)
    u[0::2] = X[:, 0] * (0.03 + 0.02 * X[:, 1] / L + 1e-3 * rng.standard_normal(len(X)))
    u[1::2] = -0.05 * X[:, 1] + 0.01 * X[:, 0]
    return u


def test_two_threads_equal_the_serial_loop_to_round_off(restore_threads):
    m, mats = _scene()
    asm = Assembler(m, mats)
    assert asm._parts is not None
    u = _deformed(asm)
    out = {}
    for n in (1, 2):
        threads.fe_threads(n)
        out[n] = [asm.assemble(u, mode) for mode in (0, 1, 2)]
    for mode in (0, 1, 2):
        s, p = out[1][mode], out[2][mode]
        assert s.status == p.status == 0
        assert p.energy == pytest.approx(s.energy, rel=1e-13)
        assert p.jmin == s.jmin
        if mode >= 1:
            assert np.max(np.abs(p.R - s.R)) <= 1e-12 * np.max(np.abs(s.R))
        if mode == 2:
            assert np.max(np.abs(p.data - s.data)) <= 1e-12 * np.max(np.abs(s.data))
            # bit-equal outside the separator's nodes: the halves add in the serial order
            sep = np.unique(m.elems[asm._parts[2][3]])
            rows = np.repeat(np.arange(asm.ndof), np.diff(asm.pattern.indptr))
            away = ~np.isin(rows // 2, sep)
            assert np.array_equal(p.data[away], s.data[away])


def test_a_failing_element_is_reported_as_the_serial_loop_reports_it(restore_threads):
    m, mats = _scene()
    asm = Assembler(m, mats)
    u = np.zeros(asm.ndof)
    # push a node of each half through its neighbours: several inverted elements
    for part in (asm._parts[1], asm._parts[0]):
        node = int(m.elems[part[3][len(part[3]) // 2], 4])      # an element's centre node
        h = float(np.ptp(m.nodes[m.elems[part[3][len(part[3]) // 2]], 1]))
        u[2 * node + 1] = -3.0 * h
    res = {}
    for n in (1, 2):
        threads.fe_threads(n)
        res[n] = asm.assemble(u, 2)
    assert res[1].status != 0
    assert (res[2].status, res[2].bad_element) == (res[1].status, res[1].bad_element)
    assert res[2].energy == np.inf and np.isnan(res[2].jmin)


def test_thread_setting_validates_and_reads_the_environment(monkeypatch, restore_threads):
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError):
            threads.fe_threads(bad)
    monkeypatch.setenv("AFMCELL_THREADS", "1")
    threads._N = None
    assert threads.fe_threads() == 1
    monkeypatch.delenv("AFMCELL_THREADS")
    threads._N = None
    assert threads.fe_threads() == min(2, threads.available_cores())
    threads.single_threaded()
    assert threads.fe_threads() == 1


@pytest.mark.skipif("pardiso" not in linsolve.available(), reason="pypardiso not installed")
def test_pardiso_follows_the_thread_setting(monkeypatch, restore_threads):
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    monkeypatch.delenv("MKL_DOMAIN_NUM_THREADS", raising=False)
    import scipy.sparse as sp
    n = 200
    A = sp.diags([np.full(n - 1, -1.0), np.full(n, 4.0), np.full(n - 1, -1.0)], [-1, 0, 1],
                 format="csr")
    b = np.ones(n)
    for k in (1, 2, 1):
        threads.fe_threads(k)
        fz = linsolve.get_solver("pardiso", symmetric=True)
        x = fz(A)(b)
        assert linsolve.pardiso_threads() == k
        assert np.allclose(A @ x, b, rtol=1e-12)


def _child_assembles(q):
    m, mats = _scene(mesh="coarse", tc=152e-9, medium="cacl2")
    asm = Assembler(m, mats)
    threads.fe_threads(2)
    a = asm.assemble(np.zeros(asm.ndof), 2)
    q.put((a.status, asm._parts is not None))


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork")
def test_a_forked_child_does_not_wait_for_the_parents_helper_thread(restore_threads):
    """The helper thread does not survive a fork; the child must start its own (a hang here
    would be the bug: the child waiting on the parent's thread)."""
    m, mats = _scene(mesh="coarse", tc=152e-9, medium="cacl2")
    threads.fe_threads(2)
    asm = Assembler(m, mats)
    asm.assemble(np.zeros(asm.ndof), 2)            # the parent's helper thread exists now
    assert assembly._POOL is not None
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child_assembles, args=(q,))
    p.start()
    p.join(120)
    alive = p.is_alive()
    if alive:
        p.kill()
    assert not alive and p.exitcode == 0
    status, parallel = q.get(timeout=5)
    assert status == 0


def test_pool_workers_run_single_threaded(restore_threads):
    from afmcell.fitting.surrogate import map_chunks
    threads.fe_threads(2)
    out = map_chunks(_report_threads, [0, 1, 2], workers=2)
    assert out == [1, 1, 1]
    assert threads.fe_threads() == 2


def _report_threads(_):
    return threads.fe_threads()
