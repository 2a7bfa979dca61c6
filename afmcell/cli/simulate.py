"""``afmcell simulate``: finite-element indentation of a coated cell (or a flat layer).

Writes the force-depth curve (CSV with units; depth from first contact with the capsule
surface after turgor) and a JSON record (parameters, mesh, dofs, increments, Newton
iterations, wall time of the solve and, apart, numba's JIT time, status). The tip angle is
the cone's HALF-angle.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import click
import numpy as np

from .. import params as _params
from ..errors import ConvergenceError, ParameterError
from ._common import Quantity, echo_json, param_option

ANGLE_NOTE = "tip angle = half-angle of the cone (axis to flank)"


def _mesh_choice(text: str):
    if text in ("coarse", "default", "fine"):
        return text
    from ..units import parse_quantity
    try:
        return parse_quantity(text, "m", name="mesh", positive=True)
    except Exception:
        raise ParameterError(f"--mesh must be coarse, default, fine or a size such as 2nm, "
                             f"got {text!r}") from None


class _Progress:
    """A progress bar on stderr, shown only once the run has taken more than a second."""

    def __init__(self, depth: float, enabled: bool):
        self.depth, self.enabled, self.t0, self.bar, self.pos = depth, enabled, time.time(), None, 0

    def __call__(self, d, f):
        if not self.enabled:
            return
        if self.bar is None and time.time() - self.t0 > 1.0:
            self.bar = click.progressbar(length=1000, label="indenting", file=sys.stderr,
                                         show_eta=True)
            self.bar.__enter__()
        if self.bar is not None:
            new = int(1000 * min(d / self.depth, 1.0))
            self.bar.label = f"indenting {d * 1e9:7.1f} nm, {f * 1e9:9.4g} nN"
            self.bar.update(new - self.pos)
            self.pos = new

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)


def _write_csv(path, depth, f_contact, f_dl, header):
    cols = ["depth_nm", "force_contact_nN"]
    data = [depth * 1e9, f_contact * 1e9]
    if f_dl is not None:
        cols += ["force_double_layer_nN", "force_total_nN"]
        data += [f_dl * 1e9, (f_contact + f_dl) * 1e9]
    with open(path, "w") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        fh.write(",".join(cols) + "\n")
        for row in zip(*data):
            fh.write(",".join(f"{v:.9g}" for v in row) + "\n")


@click.command("simulate")
@click.option("--geometry", type=click.Choice(["sphere", "flat"]), default="sphere",
              show_default=True, help="sphere: coated cell under turgor; flat: layers on a rigid base")
@param_option("t_c", "--tc")
@param_option("t_e", "--te", help="envelope thickness (0 with --geometry flat: capsule on the base)")
@param_option("R", "--R", help="cell radius (the envelope's outer radius)")
@param_option("E_e", "--Ee")
@param_option("nu", "--nu")
@param_option("p", "--p")
@param_option("N", "--N")
@param_option("chi", "--chi")
@param_option("z0", "--z0")
@param_option("C0", "--C0")
@click.option("--c0", "c0_text", default="milliq", show_default=True,
              help="bath concentration of each monovalent ion: mM, M, m^-3, vwc0=..., or a "
                   "medium name (milliq: v_w c0 = 1e-6; cacl2: 100 mM CaCl2, v_w c0 = 2e-3)")
@param_option("R_t", "--tip-radius")
@param_option("half_angle", "--half-angle",
              help="HALF-angle of the tip cone, axis to flank (e.g. 15deg; default 15 deg)")
@click.option("--depth", type=Quantity("m", positive=True), default="400nm", show_default=True,
              help="maximum depth from first contact")
@click.option("--steps", type=click.IntRange(1, 100000), default=40, show_default=True,
              help="output depths (equal spacing); the solver adapts its own increments")
@click.option("--mesh", "mesh_text", default="default", show_default=True,
              help="coarse | default | fine | an element size at the tip (e.g. 2nm)")
@click.option("--support", type=click.Choice(["bottom", "equator"]), default="bottom",
              show_default=True, help="bottom: capsule fixed over a 30 deg bottom patch; "
                                      "equator: symmetry plane (verification)")
@click.option("--solver", default="auto", show_default=True, help="auto | scipy | pardiso")
@click.option("--max-step", type=Quantity("m", positive=True), default=None,
              help="largest depth increment of the solver [default: 4 surface elements]")
@click.option("--film", type=Quantity("m", nonnegative=True), default=None,
              help="capsule film through which the tip meets the envelope (0: off) "
                   "[default: min(4nm, tc/10); docs/fe_solver.md]")
@click.option("--wall-limit", type=Quantity("s", positive=True), default="600s",
              show_default=True, help="stop (with a status) after this wall time")
@click.option("--threads", type=click.IntRange(1, 256), default=None,
              help="threads of the run (element loop and PARDISO) [default: AFMCELL_THREADS, "
                   "else 2 on a machine with 2+ cores]")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
              help="curve CSV (a JSON record is written beside it as FILE.json)")
@click.option("--json", "as_json", is_flag=True, help="print the JSON record on stdout only")
@click.option("--plot", is_flag=True, help="write force-depth and deformed-mesh PNGs")
@click.option("--with-double-layer", is_flag=True,
              help="add the Eq. (20) double-layer force on top (and the approach branch)")
@param_option("sigma_c", "--sigma-c")
@click.option("--debye-length", type=Quantity("m", positive=True), default=None,
              help="Debye length for Eq. (20) [default: the medium's, else 100 nm]")
def simulate(geometry, t_c, t_e, R, E_e, nu, p, N, chi, z0, C0, c0_text, R_t, half_angle,
             depth, steps, mesh_text, support, solver, max_step, film, wall_limit, threads,
             output, as_json, plot, with_double_layer, sigma_c, debye_length):
    """Finite-element indentation of a capsule-coated cell by a sphere-capped cone."""
    from ..fe.scenes import SceneSpec, double_layer_eq20, simulate as run
    from ..fe.threads import fe_threads
    from ..physics.gel import parse_c0

    if threads is not None:
        fe_threads(threads)

    c0 = parse_c0(c0_text)
    spec = SceneSpec(geometry=geometry, t_c=t_c, t_e=t_e, R=R, E_e=E_e, nu=nu, p=p, N=N,
                     chi=chi, z0=z0, C0=C0, c0=c0, R_t=R_t, half_angle=half_angle,
                     depth=depth, steps=steps, mesh=_mesh_choice(mesh_text), support=support,
                     solver=solver, max_step=max_step, wall_limit=wall_limit, film=film)
    from ..fe.kernels import jit_timer
    prog = _Progress(depth, enabled=True)
    try:
        with jit_timer() as jit:
            res = run(spec, progress=prog)
    finally:
        prog.close()
    record = res.to_dict()
    record["note"] = ANGLE_NOTE
    solve_s = _split_jit(record, res.wall_time, jit)
    d, fc = np.asarray(res.depth), np.asarray(res.force)
    f_dl = None
    if with_double_layer:
        lam = debye_length
        if lam is None:
            try:
                lam = _params.medium(c0_text).debye_length
            except ParameterError:
                lam = _params.PARAMS["lambda_D"].default
        h_pre = np.linspace(3.0 * lam, 0.0, 31)[:-1]
        d = np.concatenate([-h_pre, [0.0], d])
        fc = np.concatenate([np.zeros(h_pre.size + 1), fc])
        f_dl = np.asarray(double_layer_eq20(np.maximum(-d, 0.0), sigma_c=sigma_c, lambda_D=lam,
                                            R_t=R_t), dtype=float)
        record["double_layer"] = {"equation": "Eq. (20), constant charge, Derjaguin",
                                  "sigma_c": sigma_c, "lambda_D": lam,
                                  "in_contact": "F_e(h = 0) added for depth >= 0"}
    header = [f"afmcell simulate ({geometry}); depth from first contact with the capsule "
              f"surface after turgor; {ANGLE_NOTE}",
              f"status: {res.status}; depth reached {res.depth_reached * 1e9:.4g} nm",
              "units: depth nm, force nN (contact force on the tip, positive = repulsive)"]
    stem = pathlib.Path(output).with_suffix("") if output else pathlib.Path("afmcell_simulate")
    if output:
        _write_csv(output, d, fc, f_dl, header)
        pathlib.Path(str(stem) + ".json").write_text(json.dumps(record, indent=2,
                                                                allow_nan=False))
    if plot:
        _plots(stem, res, d, fc, f_dl)
    if as_json:
        echo_json(record)
    else:
        click.echo(f"status: {res.status}; depth reached {res.depth_reached * 1e9:.4g} nm of "
                   f"{depth * 1e9:.4g} nm; {res.increments} increments, "
                   f"{res.newton_iterations} Newton iterations; {res.mesh['elements']} "
                   f"elements, {res.mesh['dofs']} dofs; wall time {solve_s:.3g} s "
                   f"(+ JIT {jit.total:.3g} s)")
        click.echo(ANGLE_NOTE + f" ({math.degrees(half_angle):.4g} deg)")
        if len(res.force):
            click.echo(f"force at {res.depth[-1] * 1e9:.4g} nm: {res.force[-1] * 1e9:.6g} nN")
        st = record["stages"]
        if st["II_III_onset_m"] is not None:
            slope = st["stage3_slope_N_per_m"]
            click.echo(f"Stage II -> III (tip on the envelope through the "
                       f"{st['film_thickness_m'] * 1e9:.3g} nm capsule film) at "
                       f"{st['II_III_onset_m'] * 1e9:.4g} nm"
                       + (f"; Stage III slope {slope:.4g} N/m (2-10 nm past it)"
                          if slope is not None else ""))
        if output:
            click.echo(f"wrote {output} and {stem}.json")
    if not res.converged:
        raise ConvergenceError(f"simulation stopped: {res.status} (depth reached "
                               f"{res.depth_reached * 1e9:.4g} nm of {depth * 1e9:.4g} nm)",
                               reason=res.status)


def _split_jit(record: dict, wall: float, jit) -> float:
    """Put numba's JIT time (compile or cache load during this run) beside the solve's.

    ``wall_time_s`` becomes the wall time without JIT, ``wall_time_total_s`` keeps it, and
    ``jit_s`` / ``timings_s.jit*`` say how much was JIT (compiling on a cold cache, loading
    from a warm one, 0 when this process has run the kernels already). The split of
    ``timings_s`` (assembly, factorisation, contact, overhead) still holds the first calls' JIT.
    Returns the solve's wall time [s]."""
    solve = max(float(wall) - jit.total, 0.0)
    record["wall_time_s"] = solve
    record["wall_time_total_s"] = float(wall)
    record["jit_s"] = jit.total
    record.setdefault("timings_s", {}).update(jit.as_dict(), solve=solve)
    record["jit_compiled_signatures"] = jit.compiled
    return solve


def _plots(stem, res, d, fc, f_dl):
    from ..fe.scenes import element_field, element_J
    from ..fe.mesh import Mesh
    from ..report import fe_plots
    extra = {"with Eq. (20) double layer": (d, fc + f_dl)} if f_dl is not None else None
    fe_plots.plot_force_depth(f"{stem}_force.png", d, fc, extra=extra,
                              title=f"status {res.status}", notes=ANGLE_NOTE)
    if res.u is None:
        return
    m = Mesh(res.nodes, res.elems, np.zeros(len(res.elems), np.int32))
    U = res.u.reshape(-1, 2)
    fields = {"u_r [nm]": (element_field(m, U[:, 0] * 1e9), "viridis"),
              "J": (element_J(m, res.u), "magma")}
    spec = res.spec
    z_top = float(res.nodes[:, 1].max())
    win = (max(3 * spec.R_t, 2.5 * res.depth_reached), z_top - 1.5 * (spec.t_c + spec.t_e)
           - res.depth_reached, z_top + 0.3 * spec.t_c)
    tip_r = np.linspace(0.0, win[0], 200)
    from ..fe.contact import Tip
    tip_z = z_top + res.turgor_apex_displacement - res.depth_reached + \
        Tip(spec.R_t, spec.half_angle).height(tip_r)
    fe_plots.plot_deformed_mesh(f"{stem}_mesh.png", res.nodes, res.elems, res.u, fields,
                                tip=(tip_r, tip_z), window=win,
                                title=f"deformed at {res.depth_reached * 1e9:.4g} nm")
