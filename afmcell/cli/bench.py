"""``afmcell bench``: benchmarks (speed, error against run time). One group, subcommands lazy.

To add a benchmark, add an entry to ``BENCHES`` (name -> (module, attribute, help)); the module
defines a click command. ``material`` lives here; other helpers add theirs (e.g. ``fe``).
"""

from __future__ import annotations


import click

from ._common import echo_json, lazy_group_class

# name -> (module, click command attribute, one-line help)
BENCHES: dict[str, tuple[str, str, str]] = {
    "material": ("afmcell.cli.bench", "material",
                 "Capsule gel kernel: ns per stress + tangent evaluation, numpy ratio, JIT time."),
    "fe": ("afmcell.cli.bench_fe", "bench_fe",
           "FE model: force error against run time for a ladder of meshes and steps."),
    "batch": ("afmcell.cli.bench_batch", "bench_batch",
              "Batch mode: curves/s, parallel efficiency, overhead, peak memory, report time."),
    "recovery": ("afmcell.cli.bench_recovery", "bench_recovery",
                 "Parameter recovery on synthetic curves with known truth (issue 6)."),
    "surrogate": ("afmcell.cli.bench_recovery", "bench_surrogate",
                  "Cell surrogate vs stored full FE runs: error per stage against time."),
}


_LazyBench = lazy_group_class(BENCHES, "Benchmarks")


@click.group("bench", cls=_LazyBench, context_settings={"help_option_names": ["-h", "--help"]})
def bench():
    """Benchmarks: speed of kernels and solvers (figures are measured in this process)."""


@click.command("material", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--points", type=click.IntRange(100, 10_000_000), default=100_000, show_default=True,
              help="points in the batched loop")
@click.option("--calls", type=click.IntRange(100, 10_000_000), default=20_000, show_default=True,
              help="single-point Python calls")
@click.option("--repeats", type=click.IntRange(1, 100), default=5, show_default=True,
              help="timing repeats (best is reported)")
@click.option("--no-jit", is_flag=True, help="skip the cold/cached compile-time probes")
@click.option("--json", "as_json", is_flag=True, help="print only JSON on stdout")
def material(points, calls, repeats, no_jit, as_json):
    """Cost of one capsule-gel constitutive evaluation (stress + both tangents)."""
    from ..fe import bench_material as B

    res = B.run(n_points=points, n_numpy=min(points, 20_000), n_calls=calls, repeats=repeats,
                jit=not no_jit)
    if as_json:
        echo_json(res)
    else:
        click.echo(B.format_report(res))
