"""Newton's method with a backtracking line search on the total potential.

The caller supplies ``evaluate(u, mode) -> Evaluation`` (energy, residual, tangent data,
status, minimum J, contact force). A trial state past the J barrier (inverted element, or a gel
past its dry state) has infinite energy and is a failed line-search trial, not a failure.
Convergence is measured per dof against ``rtol * max(|F_contact|, f_ref) + atol`` (the
contact force, with an absolute floor far below 1 pN; fe_notes.md: a residual relative to the
total external load would allow pN errors), plus an optional per-dof scale of other loads.

Optional chord (modified Newton) steps, ``NewtonOptions(chord=k)``: an iteration first tries
the last factorisation of ``factorize`` (if it has one on the same sparsity pattern, e.g. from
the previous Newton solve of the same increment, before the contact multipliers were
updated) with the current residual. The full step is taken if the trial state is valid and
its residual is at most ``chord_rate`` times the current one (a stronger test than the line
search's own residual test); otherwise the iteration factorises afresh as usual. At most
``k`` chord steps follow one factorisation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError


@dataclass
class Evaluation:
    energy: float
    R: np.ndarray | None
    data: np.ndarray | None
    status: int
    jmin: float
    force: float = 0.0
    bad_element: int = -1


@dataclass
class NewtonStatus:
    converged: bool
    iterations: int
    residual: float
    tolerance: float
    reason: str = ""
    line_search_cuts: int = 0
    roundoff: bool = False
    history: list = field(default_factory=list)
    factorisations: int = 0     # fresh factorisations (the rest were chord steps)
    chord_steps: int = 0        # accepted chord steps (counted in ``iterations``)
    chord_rejected: int = 0     # chord trials that fell back to a fresh factorisation


@dataclass
class NewtonOptions:
    rtol: float = 1e-6          # relative to the contact force
    atol: float = 1e-16         # N, absolute floor (1e-4 pN; 1e-17 took 2.2x the Newton
    #                             iterations for force changes <= 8e-5 relative: fe_stage3.md)
    f_ref: float = 0.0          # N, lower bound of the force scale
    maxit: int = 25
    ls_max: int = 12
    armijo: float = 1e-4
    energy_noise: float = 1e-13  # relative round-off level of the total energy
    residual_accept: float = 0.5  # also accept a step that cuts the residual by this factor
    chord: int = 0              # chord steps allowed per factorisation (0: full Newton)
    chord_rate: float = 0.1     # a chord step must cut the residual by this factor
    # stop at once (reason "ascent direction") when the Newton step does not descend
    # (R . du >= 0: the tangent is indefinite there). The line search cannot succeed then
    # except by the residual test; measured (docs/fe_bench.md, session 4), every such call of
    # the default runs failed after its 12 trials, and those trials were 45 % of all
    # evaluations. False: search anyway.
    ascent_abort: bool = True


def _last_factor(factorize, A):
    """The solve of ``factorize``'s most recent factorisation if it is of ``A``'s pattern."""
    last = getattr(factorize, "last_solve_for", None)
    return last(A) if last is not None else None


def newton(evaluate, u, constraints, factorize, *, opts: NewtonOptions = NewtonOptions(),
           matrix=None, ext_scale=None, timings=None, ev=None, near=None):
    """Solve ``R(u) = 0`` from ``u`` (modified in place on success). Returns (u, ev, status).

    ``ev`` may be a precomputed mode-2 evaluation at ``u``. ``ext_scale`` (per dof, N) adds
    ``rtol * ext_scale`` to the tolerance of dofs loaded by other forces (turgor).
    ``near(ratio)``, if given, is called with the residual over its tolerance before every
    step (the caller may change the tangent of the following evaluations, e.g. the contact's
    curvature term near convergence) and with ``inf`` at the start.
    Raises nothing: a failure is reported in the status (the driver cuts the step).
    """
    if near is not None:
        near(np.inf)
    ev = evaluate(u, 2) if ev is None else ev
    if ev.status != 0:
        return u, ev, NewtonStatus(False, 0, np.inf, 0.0, reason=f"invalid start (status {ev.status})")
    hist = []
    free = constraints.free_mask
    cuts = 0
    stagn = 0
    prev = np.inf
    n_fac = n_chord = n_rej = 0
    since = opts.chord            # chord steps left with the current factor (cross-call: try)
    it = 0

    def status(conv, n, res, tol_, **kw):
        return NewtonStatus(conv, n, res, tol_, line_search_cuts=cuts, history=hist,
                            factorisations=n_fac, chord_steps=n_chord, chord_rejected=n_rej,
                            **kw)
    A = None
    while it <= opts.maxit:
        constraints.apply(ev.R, ev.data)
        tol = opts.rtol * max(abs(ev.force), opts.f_ref) + opts.atol
        if ext_scale is not None:
            viol = np.abs(ev.R) / (tol + opts.rtol * ext_scale)
            rn = float(np.max(np.abs(ev.R)))
            ok = float(viol.max()) <= 1.0
        else:
            rn = float(np.max(np.abs(ev.R)))
            ok = rn <= tol
        hist.append(rn)
        if ok:
            return u, ev, status(True, it, rn, tol)
        if near is not None:
            near(float(viol.max()) if ext_scale is not None else rn / tol)
        if it == opts.maxit:
            break
        if ev.data is not None:
            A = matrix(ev.data)
        if 0 < since:
            chord = _chord_step(evaluate, u, ev, A, constraints, factorize, opts, rn, timings)
            if chord is not None:
                u, ev = chord
                n_chord += 1
                since -= 1
                prev = rn
                it += 1
                continue
            n_rej += 1
        if ev.data is None:                 # after a chord step: the tangent is needed now
            ev = evaluate(u, 2)
            constraints.apply(ev.R, ev.data)
            A = matrix(ev.data)
        t0 = time.perf_counter()
        try:
            du = -factorize(A)(ev.R)
        except ConvergenceError as err:
            return u, ev, status(False, it, rn, tol, reason=err.reason)
        n_fac += 1
        since = opts.chord
        if timings is not None:
            timings.factorisation += time.perf_counter() - t0
            timings.other["factorisations"] = timings.other.get("factorisations", 0) + 1
        if not np.all(np.isfinite(du)):
            return u, ev, status(False, it, rn, tol, reason="non-finite step")
        du[constraints.fixed] = 0.0
        slope = float(ev.R @ du)
        if slope >= 0.0 and opts.ascent_abort:
            return u, ev, status(False, it, rn, tol, reason="ascent direction")
        phi0 = ev.energy
        noise = opts.energy_noise * (abs(phi0) + 1e-300)
        s = 1.0
        accepted = None
        for k in range(opts.ls_max):
            trial = evaluate(u + s * du, 2 if s == 1.0 else 1)
            if trial.status == 0:
                dphi = trial.energy - phi0
                if dphi <= opts.armijo * s * min(slope, 0.0) + (noise if slope >= 0 else 0.0):
                    accepted = trial
                    break
                # the contact law has kinks (active set changes): a step that lowers the
                # residual is also accepted, else the line search crawls (fe_notes.md)
                rt = np.abs(trial.R[free])
                if opts.residual_accept and float(rt.max()) < opts.residual_accept * rn:
                    accepted = trial
                    break
                if abs(dphi) <= noise:      # energy at round-off: use the directional derivative
                    dsl = float(trial.R @ du)
                    if abs(dsl) < 0.9 * abs(slope):
                        accepted = trial
                        break
                # quadratic model of phi along du
                den = 2.0 * (dphi - slope * s)
                s_new = -slope * s * s / den if den > 0 and slope < 0 else 0.5 * s
                s = min(max(s_new, 0.1 * s), 0.5 * s)
            else:
                s *= 0.5
            cuts += 1
        if accepted is None:
            return u, ev, status(False, it, rn, tol, reason="line search failed")
        u = u + s * du
        ev = accepted if accepted.data is not None else evaluate(u, 2)
        # round-off floor: the step no longer changes the state and the residual stalls
        if rn >= 0.5 * prev and np.max(np.abs(s * du)) <= 1e-12 * (np.max(np.abs(u)) + 1e-30):
            stagn += 1
            if stagn >= 2:
                constraints.apply(ev.R, ev.data)
                rn2 = float(np.max(np.abs(ev.R)))
                return u, ev, status(rn2 <= 1e3 * tol, it + 1, rn2, tol,
                                     reason="round-off floor", roundoff=True)
        prev = rn
        it += 1
    return u, ev, status(False, opts.maxit, hist[-1], tol, reason="max iterations")


def _chord_step(evaluate, u, ev, A, constraints, factorize, opts, rn, timings):
    """Try one full step with the last factorisation: (u, ev) if accepted, else None."""
    t0 = time.perf_counter()
    solve = _last_factor(factorize, A)
    if solve is None:
        return None
    try:
        du = -solve(ev.R)
    except (ConvergenceError, RuntimeError):
        return None
    finally:
        if timings is not None:
            timings.factorisation += time.perf_counter() - t0
    if not np.all(np.isfinite(du)):
        return None
    du[constraints.fixed] = 0.0
    un = u + du
    trial = evaluate(un, 1)
    if trial.status != 0:
        return None
    constraints.apply(trial.R)
    if float(np.max(np.abs(trial.R))) > opts.chord_rate * rn:
        return None
    return un, trial
