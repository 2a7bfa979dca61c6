"""The Stage II/III fit's box: the fitted cell parameters, their default ranges and the
fit's coordinates in them (``q`` in [0, 1] over ``log10`` or linear ``t``). Split from
:mod:`afmcell.fitting.stage23` in session 15."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError
from ..params import PARAMS

NAMES = ("t_c", "N", "p", "E_e")
#: default box (issue 6): ``p`` in log from 1 kPa (a log axis cannot hold 0); ``N`` from 1e22
#: to 1e27 m^-3, the capsule table's range (docs/inversion.md: at 1e21 in Milli-Q the FE runs
#: stop). Above about 1e25 a thick capsule stiffens the wall and the composition is validated
#: only up to a stiffening K_II of 3 (_stage23_fit.K_II_VALID: a fit beyond is not reported)
DEFAULT_BOX = {"t_c": (50e-9, 600e-9, "lin"), "N": (1e22, 1e27, "log"),
               "p": (1e3, 5e5, "log"), "E_e": (5e6, 5e8, "log")}


@dataclass(frozen=True)
class _Coord:
    name: str
    lo: float
    hi: float
    scale: str

    def t(self, v):
        return math.log10(v) if self.scale == "log" else float(v)

    def x(self, q):
        tl, th = self.t(self.lo), self.t(self.hi)
        t = tl + q * (th - tl)
        return 10.0 ** t if self.scale == "log" else t

    def q(self, v):
        tl, th = self.t(self.lo), self.t(self.hi)
        return (self.t(v) - tl) / (th - tl)

    @property
    def span(self):                    # d t / d q
        return self.t(self.hi) - self.t(self.lo)

    def at_bound(self, v) -> bool:
        return at_bound(v, self.lo, self.hi, self.scale)


def _coords(box, fix, priors):
    for what, given in (("fix", fix), ("priors", priors), ("box", box)):
        unknown = sorted(set(given or {}) - set(NAMES))
        if unknown:
            raise ParameterError(f"{what}: {', '.join(unknown)} not fitted in Stages II/III "
                                 f"({', '.join(NAMES)}); pass the cell radius and other known "
                                 "values through other_params")
    box = {**DEFAULT_BOX, **(box or {})}
    coords, fixed = {}, {}
    for n in NAMES:
        lo, hi, scale = box[n]
        if n in (fix or {}):
            v = float(fix[n])
            PARAMS[n].check(v)
            if not (lo <= v <= hi):
                raise ParameterError(f"fixed {n} = {v:g} {PARAMS[n].unit} is outside the model's "
                                     f"box [{lo:g}, {hi:g}] {PARAMS[n].unit}")
            fixed[n] = v
            continue
        if n in (priors or {}):
            plo, phi = map(float, priors[n])
            if not (lo <= plo < phi <= hi):
                raise ParameterError(f"prior range of {n} [{plo:g}, {phi:g}] must lie inside "
                                     f"the box [{lo:g}, {hi:g}]")
            lo, hi = plo, phi
        coords[n] = _Coord(n, lo, hi, scale)
    return coords, fixed


def at_bound(v: float, lo: float, hi: float, scale: str, tol: float = 1e-3) -> bool:
    """Whether ``v`` lies within ``tol`` of the box ``[lo, hi]``'s ends (as a fraction of the
    box, in log for a ``"log"`` axis): the data push the parameter outside the model's range."""
    rel = (math.log(v / lo) / math.log(hi / lo) if scale == "log" else (v - lo) / (hi - lo))
    return rel < tol or rel > 1 - tol
