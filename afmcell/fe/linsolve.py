"""Pluggable sparse direct solvers: ``fac = get_solver(name)``, ``solve = fac(A)``, ``solve(b)``.

The FE tangent keeps one sparsity pattern for a whole run (assembly.py scatters into a CSR
pattern built once), so every backend does its ordering / symbolic analysis **once per
pattern** and only the numeric factorisation per call (a new pattern, e.g. after rezoning, is
detected and analysed anew). ``get_solver`` returns a fresh :class:`Factorizer` (per run; it
holds that state).

- ``scipy`` (always available): SuperLU. The first matrix of a pattern is ordered by
  ``permc_spec="MMD_AT_PLUS_A"`` (fe_notes.md: 2-3x faster than the default ordering here);
  later ones are permuted symmetrically by that ordering (a precomputed map of the data) and
  factorised with the natural order, which skips the ordering.
- ``pardiso`` (optional: ``pip install afmcell[fast]``, pypardiso + MKL): Intel MKL PARDISO
  called directly through ctypes (pypardiso only locates the library): METIS ordering and
  symbolic factorisation once (phase 11), numeric factorisation per call (phase 22), solve
  with iterative refinement (phase 33), memory released when the Factorizer goes. A
  symmetric matrix (the tangent of a potential: checked on the first matrix of a pattern and
  every 16th after) uses the symmetric-indefinite factorisation (``mtype = -2``, upper
  triangle, Bunch-Kaufman pivoting); otherwise the general one (``mtype = 11``).
- ``cholmod`` (scikit-sparse; symmetric positive definite only): on request only.

``get_solver("auto")`` is pardiso when importable, else scipy. A singular matrix is an
:class:`~afmcell.errors.ConvergenceError` (reason ``singular``) from every backend. A solve
function is valid until the next factorisation of its Factorizer (PARDISO keeps one factor).
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import time
import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError, ParameterError
from .threads import fe_threads

SYM_CHECK_EVERY = 16          # calls between symmetry checks of one pattern
SYM_RTOL = 1e-10              # entrywise |a_ij - a_ji| <= rtol (|a_ij| + |a_ji|) + atol s_ij
SYM_ATOL = 1e-12              # s_ij = sqrt(|a_ii a_jj|): round-off of cancelled entries


class _Pattern:
    """A fixed square CSR pattern and the index maps the backends need (built once)."""

    def __init__(self, A: sp.csr_matrix):
        n = A.shape[0]
        self.n = n
        self.indptr = np.array(A.indptr, dtype=np.int64)
        self.indices = np.array(A.indices, dtype=np.int64)
        self.nnz = int(self.indices.size)
        self.rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(self.indptr))
        self.diag = np.full(n, -1, dtype=np.int64)
        on = self.rows == self.indices
        self.diag[self.rows[on]] = np.flatnonzero(on)
        # transpose map: data[tmap[k]] is the entry at the transposed position of entry k
        T = sp.csr_matrix((np.arange(1, self.nnz + 1, dtype=np.float64), self.indices,
                           self.indptr), shape=(n, n)).T.tocsr()
        T.sort_indices()
        self.structurally_symmetric = (np.array_equal(T.indptr, self.indptr)
                                       and np.array_equal(T.indices, self.indices))
        self.tmap = (T.data.astype(np.int64) - 1) if self.structurally_symmetric else None
        self.upper = np.flatnonzero(self.indices >= self.rows)
        self._scipy_map = None
        self.key = getattr(A, "pattern_key", None)

    def matches(self, A) -> bool:
        """Same pattern as ``A``: a matrix carrying this pattern's ``pattern_key`` (set by
        ``fe.assembly.Assembler.matrix``, whose pattern never changes) skips the compare of
        its index arrays."""
        if A.shape[0] != self.n or A.nnz != self.nnz:
            return False
        key = getattr(A, "pattern_key", None)
        if key is not None and key is self.key:
            return True
        return (np.array_equal(A.indptr, self.indptr)
                and np.array_equal(A.indices, self.indices))

    def is_symmetric(self, data: np.ndarray) -> bool:
        """Entrywise symmetry of ``data`` on this pattern, to round-off (diagonal-scaled)."""
        if self.tmap is None:
            return False
        up = self.upper
        a, b = data[up], data[self.tmap[up]]
        if self.diag.min() < 0:
            s = np.full(up.size, np.max(np.abs(data)) if data.size else 0.0)
        else:
            d = np.abs(data[self.diag])
            s = np.sqrt(d[self.rows[up]] * d[self.indices[up]])
        return bool(np.all(np.abs(a - b) <= SYM_RTOL * (np.abs(a) + np.abs(b)) + SYM_ATOL * s))

    def upper_csr(self):
        """(indptr, indices) int32 of the upper triangle (diagonal included)."""
        counts = np.bincount(self.rows[self.upper], minlength=self.n)
        ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        return ptr, self.indices[self.upper].astype(np.int32)


def _singular(err) -> ConvergenceError:
    return ConvergenceError(f"sparse factorisation failed: {err}", reason="singular")


# ---------------------------------------------------------------------------------- scipy

def _scipy_first(pat: _Pattern, A):
    """Factorise with the MMD ordering; store the ordering as a data map for later calls."""
    try:
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A",
                       options={"SymmetricMode": True})
    except RuntimeError as err:  # "Factor is exactly singular"
        raise _singular(err) from None
    q = np.argsort(lu.perm_c)
    # the permuted matrix A[q][:, q] in CSC: its data are data[dmap]
    P = sp.csr_matrix((np.arange(1, pat.nnz + 1, dtype=np.float64), pat.indices, pat.indptr),
                      shape=(pat.n, pat.n))[q][:, q].tocsc()
    P.sort_indices()
    pat._scipy_map = (q, P.data.astype(np.int64) - 1, P.indices.copy(), P.indptr.copy())
    return lu.solve, int(lu.L.nnz + lu.U.nnz)


def _scipy_next(pat: _Pattern, A):
    q, dmap, ind, ptr = pat._scipy_map
    Ap = sp.csc_matrix((np.asarray(A.data)[dmap], ind, ptr), shape=(pat.n, pat.n))
    try:
        lu = spla.splu(Ap, permc_spec="NATURAL", options={"SymmetricMode": True})
    except RuntimeError as err:
        raise _singular(err) from None

    def solve(b):
        b = np.asarray(b, dtype=np.float64)
        x = np.empty_like(b)
        x[q] = lu.solve(b[q])
        return x
    return solve, int(lu.L.nnz + lu.U.nnz)


# -------------------------------------------------------------------------------- PARDISO

_MKL = None
_MKL_LIB = None
_DOMAIN_PARDISO = 4           # MKL_DOMAIN_PARDISO


def _mkl_env_threads() -> bool:
    return bool(os.environ.get("MKL_NUM_THREADS") or os.environ.get("MKL_DOMAIN_NUM_THREADS"))


def pardiso_threads(n: int | None = None) -> int:
    """Set (``n``) and return the number of threads of MKL's PARDISO (not BLAS).

    The FE runs keep it at :func:`afmcell.fe.threads.fe_threads` (2 on a free 2-core machine,
    1 in pool workers) unless MKL_NUM_THREADS or MKL_DOMAIN_NUM_THREADS is set. MKL's threads
    spin for only 1 ms after a parallel region (KMP_BLOCKTIME=1 unless set; MKL's default is
    200 ms): spinning longer, they took the core the element loop's second thread needed (a
    Milli-Q run went from 26 s to 38 s); not spinning at all (0), every solve waited for them
    to wake (2.0 against 1.3 ms per solve; runs 21-22 s against 19 s; docs/fe_bench.md,
    session 5).
    """
    _mkl_pardiso()
    if n is not None:
        _MKL_LIB.MKL_Domain_Set_Num_Threads(ctypes.c_int(int(n)), ctypes.c_int(_DOMAIN_PARDISO))
    return int(_MKL_LIB.MKL_Domain_Get_Max_Threads(ctypes.c_int(_DOMAIN_PARDISO)))


def _follow_fe_threads() -> int:
    """PARDISO's thread count set to the FE runs' (unless MKL's variables decide it)."""
    have = pardiso_threads()
    if _mkl_env_threads():
        return have
    want = fe_threads()
    return have if want == have else pardiso_threads(want)


def _mkl_pardiso():
    """The ``pardiso`` entry of MKL (located by pypardiso; PYPARDISO_MKL_RT overrides)."""
    global _MKL, _MKL_LIB
    if _MKL is None:
        os.environ.setdefault("KMP_BLOCKTIME", "1")   # ms; before MKL's OpenMP runtime starts
        import pypardiso  # noqa: PLC0415
        _MKL_LIB = lib = pypardiso.PyPardisoSolver().libmkl
        lib.MKL_Domain_Get_Max_Threads.restype = ctypes.c_int
        if not _mkl_env_threads():
            lib.MKL_Domain_Set_Num_Threads(ctypes.c_int(fe_threads()), ctypes.c_int(_DOMAIN_PARDISO))
        fn = lib.pardiso
        i32p = ctypes.POINTER(ctypes.c_int32)
        fn.argtypes = [ctypes.c_void_p, i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p,
                       ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, i32p,
                       ctypes.c_void_p, i32p, ctypes.c_void_p, ctypes.c_void_p, i32p]
        fn.restype = None
        _MKL = fn
    return _MKL


_PARDISO_ERRORS = {-1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
                   -4: "zero pivot", -5: "internal error", -6: "reordering failed",
                   -7: "diagonal matrix is singular", -8: "32-bit integer overflow"}


def _pardiso_call(pt, mtype, phase, n, a, ia, ja, iparm, b=None, x=None):
    fn = _mkl_pardiso()
    one = ctypes.c_int32(1)
    err = ctypes.c_int32(0)
    perm = np.zeros(1, dtype=np.int32)
    fn(pt.ctypes.data, ctypes.byref(one), ctypes.byref(one), ctypes.byref(ctypes.c_int32(mtype)),
       ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(n)),
       None if a is None else a.ctypes.data, None if ia is None else ia.ctypes.data,
       None if ja is None else ja.ctypes.data, perm.ctypes.data, ctypes.byref(one),
       iparm.ctypes.data, ctypes.byref(ctypes.c_int32(0)),
       None if b is None else b.ctypes.data, None if x is None else x.ctypes.data,
       ctypes.byref(err))
    return int(err.value)


def _pardiso_release(pt, mtype, n, iparm):
    if np.any(pt):
        _pardiso_call(pt, mtype, -1, n, None, None, None, iparm)
        pt[:] = 0


class _PardisoHandle:
    """One PARDISO instance on a fixed pattern (one matrix type): analyse once, refactor."""

    def __init__(self, pat: _Pattern, mtype: int):
        self.mtype = mtype
        self.n = pat.n
        if mtype == -2:
            self.ia, self.ja = pat.upper_csr()
            self.sel = pat.upper
        else:
            self.ia, self.ja = pat.indptr.astype(np.int32), pat.indices.astype(np.int32)
            self.sel = None
        self.pt = np.zeros(64, dtype=np.int64)
        ip = np.zeros(64, dtype=np.int32)
        ip[0] = 1                        # own values below, zeros = defaults
        ip[1] = 2                        # METIS nested dissection
        ip[7] = 0                        # iterative refinement: automatic (2 steps if perturbed)
        ip[9] = 8 if mtype == -2 else 13  # pivot perturbation 1e-8 / 1e-13
        ip[10] = 0 if mtype == -2 else 1  # scaling (and matching) for the general type
        ip[12] = 0 if mtype == -2 else 1
        ip[17] = -1                      # report nnz of the factors
        ip[20] = 1                       # Bunch-Kaufman pivoting (symmetric indefinite)
        ip[34] = 1                       # zero-based indices
        self.iparm = ip
        self.a = None
        self.generation = 0
        self.analysed = False
        weakref.finalize(self, _pardiso_release, self.pt, mtype, self.n, ip)

    def _check(self, err, what):
        if err == 0:
            return
        msg = _PARDISO_ERRORS.get(err, "error")
        if err in (-4, -7):
            raise _singular(f"PARDISO {what}: {msg} ({err})")
        raise ConvergenceError(f"PARDISO {what} failed: {msg} ({err})", reason="linear solver")

    def analyse(self, data):
        a = np.ascontiguousarray(data if self.sel is None else data[self.sel], dtype=np.float64)
        self.threads = pardiso_threads()
        # two-level factorisation: measured 16.8 -> 12.4 ms on two threads (8642 dofs)
        self.iparm[23] = 1 if self.threads > 1 else 0
        self._check(_pardiso_call(self.pt, self.mtype, 11, self.n, a, self.ia, self.ja,
                                  self.iparm), "analysis")
        self.analysed = True

    def factor(self, data):
        # the factor keeps its own copy (iterative refinement uses it): data[sel] is one
        a = np.array(data, dtype=np.float64) if self.sel is None else \
            np.ascontiguousarray(data[self.sel], dtype=np.float64)
        self._check(_pardiso_call(self.pt, self.mtype, 22, self.n, a, self.ia, self.ja,
                                  self.iparm), "factorisation")
        self.a = a
        self.generation += 1
        return self.generation, int(self.iparm[13])

    def solve(self, b, gen):
        if gen != self.generation:
            raise RuntimeError("stale PARDISO factor: the Factorizer has factorised since")
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        self._check(_pardiso_call(self.pt, self.mtype, 33, self.n, self.a, self.ia, self.ja,
                                  self.iparm, b, x), "solve")
        return x

    @property
    def inertia(self):
        """(positive, negative) eigenvalue counts of the last factor (symmetric type only)."""
        return (int(self.iparm[21]), int(self.iparm[22])) if self.mtype == -2 else None


def _pardiso_factor(fz, pat: _Pattern, A):
    sym = fz.symmetric
    if sym == "auto":
        if fz._sym_known is None or fz.calls_on_pattern % SYM_CHECK_EVERY == 0:
            fz._sym_known = pat.is_symmetric(np.asarray(A.data)) and (fz._sym_known is not False)
        sym = fz._sym_known
    mtype = -2 if sym else 11
    h = fz._handles.get(mtype)
    # MKL crashed (segfault) on a factorisation with another thread count than its analysis,
    # and on a re-analysis of the same handle with the two-level setting changed: a change of
    # the thread count releases the handle and starts a new one
    want = _follow_fe_threads()
    if h is None or h.threads != want:
        t0 = time.perf_counter()
        if h is not None:
            _pardiso_release(h.pt, h.mtype, h.n, h.iparm)
        h = fz._handles[mtype] = _PardisoHandle(pat, mtype)
        h.analyse(A.data)
        fz.stats["analyses"] += 1
        fz.stats["t_analysis"] += time.perf_counter() - t0
    gen, perturbed = h.factor(A.data)
    fz.last_inertia = h.inertia
    fz.last_fill = int(h.iparm[17])
    if not perturbed:
        return lambda b: h.solve(b, gen)
    # perturbed pivots: a (near) singular matrix; accept only a solve that satisfies A x = b
    Ak = A.copy()

    def solve(b):
        x = h.solve(b, gen)
        r = Ak @ x - b
        if not (np.all(np.isfinite(x))
                and np.linalg.norm(r) <= 1e-8 * (np.linalg.norm(b) + 1e-300)):
            raise _singular(f"PARDISO: {perturbed} perturbed pivots and a residual of "
                            f"{np.linalg.norm(r) / (np.linalg.norm(b) + 1e-300):.2g}")
        return x
    return solve


# -------------------------------------------------------------------------------- CHOLMOD

def _cholmod_factor(fz, pat: _Pattern, A):
    from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky  # noqa: PLC0415
    A = sp.csc_matrix(A)
    try:
        if fz._chol is None:
            fz._chol = cholesky(A)
        else:
            fz._chol.cholesky_inplace(A)
    except CholmodNotPositiveDefiniteError as err:
        fz._chol = None
        raise _singular(err) from None
    return fz._chol


# ------------------------------------------------------------------------------ interface

BACKENDS = {"scipy": None, "pardiso": "pypardiso", "cholmod": "sksparse"}


class Factorizer:
    """``fac(A) -> solve``: factorise the square sparse ``A``; ``solve(b) -> x``.

    Keeps the ordering / symbolic analysis of the last pattern seen. ``stats`` counts
    analyses, factorisations and their times [s]; ``symmetric`` is ``"auto"``, True (the caller
    guarantees it) or False (PARDISO only).
    """

    def __init__(self, backend: str, *, symmetric="auto"):
        self.backend = backend
        self.symmetric = symmetric
        self.stats = {"analyses": 0, "factorisations": 0, "t_analysis": 0.0, "t_factor": 0.0}
        self.last_inertia = None     # PARDISO symmetric: (positive, negative) eigenvalues
        self.last_fill = None        # nonzeros of the last factor(s)
        self._reset(None)

    def _reset(self, pat):
        self._pat = pat
        self._handles = {}
        self._sym_known = None
        self._chol = None
        self._last = None
        self.calls_on_pattern = 0

    def __call__(self, A):
        A = A if sp.issparse(A) and A.format == "csr" else sp.csr_matrix(A)
        if getattr(A, "pattern_key", None) is None and not A.has_sorted_indices:
            A = A.sorted_indices()
        t0 = time.perf_counter()
        new = self._pat is None or not self._pat.matches(A)
        if new:
            self._reset(_Pattern(A))
        pat = self._pat
        if self.backend == "scipy":
            if new or pat._scipy_map is None:
                ta = time.perf_counter()
                solve, self.last_fill = _scipy_first(pat, A)
                self.stats["analyses"] += 1
                self.stats["t_analysis"] += time.perf_counter() - ta
            else:
                solve, self.last_fill = _scipy_next(pat, A)
        elif self.backend == "pardiso":
            solve = _pardiso_factor(self, pat, A)
        else:
            solve = _cholmod_factor(self, pat, A)
        self.calls_on_pattern += 1
        self.stats["factorisations"] += 1
        self.stats["t_factor"] += time.perf_counter() - t0
        self._last = solve
        return solve

    def last_solve_for(self, A):
        """The solve of the most recent factorisation if ``A`` has its pattern, else None
        (for chord / modified-Newton steps, newton.py)."""
        if self._last is None or self._pat is None or A is None:
            return None
        return self._last if self._pat.matches(A) else None


def available() -> list[str]:
    return [k for k, mod in BACKENDS.items()
            if mod is None or importlib.util.find_spec(mod) is not None]


def resolve(name: str = "auto") -> str:
    """The backend ``name`` stands for (``auto``: pardiso if installed, else scipy)."""
    if name == "auto":
        return "pardiso" if "pardiso" in available() else "scipy"
    if name not in BACKENDS:
        raise ParameterError(f"unknown linear solver {name!r}; known: auto, {', '.join(BACKENDS)}")
    if name not in available():
        raise ParameterError(f"linear solver {name!r} is not installed "
                             f"(available: {', '.join(available())}; pardiso: "
                             "pip install 'afmcell[fast]')")
    return name


def get_solver(name: str = "auto", *, symmetric="auto") -> Factorizer:
    """A new :class:`Factorizer` for the backend ``name`` (see :func:`resolve`)."""
    return Factorizer(resolve(name), symmetric=symmetric)


def solve(A, b, name: str = "auto") -> np.ndarray:
    return get_solver(name)(A)(b)
