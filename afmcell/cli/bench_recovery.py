"""``afmcell bench recovery FOLDER``: parameter recovery on synthetic curves with known truth.

Registered by the ``bench`` group (afmcell/cli/bench.py) as ``bench_recovery``. The curves
come from ``afmcell generate`` (``--forward fe --box`` for FE-made curves over the box); see
:mod:`afmcell.fitting.recovery` and docs/inversion.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._common import echo_json


@click.command("recovery", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option("--no-radius", is_flag=True,
              help="do not give the fit the true cell radius (Table 1's 350 nm is used)")
@click.option("-o", "--out", type=click.Path(dir_okay=False), default=None,
              help="write every row and the summary as JSON")
@click.option("--fix-truth", "fix_truth", multiple=True,
              type=click.Choice(["t_c", "N", "p", "E_e"]),
              help="fix this parameter at its true value (repeatable), e.g. E_e to score p "
                   "where it is identifiable")
@click.option("--strict", is_flag=True,
              help="exit 1 when a median-error or coverage target is missed")
@click.option("--json", "as_json", is_flag=True, help="print only JSON on stdout")
def bench_recovery(folder, no_radius, out, fix_truth, strict, as_json):
    """Fit every curve of FOLDER that has a .truth.json and score the recovered parameters
    against the truth: median |error| of t_c, N, p, E_e where fitted, 68 % coverage, counts of
    not-determinable verdicts."""
    from ..fitting.recovery import format_summary, run_recovery

    def progress(row):
        p = row.get("params", {})
        bits = [f"{n} {v['status'][:6]}" + (f" {100 * v['rel_error']:+.1f}%" if "rel_error" in v
                                            else "") for n, v in p.items()]
        click.echo(f"recovery: {row['file']}: " + (row.get("error") or ", ".join(bits)),
                   err=True)
    res = run_recovery(folder, use_radius=not no_radius, progress=progress,
                       fix_truth=fix_truth)
    if out:
        Path(out).write_text(json.dumps(res, indent=1, default=float) + "\n")
    if as_json:
        echo_json(res["summary"])
    else:
        click.echo(format_summary(res["summary"]))
    if strict:
        missed = [n for n, s in res["summary"]["params"].items()
                  if s.get("median_ok") is False or s.get("coverage_ok") is False]
        if missed:
            raise SystemExit(1)


@click.command("surrogate", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("runs", type=click.Path(exists=True, dir_okay=False))
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="write the error-vs-time plot (PNG)")
@click.option("--json", "as_json", is_flag=True, help="print only JSON on stdout")
def bench_surrogate(runs, plot, as_json):
    """The cell surrogate (FE capsule + FE envelope tables in series) against stored full FE
    runs (RUNS: an fe_runs.npz of `afmcell generate --forward fe`): error per stage against
    evaluation time, for a ladder of interpolation settings."""
    from ..fitting.surrogate_bench import bench_cell_model, format_rows, plot_rows
    res = bench_cell_model(runs)
    if plot:
        from ..report.fe_plots import plot_error_vs_time
        plot_error_vs_time(plot, plot_rows(res["rows"]), time_key="time",
                           time_label="time per 300-point curve [s]",
                           title="cell surrogate vs full FE runs")
    if as_json:
        echo_json(res)
    else:
        click.echo(format_rows(res["rows"]))
        if res["skipped"]:
            click.echo(f"{len(res['skipped'])} runs outside the tables: "
                       + "; ".join(s["run"] for s in res["skipped"]))
