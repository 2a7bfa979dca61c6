"""``afmcell surrogate build|check|check-cell``: tabulate a forward model, measure the table's
error; measure the fit's cell model against fresh full FE runs."""

from __future__ import annotations

import sys

import click

from ._common import BOX_NAMES, Quantity, echo_json


def _progress(done: int, total: int) -> None:
    click.echo(f"\rsurrogate: {done}/{total} chunks", err=True, nl=done == total)


def _lo_hi(span: str) -> tuple:
    """``"LO:HI"`` as two floats (``inf`` allowed); ValueError if it is not that."""
    lo, sep, hi = span.partition(":")
    if not sep:
        raise ValueError(span)
    return float(lo), float(hi)


def _parse_ranges(ranges) -> dict:
    out = {}
    for r in ranges:
        name, sep, span = r.partition("=")
        try:
            if not (sep and name):
                raise ValueError
            out[name.strip()] = _lo_hi(span)
        except ValueError:
            raise click.BadParameter(f"{r!r}: expected AXIS=LO:HI, e.g. Nv=3e-5:3e-4",
                                     param_hint="--range") from None
    return out


@click.group("surrogate")
def surrogate():
    """Build or check the surrogate (table) of a forward model.

    Forward models: 'fe' (the finite-element model; needs afmcell.fe.scenes), its reduced
    tables 'fe-capsule', 'fe-envelope' and 'fe-envelope-t1' (the Stage III table shipped in
    afmcell/data and used by `afmcell fit`), and 'test-closed-form' (a closed-form machinery
    check, not a cell model).
    """


@surrogate.command("build")
@click.option("--forward", "forward_name", default="fe", show_default=True,
              help="forward model to tabulate: fe | test-closed-form")
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False),
              help="output table (.npz)")
@click.option("--nodes", type=click.IntRange(2, 200), default=None,
              help="nodes per parameter axis [default: the model's own]")
@click.option("--depth-nodes", type=click.IntRange(2, 2000), default=None,
              help="nodes of the normalised depth axis [default: the model's own]")
@click.option("--method", type=click.Choice(["cubic", "linear"]), default="cubic",
              show_default=True, help="interpolation recorded as the table's default")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True,
              help="local worker processes")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="run on a Dask cluster at ADDRESS (e.g. tcp://host:8786) instead")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="keep each FE run here; a rebuild re-runs only the missing points")
@click.option("--max-failed", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True,
              help="fraction of table points allowed to fail (their rows are NaN)")
@click.option("--json", "as_json", is_flag=True, help="print a JSON summary on stdout")
def build(forward_name, out, nodes, depth_nodes, method, workers, scheduler, cache_dir,
          max_failed, as_json):
    """Tabulate a forward model over its parameter box and write the table."""
    from ..fitting import surrogate as S
    from ..fitting.surrogate_store import get_forward_model, save
    fm = get_forward_model(forward_name).with_nodes(nodes, depth_nodes)
    forward = _cached(fm, cache_dir)
    sur = S.build(forward, fm.axes, fm.u_axis, reduction=fm.reduction,
                  max_failed_fraction=max_failed,
                  chunk_size=1 if fm.name.startswith("fe") else None,   # FE runs: balance
                  base_params=fm.base_params, value=fm.value, method=method, stages=fm.stages,
                  forward_name=fm.name, forward_settings=fm.settings, workers=workers,
                  scheduler=scheduler, progress=_progress if sys.stderr.isatty() else None)
    digest = save(sur, out)
    b = sur.meta["build"]
    summary = {"path": str(out), "sha256": digest, "forward": fm.name,
               "axes": [a.to_dict() for a in sur.axes], "u_axis": sur.u_axis.to_dict(),
               "n_points": b["n_points"], "n_failed": b["n_failed"],
               "wall_time_s": b["wall_time_s"], "workers": workers, "scheduler": scheduler}
    if as_json:
        echo_json(summary)
        return
    axes = ", ".join(f"{a.name} {a.lo:g}..{a.hi:g} ({a.scale}, {a.n})" for a in sur.axes)
    click.echo(f"wrote {out}: {fm.name}, {b['n_points']} points ({b['n_failed']} failed) in "
               f"{b['wall_time_s']:.2f} s; axes {axes}; depth u {sur.u_axis.lo:g}..{sur.u_axis.hi:g} "
               f"({sur.u_axis.n}); sha256 {digest[:12]}")


def _cached(fm, cache_dir):
    """``fm.forward`` with its FE run cache in ``cache_dir`` (None: as it is)."""
    import functools
    from ..errors import ParameterError
    forward = fm.forward
    if cache_dir:
        if not (isinstance(forward, functools.partial) and "cache" in
                forward.func.__code__.co_varnames):
            raise ParameterError(f"--cache: forward model {fm.name!r} has no run cache")
        forward = functools.partial(forward, cache=str(cache_dir))
    return forward


@surrogate.command("check")
@click.argument("table", type=click.Path(exists=True, dir_okay=False))
@click.option("--n-points", type=click.IntRange(1, 100000), default=50, show_default=True,
              help="held-out random points of the box")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--method", type=click.Choice(["cubic", "linear"]), default=None,
              help="interpolation [default: the table's]")
@click.option("--tolerance", type=float, default=0.02, show_default=True,
              help="worst relative error a stage may have")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@click.option("--scheduler", metavar="ADDRESS", default=None)
@click.option("--envelope", "envelope", type=click.Path(exists=True, dir_okay=False),
              default=None, help="a Stage III table (fe-envelope): check TABLE (fe-capsule) "
              "in series with it against the full FE model")
@click.option("--range", "ranges", multiple=True, metavar="AXIS=LO:HI",
              help="draw the held-out points with table axis AXIS in LO..HI (table "
                   "coordinates, e.g. Nv=3e-5:3e-4 for N 1e24-1e25 m^-3 with v_w 3e-29); "
                   "repeatable")
@click.option("--strict", is_flag=True, help="exit 1 when a stage exceeds --tolerance")
@click.option("--min-force", "min_force", type=Quantity("N", nonnegative=True), default="0pN",
              show_default=True,
              help="check only where the fresh run's force is at least this (e.g. 1pN: "
                   "below it a gel's soft start is under any AFM noise)")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="keep each FE run's curve here and reuse it (the held-out runs of a "
                   "repeated check)")
@click.option("--depths", type=click.Choice(["midpoints", "nodes", "outputs"]),
              default="midpoints", show_default=True,
              help="where to compare: between the table's depth nodes, on them, or (an FE "
                   "table) at the fresh FE run's own output depths, so that the reference is "
                   "not interpolated between its steps")
@click.option("--u-range", "u_range", default=None, metavar="LO:HI",
              help="check only normalised depths LO <= u < HI (e.g. 0.9:inf, a capsule's "
                   "compaction)")
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON on stdout")
def check(table, n_points, seed, method, tolerance, workers, scheduler, envelope, ranges,
          strict, min_force, cache_dir, depths, u_range, as_json):
    """Error of TABLE against fresh forward runs at held-out points, per stage."""
    from ..errors import AfmcellError
    box = _parse_ranges(ranges)
    if u_range is not None:
        try:
            u_range = _lo_hi(u_range)
        except ValueError:
            raise click.BadParameter(f"{u_range!r} is not LO:HI (two numbers)",
                                     param_hint="--u-range") from None
        if not u_range[0] < u_range[1]:
            raise click.BadParameter("needs LO < HI", param_hint="--u-range")
    if box and envelope:
        raise click.UsageError("--range draws points of one table; not with --envelope")
    from ..fitting.surrogate_store import check as check_table, get_forward_model, load
    sur = load(table)
    fm = get_forward_model(sur.meta["forward"])
    sur = load(table, expect_settings=fm.settings, method=method)
    if envelope:
        from ..fitting.surrogate_cell import CompositeSurrogate
        env = load(envelope)
        if sur.meta["forward"] != "fe-capsule" or env.meta["forward"] != "fe-envelope":
            raise AfmcellError("--envelope composes an fe-capsule TABLE with an fe-envelope "
                               f"table; got {sur.meta['forward']} and {env.meta['forward']}")
        env = load(envelope, expect_settings=get_forward_model("fe-envelope").settings,
                   method=method)
        sur = CompositeSurrogate(sur, env)
        sur.meta["sha256"] = f"{sur.capsule.meta['sha256']}+{env.meta['sha256']}"
        fm = get_forward_model("fe")
    rep = check_table(sur, _cached(fm, cache_dir), n_points, seed, workers=workers,
                      scheduler=scheduler, ranges=box or None,
                      min_force=min_force, depths=depths, u_range=u_range)
    ok = rep.passes(tolerance)
    if as_json:
        echo_json({**rep.to_dict(), "table": str(table), "forward": fm.name,
                   "ranges": {k: list(v) for k, v in box.items()},
                   "sha256": sur.meta["sha256"], "tolerance": tolerance, "passes": ok})
    else:
        floor = f", forces from {1e12 * rep.min_force:g} pN" if rep.min_force else ""
        floor += f", at {depths}" + (f", u in [{u_range[0]:g}, {u_range[1]:g})" if u_range
                                     else "")
        click.echo(f"{table}: {fm.name}, {sur.method}, {rep.n_points} held-out points "
                   f"(seed {seed}, {rep.n_failed} forward failures{floor})")
        click.echo(f"{'stage':<8}{'median':>12}{'worst':>12}")
        for s, v in rep.stages.items():
            med = "-" if v["median"] is None else f"{100 * v['median']:.4f} %"
            wst = "-" if v["worst"] is None else f"{100 * v['worst']:.4f} %"
            click.echo(f"{s:<8}{med:>12}{wst:>12}")
        click.echo(f"surrogate {1e3 * rep.eval_time_per_curve_s:.3f} ms per curve; forward "
                   f"{1e3 * rep.forward_time_per_curve_s:.3f} ms per curve; "
                   f"{'within' if ok else 'EXCEEDS'} {100 * tolerance:g} %")
    if strict and not ok:
        raise AfmcellError(f"surrogate error exceeds {100 * tolerance:g} % in at least one stage")


@surrogate.command("check-cell")
@click.option("-n", "n", type=click.IntRange(1, 1000), default=12, show_default=True,
              help="held-out cells per bath (one full FE run each, ~15 s on one core)")
@click.option("--seed", type=int, default=13, show_default=True,
              help="draws the cells (the stored run sets are seed 1 of the recovery box, 2 "
              "high-n, 3 dense-n26, 4 dense, 11 soft: not held out)")
@click.option("--box-name", "box", type=click.Choice(BOX_NAMES), default="recovery", show_default=True, help="the box the cells are drawn from "
              "(as `afmcell generate --box-name`)")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@click.option("--runs-out", type=click.Path(dir_okay=False), default=None,
              help="keep the FE runs in this .npz (`afmcell bench surrogate` reads it)")
@click.option("--from-runs", type=click.Path(exists=True, dir_okay=False), default=None,
              help="read the FE runs from such a file instead of running the FE")
@click.option("--tolerance", type=click.FloatRange(0, None, min_open=True), default=0.02,
              show_default=True, help="worst relative force error a stage may have")
@click.option("--strict", is_flag=True, help="exit 1 when a stage exceeds --tolerance")
@click.option("--json", "as_json", is_flag=True, help="print only JSON on stdout")
def check_cell(n, seed, box, workers, runs_out, from_runs, tolerance, strict, as_json):
    """The fit's cell model (the shipped capsule and envelope tables in series, with the wall
    coupling and the Stage III correction) against fresh full FE runs at random held-out
    cells: per stage the median and worst relative force error (Stage II where the force
    exceeds 1 pN, up to 3 nm before the FE's II -> III onset; Stage III from 3 nm after it),
    the onset's shift and the time per 300-point curve."""
    from ..errors import AfmcellError
    from ..fitting.surrogate_bench import check_cell_model, format_rows
    if from_runs is None:
        click.echo(f"check-cell: {2 * n} full FE runs ({box} box, seed {seed}, {workers} "
                   "workers)...", err=True)

    def fe_progress(done, total):
        click.echo(f"\rcheck-cell: {done}/{total} FE runs", err=True, nl=done == total)

    res = check_cell_model(n, seed, box=box, workers=workers, runs_file=runs_out,
                           from_runs=from_runs, tolerance=tolerance,
                           progress=None if from_runs else fe_progress)
    if as_json:
        echo_json(res)
    else:
        click.echo(f"cell model vs full FE: {res['n_runs']} runs of the {box} box (seed {seed}; "
                   f"{len(res['failed_runs'])} FE failures); {res['note']}")
        click.echo(format_rows(res["rows"]))
        r0 = res["rows"][0] if res["rows"] else {}
        if r0.get("onset_shift_median_m") is not None:
            click.echo(f"II -> III onset: median shift {1e9 * r0['onset_shift_median_m']:+.2f} "
                       f"nm, worst {1e9 * r0['onset_shift_worst_m']:.2f} nm")
        if res["skipped"]:
            click.echo(f"{len(res['skipped'])} runs outside the tables: "
                       + "; ".join(s["run"] for s in res["skipped"]))
        if res["beyond_validated"]:
            click.echo(f"{len(res['beyond_validated'])} runs beyond the validated range (the "
                       "fit reports nothing there), not scored: " + "; ".join(
                           f"{b['run']} ({b['reason']})" for b in res["beyond_validated"]))
        click.echo(("within" if res["passes"] else "EXCEEDS") + f" {100 * tolerance:g} % "
                   "(the worst point of every stage)" if res["rows"] else
                   "no run inside the validated range: nothing scored")
    if strict and not res["rows"]:
        raise AfmcellError("check-cell: no run inside the validated range to score")
    if strict and not res["passes"]:
        raise AfmcellError(f"cell model error exceeds {100 * tolerance:g} % in at least one "
                           "stage")
