"""The indentation driver: turgor step, then the rigid tip pushed in, position controlled.

``indent(mesh, materials, tip, depths, ...)`` returns an :class:`IndentResult`: the force on the
tip at each requested depth (depth measured from first contact with the post-turgor capsule
surface on the axis), increments, Newton iterations, minimum J, timings split into assembly,
factorisation, contact and overhead, and a status. Steps adapt (x1.5 after quick convergence,
x0.5 on failure); the contact penalty follows the current tangent before every increment and
the augmented-Lagrangian multipliers are updated until the force settles. An optional
eigenvalue check (smallest eigenvalues of the constrained tangent, shift-invert) watches for a
real instability (crease) along the path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import ConvergenceError, ParameterError
from .assembly import Assembled, Assembler, Constraints
from .contact import Contact, Tip
from .linsolve import get_solver
from .newton import Evaluation, NewtonOptions, newton


@dataclass
class IndentOptions:
    beta: float = 100.0            # contact penalty / current stiffness
    al_tol: float = 1e-6           # relative change of the force that ends the Uzawa updates
    al_max: int = 6
    # between the output depths: one multiplier update per increment, carried into the next
    # increment without re-solving (the Uzawa loop to al_tol runs at every output depth)
    al_lag: bool = False
    first_step: float | None = None  # m; default a quarter of the surface element size
    max_step: float | None = None    # m; default 4 surface elements
    min_step: float = 1e-13          # m
    grow: float = 1.5
    cut: float = 0.5
    quick: int = 5                   # Newton iterations counted as quick convergence
    max_increments: int = 5000
    pressure_steps: int = 4
    solver: str = "auto"
    eig_every: int = 0               # 0: no eigenvalue check; k: every k-th increment
    eig_k: int = 4
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    progress: object = None          # callable(depth, force) or None
    wall_limit: float = float("inf")  # s: stop with status 'wall-time limit' and the partial curve
    measure_ratio: bool = True       # time one bare factorisation of the last matrix at the end
    raise_on_failure: bool = False   # raise errors.ConvergenceError (reason, depth) on a stop
    # rezoning (fe/rezone.py), off by default: every ``rezone_every`` m of depth and/or when the
    # step has been cut below ``rezone_stall`` x the surface element size
    rezone_every: float = 0.0
    rezone_stall: float = 0.0
    rezone_max: int = 50
    rezone: object = None            # rezone.RezoneOptions or None (defaults)
    curvature_tangent: float = 1.0   # scale of the contact's cap-curvature tangent term
    # the exact curvature term (scale 1) once the residual is below this many tolerances
    # (0: never): quadratic instead of linear convergence in the last iterations
    exact_tangent_below: float = 0.0
    contact_r0: float = 0.0          # m; gap weights 2 pi (R + r0) dS (0: reference area)
    # m; > 0: the tip also meets the capsule's bonded face ('interface' edges: the envelope, or
    # the rigid base) through a squeezed capsule film of this thickness (0: off)
    film: float = 0.0
    axis_point: bool = True          # point constraint of the capsule's axis node on the tip


@dataclass
class IndentResult:
    depths: np.ndarray               # m, requested depths reached
    forces: np.ndarray               # N, force on the tip at those depths
    status: str                      # "ok" or the reason of the stop
    depth_reached: float
    increments: int
    newton_iterations: int
    failed_increments: int
    min_J: float
    timings: dict
    path: dict                       # per converged increment: depth, force, iters, min J, ...
    eigen: list                      # (depth, smallest eigenvalues, ratio to the next)
    surface_height: float            # z of the capsule surface on the axis after turgor
    dofs: int
    elements: int
    u: np.ndarray | None = None
    warnings: list = field(default_factory=list)
    problem: object = None           # the Problem (contact multipliers etc.), if keep_u
    mesh: object = None              # the final mesh (a rezoned one if rezoning ran)
    rezones: list = field(default_factory=list)  # (depth, force before, force after, info)
    counts: dict = field(default_factory=dict)   # element-kernel calls by mode, factorisations

    @property
    def converged(self) -> bool:
        return self.status == "ok"

    def summary(self) -> dict:
        return {"status": self.status, "depth_reached": self.depth_reached,
                "increments": self.increments, "newton_iterations": self.newton_iterations,
                "failed_increments": self.failed_increments, "min_J": self.min_J,
                "dofs": self.dofs, "elements": self.elements, "timings": self.timings,
                "warnings": self.warnings}


class Problem:
    """Elements + extra terms + contact of one mesh; ``evaluate(u, mode)`` for Newton."""

    def __init__(self, mesh, materials, tip: Tip, *, pressure: float = 0.0, beta: float = 100.0,
                 kscale: float = 1.0, r0: float = 0.0, film: float = 0.0,
                 axis_point: bool = True):
        from .contact import contact_groups, film_tip
        groups = [contact_groups(mesh.edge_sets["contact"])[2]]
        iface = mesh.edge_sets.get("interface", np.zeros((0, 3), np.int64))
        use_film = film > 0 and iface.shape[0] > 0
        if use_film:
            groups.append(contact_groups(iface)[2])
        self.asm = Assembler(mesh, materials, extra_groups=groups)
        self.contact = Contact(self.asm, tip, beta=beta, r0=r0)
        self.contact.kscale = float(kscale)
        if not axis_point:
            self.contact.axis_node = -1
        self.film = None                 # tip against the bonded face through the film
        self.film_h = float(film)
        self.film_rigid = False          # the bonded face is the (fixed) rigid base
        if use_film:
            self.film = Contact(self.asm, film_tip(tip, film), beta=beta, edge_set="interface")
            self.film.kscale = float(kscale)
            self.film_rigid = bool(np.all(np.isin(iface.ravel(), mesh.node_sets["bottom"])))
        self.pressure = None
        if pressure and mesh.edge_sets["pressure"].shape[0]:
            from .pressure import FollowerPressure  # H4b (kernels.py section 3)
            self.pressure = FollowerPressure.for_assembler(self.asm, 0.0)
            self.asm.extra_terms.append(self.pressure)
        ns = mesh.node_sets
        fixed = [2 * ns["axis"], 2 * ns["bottom"], 2 * ns["bottom"] + 1]
        if "sym_z" in ns:
            fixed.append(2 * ns["sym_z"] + 1)
        self.cons = Constraints(self.asm.pattern, np.concatenate(fixed))
        self.contact_on = False
        self.t_contact = 0.0
        self._cache = None               # (u, pressure, Assembled) of the last mode-2 assembly

    def _elements(self, u, mode):
        """Element (+ pressure) assembly at ``u``; mode 2 results are kept for one state.

        The driver evaluates the same state several times with the tangent: after every
        multiplier update (the elements do not change, the contact does) and for the next
        increment's penalty (``tangent_diag``). The kept arrays are returned as copies (the
        contact and the constraints add to them in place), so the result is bit-identical.
        """
        p = self.pressure.p if self.pressure is not None else 0.0
        c = self._cache
        def copy(a):
            return Assembled(a.energy, a.R.copy(), a.data.copy(), a.status, a.bad_element,
                             a.jmin)
        if mode == 2 and c is not None and c[1] == p and np.array_equal(c[0], u):
            o = self.asm.timings.other
            o["assemble_cached"] = o.get("assemble_cached", 0) + 1
            return copy(c[2])
        a = self.asm.assemble(u, mode)
        if mode == 2 and a.status == 0:
            self._cache = (u.copy(), p, a)
            return copy(a)
        return a

    def evaluate(self, u, mode):
        a = self._elements(u, mode)
        if a.status != 0:
            return Evaluation(np.inf, a.R, a.data, a.status, np.nan, 0.0, a.bad_element)
        e, f = a.energy, 0.0
        if self.contact_on:
            t0 = time.perf_counter()
            R = a.R if a.R is not None else np.zeros(1)
            D = a.data if a.data is not None else np.zeros(1)
            ec, f = self.contact(u, R, D, mode)
            e += ec
            if self.film is not None and not self.film_rigid:
                ef, ff = self.film(u, R, D, mode)
                e += ef
                f += ff
            self.t_contact += time.perf_counter() - t0
        return Evaluation(e, a.R, a.data, 0, a.jmin, f)

    def contacts(self):
        return [c for c in (self.contact, self.film) if c is not None]

    def set_tip(self, z_apex: float) -> None:
        self.contact.z_apex = z_apex
        if self.film is not None:
            self.film.z_apex = z_apex - self.film_h

    def set_penalty(self, u) -> None:
        diag = self.tangent_diag(u)
        for c in self.contacts():
            c.set_penalty(diag)

    def state(self):
        return [c.state() for c in self.contacts()]

    def restore(self, state) -> None:
        for c, s_ in zip(self.contacts(), state):
            c.restore(s_)

    def update_multipliers(self) -> None:
        for c in self.contacts():
            c.update_multipliers()

    def film_force(self) -> float:
        """Force carried by the tip-face contact through the film (last evaluation) [N]."""
        if self.film is None or self.film_rigid:
            return 0.0
        return float(self.film.last_force)

    def tangent_diag(self, u) -> np.ndarray:
        """Diagonal of the element (+pressure) tangent at ``u``, no contact, no constraints."""
        return self._elements(u, 2).data[self.asm.pattern.diag]


def _add_counts(dst: dict, src: dict, sign: int) -> None:
    for k, v in src.items():
        dst[k] = dst.get(k, 0) + sign * v


def _stall_diagnosis(pb: Problem, u, z_tip: float, d: float) -> str:
    """Why the step fell below its minimum, for the status: the sign of the smallest
    eigenvalue of the tangent at the last converged state (tip back at ``z_tip``). Negative:
    the equilibrium path is unstable there (a crease, or mesh distortion under the tip), and
    no step size continues it. Positive: the solver stalled on a stable state."""
    pb.set_tip(z_tip)
    vals, msg = _state_eigenvalues(pb, u, 2)
    if vals is None:
        return ""
    if not np.isfinite(vals[0]):
        return f"; eigenvalue check at {d:.4g} m failed ({msg})"
    if vals[0] < 0:
        return (f"; the tangent at the last converged state ({d:.4g} m) has a negative "
                f"eigenvalue ({vals[0]:.3g}, scaled): the path is unstable there (a crease, "
                "or mesh distortion under the tip)")
    return (f"; the tangent at the last converged state ({d:.4g} m) is positive definite "
            f"(smallest scaled eigenvalue {vals[0]:.3g}): the solver stalled on a stable state")


def _state_eigenvalues(pb: Problem, u, k: int):
    """Smallest ``k`` eigenvalues of the constrained tangent at ``u`` (None if invalid)."""
    ev = pb.evaluate(u, 2)
    if ev.status != 0:
        return None, ""
    pb.cons.apply(ev.R, ev.data)
    return smallest_eigenvalues(pb, ev, k)


def smallest_eigenvalues(problem: Problem, ev: Evaluation, k: int = 4):
    """Smallest ``k`` eigenvalues of the constrained tangent (free dofs), shift-invert at 0."""
    from scipy.sparse.linalg import eigsh

    A = problem.asm.matrix(ev.data.copy())
    free = problem.cons.free_mask
    A = A[free][:, free]
    d = np.sqrt(np.abs(A.diagonal()))
    d[d == 0] = 1.0
    S = sp.diags(1.0 / d)
    A = (S @ A @ S).tocsc()            # symmetric diagonal scaling: the contrast is 1e6
    try:
        vals = eigsh(A, k=k, sigma=0.0, which="LM", return_eigenvectors=False)
    except Exception as err:  # noqa: BLE001 (ARPACK failure is reported, not raised)
        return np.full(k, np.nan), str(err)
    return np.sort(vals), ""


def indent(mesh, materials, tip: Tip, depths, *, pressure: float = 0.0,
           opts: IndentOptions | None = None, u0=None, keep_u: bool = False) -> IndentResult:
    """Indent ``mesh`` to each depth in ``depths`` [m] (increasing, > 0). See module docstring."""
    opts = opts or IndentOptions()
    t_start = time.perf_counter()
    depths = np.asarray(depths, dtype=float)
    if depths.ndim != 1 or depths.size == 0 or np.any(np.diff(depths) <= 0) or depths[0] <= 0:
        raise ParameterError("depths must be a non-empty increasing list of positive depths")
    def make_problem(m):
        return Problem(m, materials, tip, pressure=pressure, beta=opts.beta,
                       kscale=opts.curvature_tangent, r0=opts.contact_r0, film=opts.film,
                       axis_point=opts.axis_point)

    pb = make_problem(mesh)
    fac = get_solver(opts.solver)
    timings = pb.asm.timings
    nopt = opts.newton
    u = np.zeros(pb.asm.ndof) if u0 is None else np.array(u0, dtype=float)
    iters = 0
    warnings = []

    def near(ratio):
        k = 1.0 if ratio <= opts.exact_tangent_below else opts.curvature_tangent
        for c in pb.contacts():
            c.kscale = k

    def run_newton(u, ev=None):
        return newton(pb.evaluate, u, pb.cons, fac, opts=nopt, matrix=pb.asm.matrix,
                      ext_scale=ext_scale, timings=timings, ev=ev,
                      near=near if opts.exact_tangent_below > 0 else None)

    # --- turgor
    ext_scale = None
    if pb.pressure is not None:
        for k in range(1, opts.pressure_steps + 1):
            pb.pressure.p = pressure * k / opts.pressure_steps
            R = np.zeros(pb.asm.ndof)
            pb.pressure(np.zeros_like(u), R, np.zeros(pb.asm.pattern.nnz), 1)
            ext_scale = np.abs(R)
            u, ev, st = run_newton(u)
            iters += st.iterations
            if not st.converged:
                raise ConvergenceError(f"turgor step {k}/{opts.pressure_steps} did not converge: "
                                       f"{st.reason}", reason=st.reason, depth_reached=0.0)
    apex = mesh.node_sets["apex"]
    if apex.size == 0:
        apex = mesh.edge_sets["contact"][:1, 0]
    a = int(apex[0])
    z_surf = float(mesh.nodes[a, 1] + u[2 * a + 1])
    # --- indentation
    pb.contact_on = True
    pb.set_tip(z_surf)
    edges = mesh.edge_sets["contact"]
    h_surf = float(np.min(np.hypot(*(mesh.nodes[edges[:, 2]] - mesh.nodes[edges[:, 0]]).T)))
    step = opts.first_step or 0.25 * h_surf
    max_step = opts.max_step or 4.0 * h_surf
    d = 0.0
    out_d, out_f = [], []
    path = {k: [] for k in ("depth", "force", "iterations", "al", "min_J", "step", "radius",
                            "penetration", "film_force")}
    z_base = None                    # rigid base under the film: the depth it stops at
    if pb.film is not None and pb.film_rigid:
        z_base = float(mesh.nodes[pb.film.snodes[0], 1])
    eig = []
    rezones = []
    d_rz = 0.0
    t_acc = {"assembly": 0.0, "factorisation": 0.0, "contact": 0.0, "counts": {}}

    def solve_at(ut, evp, dn, lag=False):
        """Newton + Uzawa updates at tip depth ``dn``: (ok, u, ev, status, iterations, k_al).
        ``lag``: one update after the first solve, no re-solve (the next increment's start)."""
        n_it = 0
        f_old = np.inf
        ok = False
        ev = st = None
        for k_al in range(opts.al_max):
            ut, ev, st = run_newton(ut, evp)
            evp = None
            n_it += st.iterations
            if not st.converged:
                break
            if lag:
                pb.update_multipliers()
                ok = True
                break
            f = ev.force
            if abs(f - f_old) <= opts.al_tol * max(abs(f), nopt.f_ref) + nopt.atol:
                ok = True
                break
            f_old = f
            pb.update_multipliers()
        else:
            ok = True  # accept after al_max updates; note it
            warnings.append(f"AL updates did not settle at depth {dn:.4g} m")
        return ok, ut, ev, st, n_it, k_al

    def do_rezone() -> bool:
        """Rezone at the current depth and re-equilibrate (a gentler rezone on failure);
        keep the old mesh if every attempt fails."""
        nonlocal pb, mesh, u, u_prev, d_prev, d_rz, timings, ext_scale, iters
        from dataclasses import replace as _replace

        from .rezone import RezoneOptions, rezone, transfer_multipliers
        d_rz = d
        f_before = path["force"][-1] if path["force"] else 0.0
        base = opts.rezone or RezoneOptions()
        old = (pb, mesh, timings, ext_scale)
        for scale in (1.0, 0.5, 0.25):
            ro = _replace(base, gamma=base.gamma * scale, gamma_b=base.gamma_b * scale)
            try:
                new_mesh, un, info = rezone(mesh, u, ro)
            except ConvergenceError as err:
                warnings.append(f"rezoning at depth {d:.4g} m (x{scale:g}) failed: {err}")
                continue
            lam = transfer_multipliers(mesh, u, old[0].contact.lam, new_mesh, un,
                                       old[0].asm.quad, old[0].contact.snodes,
                                       old[0].contact.sidx)
            pb = make_problem(new_mesh)
            timings = pb.asm.timings
            if pb.pressure is not None:
                pb.pressure.p = pressure
                R = np.zeros(pb.asm.ndof)
                pb.pressure(np.zeros_like(un), R, np.zeros(pb.asm.pattern.nnz), 1)
                ext_scale = np.abs(R)
            pb.contact_on = True
            pb.set_tip(z_surf - d)
            pb.set_penalty(un)
            pb.contact.lam[:] = lam
            ok, ut, ev, st, n_it, _ = solve_at(un, None, d)
            iters += n_it
            t_acc["assembly"] += timings.assembly
            t_acc["factorisation"] += timings.factorisation
            t_acc["contact"] += pb.t_contact
            _add_counts(t_acc["counts"], timings.other, 1)
            if ok:
                break
            warnings.append(f"rezoning at depth {d:.4g} m (x{scale:g}): re-equilibration "
                            f"failed ({st.reason}, |R| {st.residual:.3g} vs tol "
                            f"{st.tolerance:.3g}, {st.iterations} iterations)")
            pb, mesh_, timings, ext_scale = old
        else:
            pb, mesh, timings, ext_scale = old
            return False
        # the old problem's time counts too; the new one's is counted at the end
        t_acc["assembly"] += old[2].assembly - timings.assembly
        t_acc["factorisation"] += old[2].factorisation - timings.factorisation
        t_acc["contact"] += old[0].t_contact - pb.t_contact
        _add_counts(t_acc["counts"], old[2].other, 1)
        _add_counts(t_acc["counts"], timings.other, -1)
        mesh, u = new_mesh, ut
        u_prev, d_prev = u, d            # no predictor across a rezone
        info.update(force_after=ev.force, iterations=n_it, scale=scale)
        rezones.append((d, f_before, ev.force, info))
        return True

    n_inc = n_fail = 0
    jmin = np.inf
    status = "ok"
    target_i = 0
    u_prev = u.copy()
    d_prev = 0.0
    while target_i < depths.size:
        if n_inc + n_fail >= opts.max_increments:
            status = "too many increments"
            break
        if time.perf_counter() - t_start > opts.wall_limit:
            status = f"wall-time limit ({opts.wall_limit:g} s) at depth {d:.4g} m"
            break
        target = depths[target_i]
        dn = min(d + step, target)
        if target - dn < 0.05 * step:
            dn = target
        if z_base is not None and z_surf - dn - opts.film <= z_base:
            # a physical end, not a failure: nothing lies deeper than the rigid base
            warnings.append(f"the tip reached the rigid base through the {opts.film * 1e9:.3g} nm "
                            f"capsule film at depth {d:.4g} m: the curve ends there")
            break
        if (opts.rezone_every and d - d_rz >= opts.rezone_every
                and len(rezones) < opts.rezone_max):
            do_rezone()
        pb.set_penalty(u)
        lam_saved = pb.state()
        pb.set_tip(z_surf - dn)
        # predictor: linear extrapolation of the last increment
        ok = False
        ut = u.copy()
        if d > d_prev:
            ut = u + (dn - d) / (d - d_prev) * (u - u_prev)
            evp = pb.evaluate(ut, 2)
            if evp.status != 0:
                ut, evp = u.copy(), None
        else:
            evp = None
        ok, ut, ev, st, n_it, k_al = solve_at(ut, evp, dn, opts.al_lag and dn < target)
        iters += n_it
        if not ok:
            n_fail += 1
            pb.restore(lam_saved)
            step *= opts.cut
            if (opts.rezone_stall and step < opts.rezone_stall * h_surf and d > d_rz
                    and len(rezones) < opts.rezone_max):
                if do_rezone():
                    step = opts.first_step or 0.25 * h_surf
                    continue
            if step < opts.min_step:
                status = f"step below minimum at depth {d:.4g} m: {st.reason}"
                break
            continue
        n_inc += 1
        u_prev, d_prev = u, d
        u, d = ut, dn
        jmin = min(jmin, ev.jmin)
        for key, val in (("depth", d), ("force", ev.force), ("iterations", n_it), ("al", k_al),
                         ("min_J", ev.jmin), ("step", dn - d_prev),
                         ("radius", pb.contact.contact_radius(u)),
                         ("penetration", pb.contact.max_penetration()),
                         ("film_force", pb.film_force())):
            path[key].append(val)
        if opts.eig_every and n_inc % opts.eig_every == 0:
            vals, msg = _state_eigenvalues(pb, u, opts.eig_k)
            eig.append((d, vals, msg))
            if np.isfinite(vals[0]) and vals[0] < 0 and not any("eigenvalue" in w_
                                                                 for w_ in warnings):
                warnings.append(f"negative tangent eigenvalue {vals[0]:.3g} (scaled) at depth "
                                f"{d:.4g} m: the equilibrium path is unstable from here "
                                "(crease, or mesh distortion: see docs/fe_solver.md)")
        if opts.progress is not None:
            opts.progress(d, ev.force)
        if d >= target:
            out_d.append(d)
            out_f.append(ev.force)
            target_i += 1
        if n_it <= opts.quick:
            step = min(step * opts.grow, max_step)
    if status.startswith("step below minimum"):
        status += _stall_diagnosis(pb, u, z_surf - d, d)
    if status != "ok" and opts.raise_on_failure:
        raise ConvergenceError(f"indentation stopped: {status}", reason=status,
                               depth_reached=d, increments=n_inc, newton_iterations=iters)
    total = time.perf_counter() - t_start
    tim = {"assembly": timings.assembly + t_acc["assembly"],
           "factorisation": timings.factorisation + t_acc["factorisation"],
           "contact": pb.t_contact + t_acc["contact"], "total": total}
    tim["overhead"] = total - tim["assembly"] - tim["factorisation"] - tim["contact"]
    counts = {k: v + t_acc["counts"].get(k, 0) for k, v in timings.other.items()}
    if opts.measure_ratio and iters > 0:
        # one bare factorisation + solve of the same (last) matrix, against one Newton iteration
        evb = pb.evaluate(u, 2)
        pb.cons.apply(evb.R, evb.data)
        A = pb.asm.matrix(evb.data)
        t0 = time.perf_counter()
        fac(A)(evb.R)
        tb = time.perf_counter() - t0
        tim["bare_factorisation"] = tb
        tim["per_newton_iteration"] = total / iters
        tim["newton_to_factorisation"] = total / iters / tb if tb > 0 else float("nan")
    return IndentResult(np.array(out_d), np.array(out_f), status, d, n_inc, iters, n_fail,
                        float(jmin), tim, {k: np.array(v) for k, v in path.items()}, eig,
                        z_surf, pb.asm.ndof, int(mesh.elems.shape[0]),
                        u if keep_u else None, warnings, pb if keep_u else None, mesh,
                        rezones, counts)
