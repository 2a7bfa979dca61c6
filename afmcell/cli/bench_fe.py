"""``afmcell bench fe``: error against run time of the FE model (registered in the bench group).

The lead registers ``bench_fe`` in the ``bench`` click group (afmcell/cli/bench.py, helper H3).
"""

from __future__ import annotations

import json
import click

from ._common import Quantity, echo_json


def _sizes(text: str):
    from ..units import parse_quantity
    return tuple(parse_quantity(t.strip(), "m", name="sizes", positive=True)
                 for t in text.split(",") if t.strip())


@click.command("fe")
@click.option("--cases", default="milliq,cacl2", show_default=True,
              help="comma-separated: milliq, cacl2 (theory.md §5)")
@click.option("--sizes", default="12nm,10nm,8nm", show_default=True,
              help="element sizes at the tip, coarse to fine (>= 3 for Richardson)")
@click.option("--steps", default="20,40", show_default=True,
              help="output-step counts (the largest gives the reference)")
@click.option("--max-steps", default="auto", show_default=True,
              help="largest solver increments, e.g. auto,2nm,1nm (the first gives the reference)")
@click.option("--wall-limit", type=Quantity("s", positive=True), default="900s",
              show_default=True, help="per run")
@click.option("--cpu-limit", type=Quantity("s", positive=True), default=None,
              help="per run, CPU time (robust on a shared machine)")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="JSON file of the full result")
@click.option("--json", "as_json", is_flag=True, help="JSON on stdout only")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="PNG of error against wall time")
@click.option("--no-jit", is_flag=True, help="skip the cold/warm JIT measurement")
@click.option("--solver", "solvers", default="auto", show_default=True,
              help="linear solvers, comma-separated: auto, scipy, pardiso (one ladder each)")
@click.option("--threads", type=click.IntRange(1, 256), default=None,
              help="threads of each FE run [default: AFMCELL_THREADS, else 2 on 2+ cores]")
@click.option("--solver-table", is_flag=True,
              help="only time the linear solvers on the real tangents (coarse/default/fine)")
def bench_fe(cases, sizes, steps, max_steps, wall_limit, cpu_limit, output, as_json, plot,
             no_jit, solvers, threads, solver_table):
    """FE error against run time for the Milli-Q and CaCl2 cells (issue 4)."""
    from ..fe.bench_fe import run_bench_fe, table_markdown
    from ..fe.linsolve import resolve
    from ..fe.threads import fe_threads
    if threads is not None:
        fe_threads(threads)
    solvers = tuple(t.strip() for t in solvers.split(",") if t.strip())
    for name in solvers:
        resolve(name)                    # an unknown / missing solver is a usage error
    if solver_table:
        from ..fe.bench_fe import solver_table as _table, solver_table_markdown
        rows = _table(cases=tuple(cases.split(",")),
                      solvers=None if solvers == ("auto",) else ["scipy-each", *solvers],
                      progress=lambda r: click.echo(
                          f"{r['case']} {r['mesh']} {r['solver']}: {r['factor']:.3g} s", err=True))
        if output:
            with open(output, "w") as fh:
                json.dump(rows, fh, indent=2)
        if as_json:
            echo_json(rows)
        else:
            click.echo(solver_table_markdown(rows))
        return

    def progress(row):
        click.echo(f"{row['case']:7s} h={row['h_near_nm']:.3g} nm steps={row['steps']}: "
                   f"{row['wall_time']:.3g} s, {row['newton_iterations']} iterations, "
                   f"{row['status']}", err=True)
    res = run_bench_fe(cases=tuple(cases.split(",")), sizes=_sizes(sizes),
                       steps=tuple(int(s) for s in steps.split(",")), wall_limit=wall_limit,
                       max_steps=tuple(None if t.strip() == "auto" else _sizes(t)[0]
                                       for t in max_steps.split(",")),
                       progress=progress, measure_jit=not no_jit, cpu_limit=cpu_limit,
                       solvers=solvers)
    clean = json.loads(json.dumps(res, default=float).replace("Infinity", "null")
                       .replace("NaN", "null"))
    if output:
        with open(output, "w") as fh:
            json.dump(clean, fh, indent=2)
    if plot:
        from ..report.fe_plots import plot_error_vs_time
        plot_error_vs_time(plot, res["rows"], title="FE force error against wall time")
    if as_json:
        echo_json(clean)
    else:
        click.echo(table_markdown(res))
