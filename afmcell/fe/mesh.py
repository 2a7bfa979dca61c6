"""Axisymmetric Q9 meshes of the two scenes: a layered flat block and a coated spherical cell.

Coordinates are ``(r, z)`` in metres in the meridian half-plane ``r >= 0``; the indentation
axis is ``r = 0`` and the tip comes down from ``+z``.

**Element** (Q9, quadratic Lagrange): 9 nodes per row of ``elems``, in the order
4 corners counter-clockwise in the ``(r, z)`` plane (positive Jacobian with ``r`` as the first
and ``z`` as the second coordinate), then the 4 mid-side nodes of edges 0-1, 1-2, 2-3, 3-0,
then the centre. Mid-side and centre nodes lie on the exact geometry (straight lines in the
flat scene, exact circles in the spherical one), so the geometry is quadratic (isoparametric).

**Sets** (see FE_CONTRACT.md):

- ``node_sets['axis']``: nodes on ``r = 0`` (``u_r = 0``).
- ``node_sets['bottom']``: fully fixed nodes (``u_r = u_z = 0``): the rigid base of the flat
  scene; the adhesion patch of the spherical one (see :func:`sphere_mesh`).
- ``node_sets['sym_z']``: nodes with ``u_z = 0`` only (the equatorial symmetry plane of the
  spherical scene with ``support='equator'``; empty otherwise).
- ``node_sets['apex']``: the one node on the axis at the top of the contact surface.
- ``edge_sets['contact']``: quadratic edges ``(end, mid, end)`` of the top (outer) surface,
  ordered from the axis outward; each edge's first node is the one nearer the axis.
- ``edge_sets['pressure']``: the envelope's inner face (spherical scene; empty ``(0, 3)``
  otherwise), ordered from the apex side outward.
- ``edge_sets['interface']``: the bottom face of the capsule (where it is bonded to the
  envelope, or to the rigid base of a flat scene), ordered from the axis outward like
  'contact'; empty when there is no capsule. The tip meets it through the squeezed capsule film
  (fe/contact.py, ``film``).
- Normal convention for every edge set: with ``x(xi)`` the quadratic edge from its first to its
  last node, ``n = (-dz/dxi, dr/dxi) / |dx/dxi|`` (the tangent turned +90 degrees). For
  'contact' ``n`` is the outward normal of the body (it points toward the tip). For 'pressure'
  ``n`` points from the pressurised cavity into the wall, i.e. the turgor traction on the wall
  is ``+p n`` (in the current configuration for a follower load).

Material ids: 0 envelope (elastic), 1 capsule gel (``MAT_ENVELOPE``, ``MAT_CAPSULE``).
Meshes are plain numpy; quality checks (Jacobians at the 3x3 Gauss points, volume) are here
in numpy too, independent of the numba kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError

MAT_ENVELOPE = 0
MAT_CAPSULE = 1

# Q9 local node positions (xi, eta) in the order documented above
Q9_LOCAL = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1],
                     [0, -1], [1, 0], [0, 1], [-1, 0], [0, 0]], dtype=np.float64)
# (i, j) offsets of the Q9 nodes on the quadratic logical grid, same order
_Q9_OFFSETS = ((0, 0), (2, 0), (2, 2), (0, 2), (1, 0), (2, 1), (1, 2), (0, 1), (1, 1))


@dataclass
class Mesh:
    """An axisymmetric Q9 mesh (see the module docstring for all conventions)."""

    nodes: np.ndarray                     # (n, 2) float64, [r, z] in m
    elems: np.ndarray                     # (m, 9) int64
    mat: np.ndarray                       # (m,) int32
    node_sets: dict = field(default_factory=dict)
    edge_sets: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.nodes = np.ascontiguousarray(self.nodes, dtype=np.float64)
        self.elems = np.ascontiguousarray(self.elems, dtype=np.int64)
        self.mat = np.ascontiguousarray(self.mat, dtype=np.int32)
        self.node_sets = {k: np.ascontiguousarray(v, dtype=np.int64)
                          for k, v in self.node_sets.items()}
        self.edge_sets = {k: np.ascontiguousarray(np.reshape(v, (-1, 3)), dtype=np.int64)
                          for k, v in self.edge_sets.items()}
        for key in ("axis", "bottom", "sym_z", "apex"):
            self.node_sets.setdefault(key, np.zeros(0, np.int64))
        for key in ("contact", "pressure", "interface"):
            self.edge_sets.setdefault(key, np.zeros((0, 3), np.int64))

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elems(self) -> int:
        return self.elems.shape[0]

    @property
    def n_dofs(self) -> int:
        return 2 * self.n_nodes

    def summary(self) -> dict:
        return {"elements": int(self.n_elems), "nodes": int(self.n_nodes),
                "dofs": int(self.n_dofs), "element": "Q9",
                "contact_edges": int(len(self.edge_sets["contact"])),
                "pressure_edges": int(len(self.edge_sets["pressure"])),
                "min_size": float(self.meta.get("h_near", float("nan"))),
                **{k: v for k, v in self.meta.items() if isinstance(v, (int, float, str))}}


# ------------------------------------------------------------------------------------
# shape functions and quality checks (numpy)
# ------------------------------------------------------------------------------------

def q9_shape(xi: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Q9 shape functions N (9,) and derivatives dN/d(xi, eta) (9, 2) at one point."""
    def l1(s):
        return np.array([0.5 * s * (s - 1.0), 0.5 * s * (s + 1.0), 1.0 - s * s])

    def d1(s):
        return np.array([s - 0.5, s + 0.5, -2.0 * s])
    # 1D index of each Q9 node: -1 -> 0, +1 -> 1, 0 -> 2
    idx = {-1.0: 0, 1.0: 1, 0.0: 2}
    lx, ly, dx, dy = l1(xi), l1(eta), d1(xi), d1(eta)
    n = np.empty(9)
    dn = np.empty((9, 2))
    for a, (x, y) in enumerate(Q9_LOCAL):
        i, j = idx[x], idx[y]
        n[a] = lx[i] * ly[j]
        dn[a, 0] = dx[i] * ly[j]
        dn[a, 1] = lx[i] * dy[j]
    return n, dn


def gauss_legendre(n: int = 3) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def gauss_jacobians(mesh: Mesh, n_gauss: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """det(dx/dxi) and radius r at every Gauss point: two (m, n_gauss**2) arrays."""
    pts, _ = gauss_legendre(n_gauss)
    xy = mesh.nodes[mesh.elems]                       # (m, 9, 2)
    dets, radii = [], []
    for xi in pts:
        for eta in pts:
            n, dn = q9_shape(xi, eta)
            jac = np.einsum("mai,aj->mij", xy, dn)   # (m, 2, 2): d x_i / d xi_j
            dets.append(jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0])
            radii.append(xy[:, :, 0] @ n)
    return np.stack(dets, axis=1), np.stack(radii, axis=1)


def mesh_volume(mesh: Mesh, *, mat: int | None = None, n_gauss: int = 4) -> float:
    """Volume of revolution 2 pi \\int r dA of the mesh (or of one material), m^3."""
    pts, wts = gauss_legendre(n_gauss)
    w2 = np.outer(wts, wts).ravel()
    det, r = gauss_jacobians(mesh, n_gauss)
    vol = 2.0 * math.pi * (det * r) @ w2
    if mat is not None:
        vol = vol[mesh.mat == mat]
    return float(vol.sum())


def check_mesh(mesh: Mesh) -> None:
    """Raise :class:`ParameterError` if a Jacobian at a Gauss point is not positive."""
    det, _ = gauss_jacobians(mesh, 3)
    if not np.all(det > 0):
        bad = int(np.argmin(det.min(axis=1)))
        raise ParameterError(f"mesh element {bad} has a non-positive Jacobian "
                             f"({det.min():.3g}); refine the mesh or check the geometry")


def edge_normals(mesh: Mesh, name: str, xi: float = 0.0) -> np.ndarray:
    """Unit normals ``n = (-dz/dxi, dr/dxi)/|.|`` of edge set ``name`` at edge coordinate xi."""
    e = mesh.edge_sets[name]
    x = mesh.nodes[e]                                  # (k, 3, 2), order end, mid, end
    dn = np.array([xi - 0.5, xi + 0.5, -2.0 * xi])     # d/dxi of [N_end0, N_end1, N_mid]
    t = dn[0] * x[:, 0] + dn[2] * x[:, 1] + dn[1] * x[:, 2]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


# ------------------------------------------------------------------------------------
# spacing helpers
# ------------------------------------------------------------------------------------

def graded_points(length: float, h0: float, *, ratio: float = 1.2, h_max: float | None = None,
                  uniform: float = 0.0) -> np.ndarray:
    """Corner coordinates 0 .. length: size ``h0`` up to ``uniform``, then x``ratio`` per
    element up to ``h_max``; the graded part is scaled to end exactly at ``length``."""
    if not (length > 0 and h0 > 0):
        raise ParameterError(f"graded spacing needs length > 0 and h0 > 0 "
                             f"(got {length:g}, {h0:g})")
    h_max = length if h_max is None else max(h_max, h0)
    uniform = min(max(uniform, 0.0), length)
    n_u = int(round(uniform / h0))
    if n_u > 0 and uniform > length - 0.5 * h0:      # the whole length is uniform
        n = max(1, int(round(length / h0)))
        return np.linspace(0.0, length, n + 1)
    x0 = n_u * h0
    sizes, h, rest = [], h0, length - x0
    while sum(sizes) < rest:
        h = min(h * ratio, h_max) if sizes or n_u else h
        sizes.append(h)
    sizes = np.array(sizes)
    if len(sizes) > 1 and sizes.sum() - rest > 0.5 * sizes[-1]:
        sizes = sizes[:-1]
    sizes *= rest / sizes.sum()
    return np.concatenate([np.linspace(0.0, x0, n_u + 1), x0 + np.cumsum(sizes)])


def _quadratic_line(corners: np.ndarray) -> np.ndarray:
    """Insert the midpoints: 2n+1 node coordinates from n+1 corner coordinates."""
    out = np.empty(2 * len(corners) - 1)
    out[0::2] = corners
    out[1::2] = 0.5 * (corners[:-1] + corners[1:])
    return out


def _grid_elements(n1: int, n2: int) -> np.ndarray:
    """Q9 connectivity on a (2 n1 + 1) x (2 n2 + 1) node grid, node id = j * (2 n1 + 1) + i."""
    w = 2 * n1 + 1
    i0 = 2 * np.arange(n1)
    j0 = 2 * np.arange(n2)
    ii, jj = np.meshgrid(i0, j0, indexing="xy")       # element (row j, column i)
    cols = [(jj + dj) * w + (ii + di) for di, dj in _Q9_OFFSETS]
    return np.stack([c.ravel() for c in cols], axis=1).astype(np.int64)


def _layer_z(layers, h_top: float, ratio: float, h_max: float | None):
    """z corner coordinates through bottom-up ``layers``, graded from ``h_top`` at the top
    down; a layer given as (t, mat, n) gets n uniform elements."""
    mats = []
    top = sum(t for t, *_ in layers)
    h = h_top
    chunks = []
    for lay in reversed(layers):                      # top-down
        t, m = lay[0], lay[1]
        n_fixed = lay[2] if len(lay) > 2 else None
        if n_fixed:
            pts = np.linspace(0.0, t, int(n_fixed) + 1)
            h = t / int(n_fixed)
        else:
            pts = graded_points(t, h, ratio=ratio, h_max=h_max)
            h = pts[-1] - pts[-2]
        chunks.append((t, m, pts))
    z_top = top
    coords = [np.array([top])]
    for t, m, pts in chunks:                          # top-down; pts measured downward
        coords.append(z_top - pts[1:])
        mats.extend([m] * (len(pts) - 1))
        z_top -= t
    z = np.concatenate(coords)[::-1]
    z[0] = 0.0
    return z, np.array(mats[::-1], dtype=np.int32)


# ------------------------------------------------------------------------------------
# generators
# ------------------------------------------------------------------------------------

def flat_mesh(layers, width: float, h_near: float, *, grading: float = 1.15,
              near_width: float | None = None, h_max: float | None = None,
              grading_z: float | None = None) -> Mesh:
    """Layered flat block on a rigid base, axisymmetric about r = 0.

    ``layers``: bottom-up list of ``(thickness, mat_id)`` or ``(thickness, mat_id, n_elems)``
    (a given ``n_elems`` makes that layer uniform through its thickness, e.g. 2-3 quadratic
    elements through a stiff envelope). Layers share their interface nodes (perfect bonding).
    ``width``: outer radius of the block (its side ``r = width`` is free). The bottom
    ``z = 0`` is the rigid base (``bottom``: fully fixed). Radially the size is ``h_near`` up
    to ``near_width`` (default 10 h_near), then grows by ``grading`` up to ``h_max``;
    vertically it is ``h_near`` at the top surface and grows downward by ``grading_z``.
    A single layer makes a block for half-space checks (take width, depth >> contact radius).
    """
    layers = [tuple(lay) for lay in layers if lay[0] > 0]
    if not layers:
        raise ParameterError("flat_mesh needs at least one layer of positive thickness")
    if not (width > 0 and h_near > 0):
        raise ParameterError("flat_mesh needs width > 0 and h_near > 0")
    near_width = 10 * h_near if near_width is None else near_width
    r_c = graded_points(width, h_near, ratio=grading, h_max=h_max, uniform=near_width)
    z_c, emat = _layer_z(layers, h_near, grading_z or grading, h_max)
    rr, zz = _quadratic_line(r_c), _quadratic_line(z_c)
    n1, n2 = len(r_c) - 1, len(z_c) - 1
    R, Z = np.meshgrid(rr, zz, indexing="xy")
    nodes = np.stack([R.ravel(), Z.ravel()], axis=1)
    elems = _grid_elements(n1, n2)
    mat = np.repeat(emat, n1)
    w = 2 * n1 + 1
    top_row = (2 * n2) * w + np.arange(w)
    contact = np.stack([top_row[0:-1:2], top_row[1::2], top_row[2::2]], axis=1)
    thickness = float(z_c[-1])
    interface = np.zeros((0, 3), np.int64)
    if any(m == MAT_CAPSULE for _, m, *_ in layers):
        e0 = int(np.nonzero(emat == MAT_CAPSULE)[0][0])     # first capsule element row
        row = (2 * e0) * w + np.arange(w)
        interface = np.stack([row[0:-1:2], row[1::2], row[2::2]], axis=1)
    meta = {"geometry": "flat", "width": float(width), "height": thickness,
            "h_near": float(h_near), "z_top": thickness,
            "layers": [(float(t), int(m)) for t, m, *_ in layers]}
    return Mesh(nodes, elems, mat,
                node_sets={"axis": np.arange(0, nodes.shape[0], w),
                           "bottom": np.arange(w),
                           "apex": np.array([top_row[0]])},
                edge_sets={"contact": contact, "interface": interface}, meta=meta)


def sphere_mesh(R: float, t_e: float, t_c: float, *, h_near: float = 2e-9,
                near_arc: float = 60e-9, grading: float = 1.15, h_far: float = 40e-9,
                d_theta_max: float = 0.08, n_e: int = 2, n_c: int | None = None,
                h_radial: float | None = None, radial_grading: float = 1.2,
                support: str = "bottom", support_angle: float = math.radians(30.0)) -> Mesh:
    """A spherical cell: envelope ``R - t_e <= rho <= R`` carrying the capsule
    ``R <= rho <= R + t_c`` on its outside, centre at the origin, apex on +z (theta = 0).

    ``R`` is the envelope's *outer* radius (the cell's radius under its capsule); its
    mid-surface radius is ``R - t_e / 2``. Polar angle ``theta`` from the apex: the outer
    surface has arc size ``h_near`` up to arc length ``near_arc`` from the apex, then grows by
    ``grading`` up to ``h_far`` (and at most ``d_theta_max`` rad). Through the wall: ``n_e``
    uniform quadratic elements in the envelope; the capsule is graded from ``h_radial``
    (default ``h_near``) at its outer surface inward by ``radial_grading`` (or ``n_c``
    uniform elements). Interface nodes are shared (perfect bonding). ``t_c = 0`` meshes no
    capsule. The envelope's inner face carries the turgor ('pressure' edges).

    Support (the cell's adhesion on the substrate):

    - ``'bottom'`` (default): every node of the capsule (and the envelope's outer face) with
      ``theta >= pi - support_angle`` is fixed: the cell is held over a bottom patch of
      half-angle ``support_angle`` (30 deg), the capsule there glued to the substrate and not
      deforming (a distributed support far from the apex; the soft bottom gel is not left to
      take the tip load). With ``t_c = 0`` the envelope's outer face there is fixed.
    - ``'equator'``: the upper hemisphere only, ``u_z = 0`` on the plane ``z = 0``
      (``sym_z``): a cell squeezed symmetrically between two tips, so the apex response is the
      local shell response with no support compliance (verification against shell formulas).
    """
    if not (R > 0 and t_e > 0 and t_e < R and t_c >= 0):
        raise ParameterError(f"sphere_mesh needs R > t_e > 0 and t_c >= 0 "
                             f"(got R={R:g}, t_e={t_e:g}, t_c={t_c:g})")
    if support not in ("bottom", "equator"):
        raise ParameterError(f"unknown support {support!r}; use 'bottom' or 'equator'")
    r_out = R + t_c
    theta_end = math.pi if support == "bottom" else 0.5 * math.pi
    h_far = min(h_far, d_theta_max * r_out)
    if support == "bottom":
        if not 0 < support_angle < 0.5 * math.pi:
            raise ParameterError("support_angle must lie in (0, 90) deg")
        theta_s = math.pi - support_angle
        th1 = graded_points(theta_s * r_out, h_near, ratio=grading, h_max=h_far,
                            uniform=near_arc) / r_out
        n2 = max(1, int(math.ceil(support_angle * r_out / h_far)))
        th = np.concatenate([th1, np.linspace(theta_s, math.pi, n2 + 1)[1:]])
    else:
        theta_s = None
        th = graded_points(theta_end * r_out, h_near, ratio=grading, h_max=h_far,
                           uniform=near_arc) / r_out
    th[0], th[-1] = 0.0, theta_end
    rho_e = np.linspace(R - t_e, R, n_e + 1)
    if t_c > 0:
        if n_c:
            rho_c = np.linspace(R, r_out, int(n_c) + 1)
        else:
            rho_c = r_out - graded_points(t_c, h_radial or h_near, ratio=radial_grading,
                                          h_max=h_far)[::-1]
            rho_c[0] = R
        rho = np.concatenate([rho_e, rho_c[1:]])
    else:
        rho = rho_e
    n_env = n_e
    tt, pp = _quadratic_line(th), _quadratic_line(rho)
    n1, n2 = len(th) - 1, len(rho) - 1
    T, P = np.meshgrid(tt, pp, indexing="xy")
    r = P * np.sin(T)
    z = P * np.cos(T)
    r[:, 0] = 0.0
    if support == "bottom":
        r[:, -1] = 0.0
    else:
        z[:, -1] = 0.0
    nodes = np.stack([r.ravel(), z.ravel()], axis=1)
    elems = _grid_elements(n1, n2)
    mat = np.repeat(np.where(np.arange(n2) < n_env, MAT_ENVELOPE, MAT_CAPSULE), n1).astype(np.int32)
    w = 2 * n1 + 1
    ids = np.arange(nodes.shape[0]).reshape(2 * n2 + 1, w)
    axis = ids[:, 0] if support == "equator" else np.concatenate([ids[:, 0], ids[:, -1]])
    outer, inner = ids[-1], ids[0]
    contact = np.stack([outer[0:-1:2], outer[1::2], outer[2::2]], axis=1)
    pressure = np.stack([inner[0:-1:2], inner[1::2], inner[2::2]], axis=1)
    interface = np.zeros((0, 3), np.int64)
    if t_c > 0:
        row = ids[2 * n_env]
        interface = np.stack([row[0:-1:2], row[1::2], row[2::2]], axis=1)
    if support == "bottom":
        jfix = 2 * n_env                               # the envelope's outer face and up
        cols = np.nonzero(tt >= theta_s - 1e-12)[0]
        bottom = ids[jfix:, :][:, cols].ravel()
        sym = np.zeros(0, np.int64)
    else:
        bottom = np.zeros(0, np.int64)
        sym = ids[:, -1]
    meta = {"geometry": "sphere", "R": float(R), "t_e": float(t_e), "t_c": float(t_c),
            "support": support, "h_near": float(h_near), "z_top": float(r_out),
            "support_angle": float(support_angle) if support == "bottom" else 0.0,
            "n_e": int(n_e)}
    return Mesh(nodes, elems, mat,
                node_sets={"axis": np.sort(axis), "bottom": np.sort(bottom), "sym_z": sym,
                           "apex": np.array([outer[0]])},
                edge_sets={"contact": contact, "pressure": pressure, "interface": interface},
                meta=meta)


def sphere_volumes(R: float, t_e: float, t_c: float, support: str = "bottom") -> dict:
    """Analytic volumes of the envelope and capsule shells (m^3), for the mesh checks."""
    f = 1.0 if support == "bottom" else 0.5
    k = 4.0 / 3.0 * math.pi * f
    return {"envelope": k * (R ** 3 - (R - t_e) ** 3),
            "capsule": k * ((R + t_c) ** 3 - R ** 3),
            "cavity": k * (R - t_e) ** 3}
