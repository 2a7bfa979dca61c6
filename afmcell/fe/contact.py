"""Rigid frictionless sphere-capped cone against the capsule surface (augmented Lagrangian).

Geometry: a spherical cap of radius ``R_t`` meeting a cone of *half*-angle ``alpha``
tangentially at ``r_b = R_t cos(alpha)``; apex on the axis at height ``z_apex``, the tip
moving in ``-z``. The gap of a surface point is its exact signed distance to this C1
profile in the (r, z) half-plane (kernels.tip_distance).

Formulation: one augmented-Lagrangian pressure per surface *corner* node, ``t_s = max(0,
lambda_s + eps_s g_s)``, acting on a *weighted* penetration ``g_s = -(1/A_s) int W_s d dA0``
integrated over the quadratic 'contact' edges with 6 Gauss points each (``W_s`` the linear hat
of corner ``s`` over its edges: a linear contact pressure on the quadratic surface, the stable
pairing). Measured history (Table 1 CaCl2 capsule, rigid base, 4 nm surface elements): a penalty
at every edge Gauss point (6 constraints per 2 nodes) over-constrained the surface, the pressure
oscillated between Gauss points and Newton stalled at 0.44 t_c; a pressure at every node
(weights 'hat') went to 0.65 t_c and then showed a corner/mid-node pressure checkerboard with
a negative eigenvalue; see docs/fe_solver.md for the corner-only result. The multipliers are updated (Uzawa) after each converged Newton solve, which
removes the penalty's bias. The penalty ``eps`` of each edge **follows
the current stiffness**: before every increment it is set to ``beta`` times the diagonal of
the current material tangent of the edge's nodes over the edge's area (fe_notes.md: a
penalty scaled by the undeformed gel became far too soft once the gel under the tip
compacted, and let the surface slide into the cap). The energy is exact for fixed
``lambda, eps``, so Newton's line search works on the total potential.

Two additions take the indentation through the capsule (docs/fe_stage3.md):

- **Axis point constraint.** The axis node gets its own AL constraint, ``z_apex - z >= 0``. Its
  weighted gap loses its weight at ``r = 0``, and at the old stall it sat 2.9 nm inside the cap.
- **Film contact.** A second :class:`Contact`, built on the 'interface' edges (the capsule's
  bonded face) and on :func:`film_tip` (the tip offset by ``h``), lets the tip bear on the
  envelope through a capsule film of thickness ``h``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from . import kernels as K
from .assembly import edge_map, group_map


@dataclass(frozen=True)
class Tip:
    """Rigid sphere-capped cone: apex radius ``R_t`` [m], cone half-angle ``half_angle`` [rad]."""

    R_t: float = 20e-9
    half_angle: float = math.radians(15.0)

    def __post_init__(self):
        if not (self.R_t > 0 and 0 < self.half_angle < math.pi / 2):
            raise ParameterError("tip needs R_t > 0 and 0 < half_angle < 90 deg "
                                 "(the HALF-angle of the cone)")

    @property
    def r_b(self) -> float:
        """Radius where the cap meets the cone."""
        return self.R_t * math.cos(self.half_angle)

    def height(self, r):
        """Height of the tip surface above its apex at radius ``r`` (numpy)."""
        r = np.abs(np.asarray(r, dtype=float))
        a = self.half_angle
        cap = self.R_t - np.sqrt(np.maximum(self.R_t ** 2 - r ** 2, 0.0))
        zb = self.R_t * (1.0 - math.sin(a))
        cone = zb + (r - self.r_b) / math.tan(a)
        return np.where(r <= self.r_b, cap, cone)

    def distance(self, r, z, z_apex):
        """Signed distance (positive outside the tip) and unit normal, scalar (kernel)."""
        d, nr, nz, _ = K.tip_distance(float(r), float(z), float(z_apex), self.R_t,
                                      math.sin(self.half_angle), math.cos(self.half_angle))
        return d, (nr, nz)

    def describe(self) -> dict:
        return {"R_t": self.R_t, "half_angle_deg": math.degrees(self.half_angle),
                "angle_convention": "half-angle (axis to flank)"}


def contact_groups(edges: np.ndarray):
    """Surface nodes of a chain of 'contact' edges and the node groups of their weighted gaps.

    Returns ``(snodes (ns,), sidx (k, 3), gnodes (ns, 5), gpos (k, 3, 3))``: the surface
    nodes in chain order, the surface index of each edge node, the nodes of the (one or two)
    edges around each surface node (-1 padded) and the slot of edge node ``b`` in the group of
    edge node ``a``.
    """
    E = np.asarray(edges, dtype=np.int64).reshape(-1, 3)
    k = E.shape[0]
    if k > 1 and not np.array_equal(E[1:, 0], E[:-1, 2]):
        raise ParameterError("'contact' edges must form a chain ordered from the axis outward")
    snodes = np.concatenate([E[:, :2].ravel(), E[-1:, 2]])
    ns = snodes.size
    sidx = np.stack([2 * np.arange(k), 2 * np.arange(k) + 1, 2 * np.arange(k) + 2], axis=1)
    gnodes = -np.ones((ns, 5), dtype=np.int64)
    for e in range(k):
        gnodes[2 * e + 1, :3] = E[e]
    gnodes[0, :3] = E[0]
    for e in range(1, k):
        gnodes[2 * e] = [E[e - 1, 0], E[e - 1, 1], E[e, 0], E[e, 1], E[e, 2]]
    gnodes[2 * k, :3] = E[k - 1]
    gpos = np.zeros((k, 3, 3), dtype=np.int64)
    for e in range(k):
        for a in range(3):
            grp = list(gnodes[sidx[e, a]])
            for b in range(3):
                gpos[e, a, b] = grp.index(E[e, b])
    return snodes, sidx.astype(np.int64), gnodes, gpos


class Contact:
    """Contact of the rigid tip with the 'contact' edges of a mesh (weighted nodal gaps).

    Build the assembler with ``extra_groups=[contact_groups(edges)[2]]`` (:func:`make`).
    """

    def __init__(self, assembler, tip: Tip, *, beta: float = 100.0, weights: str = "hat",
                 r0: float = 0.0, edge_set: str = "contact"):
        self.asm = assembler
        self.tip = tip
        self.edges = np.ascontiguousarray(assembler.mesh.edge_sets[edge_set], dtype=np.int64)
        if self.edges.shape[0] == 0:
            raise ParameterError(f"the mesh has no {edge_set!r} edges")
        self.snodes, self.sidx, self.gnodes, self.gpos = contact_groups(self.edges)
        self.emap = edge_map(assembler.pattern, self.edges)
        self.gmap = group_map(assembler.pattern, self.gnodes)
        q = assembler.quad
        self.eN, self.edN, self.ew = q.eN, q.edN, q.ew
        if weights == "corner":     # linear pressure between corner nodes (stable pair)
            xi = self.edN[:, 2] - 0.5  # edN[:, 2] = xi + 1/2
            self.eW = np.ascontiguousarray(np.stack([0.5 * (1 - xi), 0 * xi, 0.5 * (1 + xi)], 1))
        elif weights == "hat":      # one pressure per node, hats on the half-edges
            self.eW = q.eW
        else:
            raise ParameterError(f"unknown contact weights {weights!r} (corner, hat)")
        self.weights = weights
        ns = self.snodes.size
        self.lam = np.zeros(ns)
        self.pres = np.zeros(ns)
        self.gap = np.zeros(ns)
        self._G = np.zeros(ns)
        self._dG = np.zeros((ns, 10))
        self.beta = float(beta)
        self.kscale = 1.0           # scale of the cap-curvature tangent term (1 = exact)
        self.r0 = float(r0)         # gap weight 2 pi (R + r0) dS (0: the reference area)
        X = assembler.X
        # reference weight A_s = int W_s dA0 of each surface node
        xg = np.einsum("ga,ka->kg", self.eN, X[self.edges, 0])
        tr = np.einsum("ga,ka->kg", self.edN, X[self.edges, 0])
        tz = np.einsum("ga,ka->kg", self.edN, X[self.edges, 1])
        dA = 2 * np.pi * (xg + self.r0) * np.hypot(tr, tz) * self.ew
        area = np.zeros(ns)
        np.add.at(area, self.sidx, np.einsum("kg,ga->ka", dA, self.eW))
        is_corner = np.zeros(ns, dtype=bool)
        is_corner[0::2] = True
        if np.any(area[is_corner] <= 0):
            raise ParameterError("a contact node has zero reference area")
        area = np.where(area > 0, area, 1.0)  # mid nodes carry no pressure with corner weights
        self.area = area
        self.eps = np.ones(ns)
        self.z_apex = np.inf
        self._sa, self._ca = math.sin(tip.half_angle), math.cos(tip.half_angle)
        # the axis node: a point constraint (its weighted gap has almost no weight at r = 0,
        # and a curved gel surface can bulge into the cap between the edge's Gauss points)
        n0 = int(self.snodes[0])
        self.axis_node = n0 if abs(float(X[n0, 0])) < 1e-12 * max(1.0, float(np.abs(X).max())) \
            else -1
        self.axis_lam = 0.0
        self.axis_eps = 0.0
        self.axis_t = 0.0
        self.axis_gap = 0.0
        self.last_force = 0.0

    def set_penalty(self, diag: np.ndarray) -> None:
        """``eps_s = beta * max(K_rr, K_zz)_s / A_s`` from the current tangent diagonal."""
        k = np.maximum(np.abs(diag[2 * self.snodes]), np.abs(diag[2 * self.snodes + 1]))
        eps = self.beta * k / self.area
        eps = np.where(eps > 0, eps, eps[eps > 0].max() if np.any(eps > 0) else 1.0)
        self.eps = np.ascontiguousarray(eps)
        if self.axis_node >= 0:
            kz = abs(float(diag[2 * self.axis_node + 1]))
            self.axis_eps = self.beta * (kz if kz > 0 else float(k.max()))

    def __call__(self, u, R, data, mode):
        """Add the contact energy/residual/tangent; return (energy, force on the tip)."""
        e, fz, nact = K.contact_kernel(
            self.asm.X, u, self.edges, self.eN, self.edN, self.ew, self.eW, self.sidx,
            self.gpos, self.gnodes, self.area, self.z_apex, self.tip.R_t, self._sa, self._ca,
            self.lam, self.eps, self.gmap, self.emap, R, data, mode, self.pres, self.gap,
            self._G, self._dG, self.kscale, self.r0)
        self.n_active = int(nact)
        if self.axis_node >= 0:
            e_ax, f_ax = self._axis_term(u, R, data, mode)
            e += e_ax
            fz += f_ax
        self.last_force = float(fz)
        return e, fz

    def _axis_term(self, u, R, data, mode):
        """AL point constraint of the axis node: gap ``z_apex - z >= 0`` (the tip's normal is
        -z on the axis), force ``t = max(0, lam - eps g)``, energy ``(t^2 - lam^2) / (2 eps)``."""
        a = self.axis_node
        z = float(self.asm.X[a, 1] + u[2 * a + 1])
        g = self.z_apex - z
        eps, lam = self.axis_eps, self.axis_lam
        self.axis_gap = g
        t = lam - eps * g
        if t <= 0.0 or eps <= 0.0:
            self.axis_t = 0.0
            return (-lam * lam / (2.0 * eps) if eps > 0 else 0.0), 0.0
        self.axis_t = t
        if mode >= 1:
            R[2 * a + 1] += t
        if mode >= 2:
            data[self.asm.pattern.diag[2 * a + 1]] += eps
        return (t * t - lam * lam) / (2.0 * eps), t

    def state(self):
        """The multipliers (to restore after a failed increment)."""
        return self.lam.copy(), self.axis_lam

    def restore(self, state) -> None:
        self.lam[:], self.axis_lam = state[0], state[1]

    def update_multipliers(self) -> None:
        """Uzawa step: lambda <- max(0, lambda + eps g), from the last evaluation."""
        self.lam[:] = self.pres
        self.axis_lam = self.axis_t

    def contact_radius(self, u) -> float:
        """Largest current radius of an active surface node (0 if none) [m]."""
        act = self.pres > 0
        if not act.any():
            return 0.0
        n = self.snodes[act]
        return float((self.asm.X[n, 0] + u[2 * n]).max())

    def max_penetration(self) -> float:
        act = self.pres > 0
        pen = float(max(0.0, -self.gap[act].min())) if act.any() else 0.0
        if self.axis_t > 0:
            pen = max(pen, -self.axis_gap)
        return pen


def film_tip(tip: Tip, h: float) -> Tip:
    """The tip's outward offset surface at distance ``h`` (a sphere-capped cone of radius
    ``R_t + h``, same half-angle, apex ``h`` lower): the face on which the envelope meets the
    tip through a capsule film of thickness ``h``. Exact: offsetting a C1 cap-and-cone profile
    offsets the cap to a concentric sphere and the flank to a parallel line."""
    if not h > 0:
        raise ParameterError("the capsule film thickness must be positive")
    return Tip(R_t=tip.R_t + h, half_angle=tip.half_angle)
