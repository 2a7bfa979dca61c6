"""Material registry of the FE model: which constitutive law each material id uses.

- Envelope / any elastic part: **compressible neo-Hookean**,
  ``W = mu/2 (I1 - 3 - 2 ln J) + lambda/2 (ln J)^2`` with the Lame constants of ``E, nu``
  (so its small-strain limit is Hooke's law, Eq. 19, with the same ``E, nu``; it stays
  objective under finite rotation and never lets an element invert at finite energy,
  which St Venant-Kirchhoff does not guarantee in compression).
- Capsule: the charged polyelectrolyte gel of theory.md §2.4 in its free-swollen reference
  (stress-free at ``F' = I``), energy ``lambda0^-3 w_hat(lambda0 F')`` incl. the ionic potential.
  ``lambda0`` comes from Eq. (24) (:func:`afmcell.physics.gel.free_swelling`).

A :class:`MaterialTable` maps material ids to ``(code, props)`` arrays for the numba kernel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..physics import gel as _gel
from . import kernels as K

NPROPS = 8


@dataclass(frozen=True)
class NeoHookean:
    """Compressible neo-Hookean with small-strain Young's modulus ``E`` [Pa], Poisson ``nu``."""

    E: float
    nu: float = 0.3

    def __post_init__(self):
        if not (self.E > 0 and -1.0 < self.nu < 0.5):
            raise ParameterError(f"elastic material needs E > 0 and -1 < nu < 0.5, got "
                                 f"E={self.E!r}, nu={self.nu!r}")

    @property
    def lame(self) -> tuple[float, float]:
        mu = self.E / (2.0 * (1.0 + self.nu))
        lam = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        return lam, mu

    code = K.MAT_NEOHOOKE

    def props(self) -> np.ndarray:
        return np.array(self.lame, dtype=np.float64)

    @property
    def shear_modulus(self) -> float:
        return self.lame[1]

    def describe(self) -> dict:
        return {"law": "compressible neo-Hookean", "E": self.E, "nu": self.nu}


@dataclass(frozen=True)
class Gel:
    """Capsule gel (theory.md §2.4) about its free-swollen state in a bath of ``c0`` [m^-3]."""

    c0: float
    params: _gel.GelParams = field(default_factory=_gel.GelParams)

    @property
    def lambda0(self) -> float:
        return float(np.ravel(_gel.free_swelling(self.c0, self.params).lambda0)[0])

    code = K.MAT_GEL   # Section 1's gel_axi (tested against physics.gel_numpy)

    def props(self) -> np.ndarray:
        """Section 1's prm [n, chi, a, c0 v_w, lambda0, kT/v_w] and W(I) (energy zero at F' = I)."""
        g = self.params
        prm = np.array([g.n, g.chi, g.a, self.c0 * g.v_w, self.lambda0, g.p_scale, 0.0],
                       dtype=np.float64)
        W0, _, st = K.gel_axi(prm, 1.0, 0.0, 0.0, 1.0, 1.0, np.zeros(4), np.zeros((4, 4)))
        if st != 0:
            raise ParameterError(f"gel kernel fails in the free-swollen state (status {st})")
        prm[6] = W0
        return prm

    @property
    def shear_modulus(self) -> float:
        """Small-strain shear modulus about the swollen state, ``G = N kT / lambda0`` [Pa]."""
        return self.params.N * self.params.kT / self.lambda0

    def describe(self) -> dict:
        return {"law": "charged gel (theory.md 2.4), free-swollen reference", "c0": self.c0,
                "lambda0": self.lambda0, **self.params.as_dict()}


class MaterialTable:
    """Material id -> law. ``table[0] = NeoHookean(...)``, ``table[1] = Gel(...)``."""

    def __init__(self, laws: dict | None = None):
        self.laws: dict[int, object] = dict(laws or {})

    def __setitem__(self, mid: int, law) -> None:
        self.laws[int(mid)] = law

    def __getitem__(self, mid: int):
        return self.laws[int(mid)]

    def arrays(self, n_ids: int, used=None) -> tuple[np.ndarray, np.ndarray]:
        """(code (n_ids,), props (n_ids, NPROPS)) for the kernels; every used id must be defined."""
        used = set(range(n_ids)) if used is None else {int(i) for i in used}
        code = np.zeros(n_ids, dtype=np.int64)
        props = np.zeros((n_ids, NPROPS), dtype=np.float64)
        for mid in range(n_ids):
            if mid not in self.laws:
                if mid not in used:
                    continue
                raise ParameterError(f"mesh uses material id {mid} but no law is defined for it")
            law = self.laws[mid]
            p = law.props()
            code[mid] = law.code
            props[mid, :p.size] = p
        return code, props

    def describe(self) -> dict:
        return {str(k): v.describe() for k, v in sorted(self.laws.items())}
