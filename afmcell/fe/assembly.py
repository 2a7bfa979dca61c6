"""Assembly: a CSR pattern built once, numba scatter of element and edge terms into it.

Dofs: node ``i`` carries ``2 i`` (u_r) and ``2 i + 1`` (u_z). The pattern holds every coupling
of the Q9 connectivity (so edges, which lie inside elements, need no extra entries). Dirichlet
conditions are applied in place on the assembled ``data`` by precomputed index sets (rows and
columns of fixed dofs zeroed, unit diagonal) so the matrix is never rebuilt.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import kernels as K
from .elements import quadrature
from .threads import fe_threads


def element_dofs(conn: np.ndarray) -> np.ndarray:
    """(m, 2 k) dof numbers of the connectivity ``conn (m, k)``: (r0, z0, r1, z1, ...)."""
    conn = np.asarray(conn, dtype=np.int64)
    d = np.empty((conn.shape[0], 2 * conn.shape[1]), dtype=np.int64)
    d[:, 0::2] = 2 * conn
    d[:, 1::2] = 2 * conn + 1
    return d


@dataclass
class Pattern:
    """CSR sparsity pattern of the element connectivity and the scatter map of the elements."""

    ndof: int
    indptr: np.ndarray
    indices: np.ndarray
    emap: np.ndarray       # (m, 18, 18) positions in data
    diag: np.ndarray       # (ndof,) positions of the diagonal

    @property
    def nnz(self) -> int:
        return int(self.indices.size)


def _group_dofs(groups: np.ndarray) -> np.ndarray:
    """Dofs of node groups padded with -1 (a padded slot repeats the group's first node)."""
    g = np.asarray(groups, dtype=np.int64).copy()
    g = np.where(g < 0, g[:, :1], g)
    return element_dofs(g)


def build_pattern(elems: np.ndarray, n_nodes: int, extra_groups=()) -> Pattern:
    """Build the CSR pattern of ``elems (m, 9)`` once (sorted column indices).

    ``extra_groups``: further (k, q) node groups (-1 padded) whose nodes all couple, e.g. the
    two edges around a contact node (weighted gaps couple neighbouring surface elements).
    """
    dofs = element_dofs(elems)
    ndof = 2 * int(n_nodes)
    kk = dofs.shape[1]
    rows = np.repeat(dofs, kk, axis=1).ravel()
    cols = np.tile(dofs, (1, kk)).ravel()
    for grp in extra_groups:
        gd = _group_dofs(grp)
        q = gd.shape[1]
        rows = np.concatenate([rows, np.repeat(gd, q, axis=1).ravel()])
        cols = np.concatenate([cols, np.tile(gd, (1, q)).ravel()])
    A = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(ndof, ndof)).tocsr()
    A.sum_duplicates()
    A.sort_indices()
    # every dof must appear (isolated nodes get a diagonal entry)
    missing = np.setdiff1d(np.arange(ndof), np.unique(dofs))
    if missing.size:
        A = (A + sp.coo_matrix((np.ones(missing.size), (missing, missing)),
                               shape=(ndof, ndof))).tocsr()
        A.sort_indices()
    indptr = A.indptr.astype(np.int64)
    indices = A.indices.astype(np.int64)
    emap = K.csr_element_map(indptr, indices, dofs)
    diag = K.csr_element_map(indptr, indices, np.arange(ndof, dtype=np.int64)[:, None])[:, 0, 0]
    return Pattern(ndof, indptr, indices, emap, diag)


def group_map(pattern: Pattern, groups: np.ndarray) -> np.ndarray:
    """(k, 2q, 2q) CSR positions of the couplings of -1 padded node groups (k, q)."""
    return K.csr_element_map(pattern.indptr, pattern.indices, _group_dofs(groups))


def edge_map(pattern: Pattern, edges: np.ndarray) -> np.ndarray:
    """(k, 6, 6) positions in the CSR data of the couplings of 3-node edges."""
    emap = K.csr_element_map(pattern.indptr, pattern.indices, element_dofs(edges))
    if emap.size and emap.min() < 0:
        raise ValueError("edge couples nodes that share no element")
    return emap


# --------------------------------------------------------------------------- threads

_POOL: ThreadPoolExecutor | None = None
#: below this many elements the element loop stays on one thread (waking the helper
#: thread costs 70-300 us on this VM: docs/fe_bench.md, session 5)
PARALLEL_MIN_ELEMENTS = 400


def _pool() -> ThreadPoolExecutor:
    """The one helper thread of the element loop (the calling thread is the other)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="afmcell-asm")
    return _POOL


def _forget_pool() -> None:
    # a forked child has the pool object but not its thread: it would wait forever
    global _POOL
    _POOL = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def split_elements(mesh_nodes: np.ndarray, elems: np.ndarray):
    """Two element sets that share no node, and the rest: ``(A, B, S)`` index arrays.

    A and B can be assembled at the same time into the same arrays (no CSR entry or residual
    entry is written by both); S (the elements of the second half that touch the first) is
    assembled after them. The halves are cut along the ordering (polar angle of the element
    centre, r, z or the element index) that leaves the smallest S.
    """
    c = mesh_nodes[elems].mean(axis=1)

    def cut(order, h):
        a, rest = order[:h], order[h:]
        touched = np.zeros(mesh_nodes.shape[0], dtype=bool)
        touched[elems[a].ravel()] = True
        in_s = touched[elems[rest]].any(axis=1)
        return np.sort(a), np.sort(rest[~in_s]), np.sort(rest[in_s])

    keys = [np.arctan2(c[:, 0], c[:, 1]), c[:, 0], c[:, 1], np.arange(len(elems))]
    orders = [np.argsort(key, kind="stable") for key in keys]
    sep = [cut(o, len(o) // 2)[2].size for o in orders]
    best = int(np.argmin(sep))
    # second pass: move the cut so that A and B (without S) are about equal
    return cut(orders[best], (len(elems) - sep[best]) // 2)


@dataclass
class Timings:
    """Accumulated wall time [s] by part of the work."""

    assembly: float = 0.0
    contact: float = 0.0
    factorisation: float = 0.0
    other: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"assembly": self.assembly, "contact": self.contact,
                "factorisation": self.factorisation}


@dataclass
class Assembled:
    energy: float
    R: np.ndarray | None
    data: np.ndarray | None
    status: int
    bad_element: int
    jmin: float


class Assembler:
    """Element assembly of one mesh with its materials (see materials.MaterialTable).

    ``extra_terms`` is a list of callables ``term(u, R, data, mode) -> energy`` (follower
    pressure, ...) called after the elements; they add in place.
    """

    def __init__(self, mesh, materials, *, n_gauss: int = 3, n_edge_half: int = 3,
                 extra_groups=()):
        self.X = np.ascontiguousarray(mesh.nodes, dtype=np.float64)
        self.elems = np.ascontiguousarray(mesh.elems, dtype=np.int64)
        self.mat = np.ascontiguousarray(mesh.mat, dtype=np.int64)
        self.mesh = mesh
        self.quad = quadrature(n_gauss, n_edge_half)
        self.pattern = build_pattern(self.elems, self.X.shape[0], extra_groups)
        self.materials = materials
        self.mcode, self.mprops = materials.arrays(int(self.mat.max()) + 1,
                                                            np.unique(self.mat))
        self.extra_terms: list = []
        self.timings = Timings()
        self._jmin = np.zeros(1)
        self._pattern_key = object()     # identifies this (never changing) pattern
        self._parts = None               # (elems, mat, emap, index) of A, B, S (split_elements)
        if self.elems.shape[0] >= PARALLEL_MIN_ELEMENTS:
            self._parts = [(np.ascontiguousarray(self.elems[i]), np.ascontiguousarray(self.mat[i]),
                            np.ascontiguousarray(self.pattern.emap[i]), i, np.zeros(1))
                           for i in split_elements(self.X, self.elems)]

    @property
    def ndof(self) -> int:
        return self.pattern.ndof

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The CSR matrix of ``data`` on the pattern; it carries ``pattern_key`` (the linear
        solvers then skip comparing its 270k indices with the last factorised pattern's)."""
        p = self.pattern
        A = sp.csr_matrix((data, p.indices, p.indptr), shape=(p.ndof, p.ndof))
        A.has_sorted_indices = True
        A.pattern_key = self._pattern_key
        return A

    def assemble(self, u: np.ndarray, mode: int = 2) -> Assembled:
        """Energy (mode 0), + residual (1), + tangent data (2) of elements and extra terms."""
        t0 = time.perf_counter()
        q = self.quad
        R = np.zeros(self.ndof) if mode >= 1 else np.zeros(1)
        data = np.zeros(self.pattern.nnz) if mode >= 2 else np.zeros(1)
        if self._parts is not None and fe_threads() >= 2:
            energy, status, bad, jmin = self._elements_parallel(u, R, data, mode)
            self._jmin[0] = jmin
        else:
            energy, status, bad = K.elements_kernel(
                self.X, u, self.elems, self.mat, self.mcode, self.mprops, q.N, q.dN, q.w,
                self.pattern.emap, R, data, mode, self._jmin)
        if status == 0:
            for term in self.extra_terms:
                energy += term(u, R, data, mode)
        self.timings.assembly += time.perf_counter() - t0
        key = f"assemble_mode{mode}"
        self.timings.other[key] = self.timings.other.get(key, 0) + 1
        return Assembled(energy, R if mode >= 1 else None, data if mode >= 2 else None,
                         int(status), int(bad), float(self._jmin[0]) if status == 0 else np.nan)

    def _elements_parallel(self, u, R, data, mode):
        """The element loop on two threads: parts A and B at once (they share no node, so
        they write disjoint entries), then S. The sums differ from the serial loop's only in
        the order of additions at S's nodes (round-off); the failing element reported is the
        one of lowest index among the parts' first failures."""
        q = self.quad

        def run(part):
            el, mt, em, idx, jm = part
            e, st, bad = K.elements_kernel(self.X, u, el, mt, self.mcode, self.mprops, q.N,
                                           q.dN, q.w, em, R, data, mode, jm)
            return e, st, (int(idx[bad]) if st != 0 else -1), jm[0]

        fut = _pool().submit(run, self._parts[1])
        out = [run(self._parts[0])]
        out.append(fut.result())
        out.append(run(self._parts[2]))
        failed = [o for o in out if o[1] != 0]
        if failed:
            f = min(failed, key=lambda o: o[2])
            return np.inf, f[1], f[2], np.nan
        return sum(o[0] for o in out), 0, -1, min(o[3] for o in out)


class Constraints:
    """Homogeneous/prescribed Dirichlet dofs applied in place on CSR data and vectors."""

    def __init__(self, pattern: Pattern, fixed_dofs: np.ndarray):
        fixed = np.unique(np.asarray(fixed_dofs, dtype=np.int64))
        self.fixed = fixed
        mask = np.zeros(pattern.ndof, dtype=bool)
        mask[fixed] = True
        self.free_mask = ~mask
        rows = np.repeat(np.arange(pattern.ndof), np.diff(pattern.indptr))
        self._zero = np.flatnonzero(mask[rows] | mask[pattern.indices])
        self._diag = pattern.diag[fixed]

    def apply(self, R: np.ndarray, data: np.ndarray | None = None) -> None:
        R[self.fixed] = 0.0
        if data is not None:
            data[self._zero] = 0.0
            data[self._diag] = 1.0
