"""`afmcell fit CURVE [CURVE...]`: stages, Stage I double-layer fit, classic contact fit, and
the Stage II/III fit of t_c, N, p, E_e (``--fix``, ``--prior``, ``--cell-radius``).

Writes ``<name>.json`` (the FitResult contract, docs/json.md) and ``<name>.png`` into
``--out-dir`` (default: the current directory); a file with several curves (a map) writes
``<name>_<index>.json``. ``--json`` prints only the JSON to stdout (an object for one curve, a
list for several) and writes no files unless ``--out-dir`` is given.
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from ..errors import UsageError
from ..params import MEDIA
from ._common import Quantity, echo_json

MODELS = ("eq20", "superposition", "blunted-cone")
CONTACT = ("hertz", "cone", "sphere", "capped-cone", "none")


def _fmt(value, unit, scale=1.0, uname=None, digits=4):
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value / scale:.{digits}g} {uname or unit}".strip()


_SHOW = {"sigma_c": (1.0, "C/m^2"), "lambda_D": (1e-9, "nm"), "contact_point": (1e-9, "nm"),
         "E_hertz": (1e3, "kPa"), "k_III": (1.0, "N/m"), "t_c": (1e-9, "nm"),
         "N": (1.0, "m^-3"), "p": (1e3, "kPa"), "E_e": (1e6, "MPa")}


def _param_line(name, p):
    key = "contact_point" if name.startswith("contact_point") else \
        ("E_hertz" if name.startswith("E_") and name != "E_e" else name)
    scale, uname = _SHOW.get(key, (1.0, p.unit))
    if p.status in ("fitted", "fixed"):
        err = f" ± {p.stderr / scale:.2g}" if p.stderr is not None else ""
        return f"  {name:<22}{p.value / scale:.5g}{err} {uname}  ({p.status})"
    return f"  {name:<22}{p.status}: {p.reason}"


def _human(result) -> str:
    inp = result.input
    lines = [f"{inp.get('path')}" + (f" [curve {inp.get('index')}]" if inp.get("index") else "")]
    lines.append("  stages (tip–sample separation from the detected contact, nm):")
    for s in result.stages:
        if s.present:
            how = f"  (contact: {s.start_method})" if s.start_method else ""
            lines.append(f"    {s.name:<4}{s.start * 1e9:9.1f} ± {(s.start_stderr or 0) * 1e9:.2g}"
                         f"  ->{s.end * 1e9:9.1f} ± {(s.end_stderr or 0) * 1e9:.2g}{how}")
        else:
            lines.append(f"    {s.name:<4}absent: {s.reason}")
    lines.append("  parameters:")
    for name, p in result.parameters.items():
        lines.append(_param_line(name, p))
    st = result.settings
    fixed = result.models.get("stage1", {}).get("fixed", {})
    ha, rt = fixed.get("half_angle"), fixed.get("R_t")
    geo = (f"tip half-angle {math.degrees(ha):.3g} deg (the HALF-angle of the cone, not the "
           f"full opening angle), apex radius {rt * 1e9:.3g} nm") if ha and rt else \
        "tip half-angle: the HALF-angle of the cone"
    lines.append(f"  Stage I model {st.get('model')}; {geo}")
    for w in result.warnings:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def _row(result) -> str:
    def stg(n):
        s = result.stage(n)
        return "absent" if not s.present else f"{s.start * 1e9:.1f}"
    p = result.parameters
    sc = p.get("sigma_c")
    scs = (f"{sc.value:.4g}±{sc.stderr:.2g}" if sc.status == "fitted" else sc.status)
    eh = p.get("E_hertz")
    ehs = f"{eh.value / 1e3:.4g}" if eh is not None and eh.status == "fitted" else "-"
    name = Path(str(result.input.get("path"))).name
    return (f"{name[:32]:<32} {result.input.get('index', 0):>4} {stg('I'):>9} {stg('II'):>9} "
            f"{stg('III'):>9} {scs:>22} {ehs:>10}")


def _header() -> str:
    return (f"{'file':<32} {'idx':>4} {'I [nm]':>9} {'II [nm]':>9} {'III [nm]':>9} "
            f"{'sigma_c [C/m^2]':>22} {'E_hertz[kPa]':>10}")


def _pairs(items, option, current):
    """``NAME=VALUE`` strings -> a dict (values keep their units; FitSettings parses them)."""
    if not items:
        return None
    out = dict(current or {})
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise UsageError(f"{option} expects NAME=VALUE with a unit, e.g. "
                             f"{option} E_e=115MPa; got {item!r}")
        out[name.strip()] = value.strip()
    return out


@click.command("fit")
@click.argument("curves", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--out-dir", type=click.Path(file_okay=False), default=None,
              help="Folder for <name>.json and <name>.png [default: current directory; with "
                   "--json no files unless given].")
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON result to stdout.")
@click.option("--no-plot", is_flag=True, help="Do not write the PNG.")
@click.option("--settings", "settings_file", type=click.Path(dir_okay=False, exists=True),
              default=None, help="TOML/JSON file of fit settings (options below override it).")
@click.option("--spring-constant", type=Quantity("N/m", positive=True), default=None,
              help="Cantilever spring constant, e.g. 0.05N/m (overrides the file).")
@click.option("--sensitivity", type=str, default=None,
              help="Deflection sensitivity, e.g. 60nm/V (overrides the file).")
@click.option("--tip-radius", type=Quantity("m", positive=True), default=None,
              help="Tip apex radius, e.g. 20nm [default: file, else 20 nm (Table 1)].")
@click.option("--half-angle", type=Quantity("rad", positive=True), default=None,
              help="HALF-angle of the tip cone, e.g. 15deg [default: file, else 15 deg].")
@click.option("--medium", type=click.Choice(sorted(MEDIA)), default=None,
              help="Medium preset for the Debye length (milliq: 100 nm, cacl2: 0.55 nm).")
@click.option("--ionic-strength", type=Quantity("M", positive=True), default=None,
              help="Ionic strength, e.g. 100mM (lambda_D = 0.304 nm / sqrt(I/M)).")
@click.option("--debye-length", type=Quantity("m", positive=True), default=None,
              help="Debye length, e.g. 100nm (overrides --ionic-strength and --medium).")
@click.option("--tip-charge", type=Quantity("C/m^2"), default=None,
              help="Tip surface charge density sigma_t, e.g. -0.032C/m^2 [default: Table 1].")
@click.option("--eps-r", type=click.FloatRange(min=1.0), default=None,
              help="Relative permittivity of the medium [default 78.5, water].")
@click.option("--lambda-free", is_flag=True, default=None,
              help="Fit the Debye length too (default: fixed).")
@click.option("--model", type=click.Choice(MODELS), default=None,
              help="Stage I model [default eq20: the paper's Eq. (20)].")
@click.option("--contact-model", type=click.Choice(CONTACT), default=None,
              help="Classic contact fit on Stage II [default hertz; none to skip].")
@click.option("--contact-depth-min", type=Quantity("m", nonnegative=True), default=None,
              help="Contact fit: smallest indentation, e.g. 0nm.")
@click.option("--contact-depth-max", type=Quantity("m", positive=True), default=None,
              help="Contact fit: largest indentation, e.g. 200nm [default: end of Stage II].")
@click.option("--model-contact/--no-model-contact", default=None,
              help="Without Stage I, locate the contact by the capsule-model fit "
                   "[default on; docs/segmentation.md].")
@click.option("--fix", "fix", multiple=True, metavar="NAME=VALUE",
              help="Stages II/III: fix a parameter with its unit, e.g. --fix E_e=115MPa "
                   "(t_c, N, p, E_e; repeatable).")
@click.option("--prior", "prior", multiple=True, metavar="NAME=LO:HI",
              help="Stages II/III: a uniform prior range with units, e.g. "
                   "--prior p=50kPa:150kPa (repeatable).")
@click.option("--cell-radius", type=Quantity("m", positive=True), default=None,
              help="Cell radius R for the envelope, e.g. 350nm [default 350 nm, Table 1].")
@click.option("--stage23/--no-stage23", default=None,
              help="Fit t_c, N, p, E_e on Stages II/III [default on].")
@click.option("--profile", "profile", is_flag=True, default=None,
              help="Stages II/III: profile-likelihood intervals too (slower).")
@click.option("--refine", type=click.Choice(["fe"]), default=None,
              help="Stages II/III: polish the surrogate optimum with the full FE model and "
                   "report the difference (minutes per curve).")
@click.option("--x-unit", default=None, help="Plain files without header: unit of column 1.")
@click.option("--y-unit", default=None, help="Plain files without header: unit of column 2.")
def fit(curves, out_dir, as_json, no_plot, settings_file, spring_constant, sensitivity,
        tip_radius, half_angle, medium, ionic_strength, debye_length, tip_charge, eps_r,
        lambda_free, model,
        contact_model, contact_depth_min, contact_depth_max, model_contact, fix, prior,
        cell_radius, stage23, profile, refine, x_unit, y_unit):
    """Fit one or more curve files: stages I/II/III, the double-layer force, a contact model.

    The tip angle is always the HALF-angle of the cone.
    """
    from ..fitting.pipeline import fit_file
    from ..fitting.settings import FitSettings

    st = FitSettings.from_file(settings_file) if settings_file else FitSettings()
    changes = dict(model=model, debye_length=debye_length, ionic_strength=ionic_strength,
                   medium=medium, tip_radius=tip_radius, half_angle=half_angle,
                   spring_constant=spring_constant, lambda_free=lambda_free,
                   sigma_t=tip_charge, eps_r=eps_r,
                   contact_depth_min=contact_depth_min, contact_depth_max=contact_depth_max,
                   model_contact=model_contact, cell_radius=cell_radius, stage23=stage23,
                   stage23_profile=profile, refine=refine, fix=_pairs(fix, "--fix", st.fix),
                   priors=_pairs(prior, "--prior", st.priors))
    st = st.with_(**changes)
    if contact_model is not None:
        from dataclasses import replace
        st = replace(st, contact_model=None if contact_model == "none" else contact_model)
    overrides = {"sensitivity": sensitivity, "x_unit": x_unit, "y_unit": y_unit}
    write = (out_dir is not None) or not as_json
    folder = Path(out_dir) if out_dir else Path.cwd()
    if write:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UsageError(f"cannot create output folder {folder}: {err.strerror}") from None
    results, rows = [], []
    for path in curves:
        p = Path(path)
        per_file = list(fit_file(p, st, **overrides))
        many = len(per_file) > 1
        for r in per_file:
            stem = p.name.split(".")[0] + (f"_{r.input.get('index', 0):04d}" if many else "")
            if write:
                (folder / f"{stem}.json").write_text(r.to_json(indent=1) + "\n",
                                                     encoding="utf-8")
                if not no_plot:
                    from ..report.fit_plot import plot_fit
                    plot_fit(r, folder / f"{stem}.png")
            results.append(r)
            if not as_json:
                rows.append(r)
    if as_json:
        docs = [r.to_dict() for r in results]
        echo_json(docs[0] if len(docs) == 1 else docs)
        return
    if len(rows) == 1:
        click.echo(_human(rows[0]))
    else:
        click.echo(_header())
        for r in rows:
            click.echo(_row(r))
        click.echo("(stage columns: start of each stage, nm from the detected contact; "
                   "half-angle = HALF-angle of the cone)")
    if write:
        click.echo(f"results written to {folder}", err=True)
