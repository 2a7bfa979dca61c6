"""Assembly: a CSR pattern built once, numba scatter of element and edge terms into it.

Dofs: node ``i`` carries ``2 i`` (u_r) and ``2 i + 1`` (u_z). The pattern holds every coupling
of the Q9 connectivity (so edges, which lie inside elements, need no extra entries). Dirichlet
conditions are applied in place on the assembled ``data`` by precomputed index sets (rows and
columns of fixed dofs zeroed, unit diagonal) so the matrix is never rebuilt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import kernels as K
from .elements import quadrature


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

    @property
    def ndof(self) -> int:
        return self.pattern.ndof

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        p = self.pattern
        return sp.csr_matrix((data, p.indices, p.indptr), shape=(p.ndof, p.ndof))

    def assemble(self, u: np.ndarray, mode: int = 2) -> Assembled:
        """Energy (mode 0), + residual (1), + tangent data (2) of elements and extra terms."""
        t0 = time.perf_counter()
        q = self.quad
        R = np.zeros(self.ndof) if mode >= 1 else np.zeros(1)
        data = np.zeros(self.pattern.nnz) if mode >= 2 else np.zeros(1)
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
