"""`afmcell generate OUT_DIR`: seeded synthetic sample curves with truth sidecars."""

from __future__ import annotations

import click

from ._common import BOX_NAMES


@click.command("generate")
@click.argument("out_dir", type=click.Path(file_okay=False))
@click.option("-n", "--n", "n", type=click.IntRange(1, 100000), default=20, show_default=True,
              help="Curves per condition.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--condition", "conditions", type=click.Choice(["milliq", "cacl2"]),
              multiple=True, help="Condition(s) to generate [default: both].")
@click.option("--points", type=click.IntRange(100, 200000), default=1000, show_default=True,
              help="Approach points per curve (the retract has 30 % of them).")
@click.option("--forward", type=click.Choice(["analytic", "fe"]), default="analytic",
              show_default=True,
              help="Stages II/III from the analytic stand-in, or from the FE model (one FE run "
                   "per curve, each cell its own t_c, p, E_e, R; minutes)")
@click.option("--mesh", default="coarse", show_default=True,
              help="FE mesh preset with --forward fe (coarse | default | fine)")
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True,
              help="FE runs in parallel with --forward fe")
@click.option("--box", is_flag=True,
              help="with --forward fe: draw t_c, N, p, E_e, R over the recovery box "
                   "(docs/inversion.md) instead of around the condition's cell")
@click.option("--box-name", type=click.Choice(BOX_NAMES), default=None,
              help="which box with --box (implies it): 'recovery' (the default: N 3e22-1e24 "
                   "m^-3), 'high-n' (the same box with N 1e24-1e25), 'dense' (N 1e25-1e27), "
                   "'dense-n26' (N 3e25-3e26) or 'soft' (E_e 5-50 MPa, N 1e23-1e26)")
@click.option("--from-runs", type=click.Path(exists=True, dir_okay=False), default=None,
              help="with --forward fe: rewrite the curves from stored FE runs (an "
                   "OUT_DIR/fe_runs.npz of an earlier run) instead of running the FE")
@click.option("--solver", type=click.Choice(["auto", "scipy", "pardiso"]), default="auto",
              show_default=True, help="sparse solver of the FE runs")
@click.option("--noise-seed", type=int, default=None,
              help="with --forward fe: noise, tilt, instrument and sigma_c from this seed, the "
                   "cells (and their FE runs, e.g. --from-runs) from --seed: a new noisy copy "
                   "of the same cells")
def generate(out_dir, n, seed, conditions, points, forward, mesh, workers, box, box_name,
             from_runs, solver, noise_seed):
    """Write OUT_DIR/<condition>/<condition>_NNN.csv and .truth.json (synthetic, seeded).

    Stage I: Eq. (20); Stages II/III: an analytic stand-in (Winkler gel capsule in series with
    the envelope spring), or with --forward fe the FE model. See sample_curves/README.md.
    """
    kw = dict(n=n, seed=seed, conditions=conditions or ("milliq", "cacl2"),
              n_approach=points, n_retract=max(10, int(0.3 * points)),
              progress=lambda p: click.echo(str(p), err=True))
    if box_name:
        box = box_name
    if forward == "fe":
        from ..fitting.synth_fe import generate_fe
        from pathlib import Path
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        runs_file = None if from_runs else Path(out_dir) / "fe_runs.npz"
        paths = generate_fe(out_dir, mesh=mesh, workers=workers, box=box, runs_file=runs_file,
                            from_runs=from_runs, solver=solver, noise_seed=noise_seed, **kw)
    elif box or from_runs or noise_seed is not None:
        raise click.UsageError("--box, --box-name, --from-runs and --noise-seed need "
                               "--forward fe")
    else:
        from ..fitting.synth import generate as gen
        paths = gen(out_dir, **kw)
    click.echo(f"{len(paths)} synthetic curves written to {out_dir} (seed {seed})")
