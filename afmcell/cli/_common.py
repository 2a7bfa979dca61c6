"""Shared CLI pieces: unit-aware option types, JSON output, error-to-exit-code mapping."""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys

import click

from ..errors import AfmcellError
from ..params import get as get_param
from ..units import parse_quantity


#: the named boxes of the FE-made cells (fitting.synth_fe.BOXES, spelled here so that the CLI
#: does not import the fitting layer to build its options; tests/test_check_cell.py checks them)
BOX_NAMES = ("recovery", "high-n", "dense", "dense-n26", "soft")


def lazy_group_class(registry: dict, section: str) -> type:
    """A click.Group class whose subcommands come from ``registry`` (name -> (module,
    attribute, one-line help)) and are imported only when used; names whose module is not
    in this build are left out."""

    class _LazyGroup(click.Group):
        def list_commands(self, ctx):
            return [n for n, (mod, _, _) in registry.items() if importlib.util.find_spec(mod)]

        def get_command(self, ctx, name):
            if name not in registry:
                return None
            mod, attr, _ = registry[name]
            if importlib.util.find_spec(mod) is None:
                return None
            return getattr(importlib.import_module(mod), attr)

        def format_commands(self, ctx, formatter):
            rows = [(n, registry[n][2]) for n in self.list_commands(ctx)]
            if rows:
                with formatter.section(section):
                    formatter.write_dl(rows)

    return _LazyGroup


class Quantity(click.ParamType):
    """A click type that reads ``320nm`` into SI floats of ``unit``."""

    name = "quantity"

    def __init__(self, unit: str, *, positive: bool = False, nonnegative: bool = False):
        self.unit = unit
        self.positive = positive
        self.nonnegative = nonnegative

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            return value
        try:
            return parse_quantity(value, self.unit, name=param.name if param else None,
                                  positive=self.positive, nonnegative=self.nonnegative)
        except AfmcellError as err:
            self.fail(str(err), param, ctx)


class ParamValue(click.ParamType):
    """A click type bound to one :mod:`afmcell.params` definition (unit and range)."""

    name = "quantity"

    def __init__(self, key: str):
        self.key = key
        self.pdef = get_param(key)

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            return self.pdef.check(value)
        try:
            return self.pdef.parse(value)
        except AfmcellError as err:
            self.fail(str(err), param, ctx)


def param_option(key: str, *flags: str, help: str | None = None, default=None, **kw):
    """A ``--flag`` option for parameter ``key`` with its unit, default and source in the help."""
    pdef = get_param(key)
    flags = flags or (f"--{key.replace('_', '-')}",)
    dflt = pdef.default if default is None else default
    unit = pdef.unit or "1"
    text = help or pdef.description
    text = f"{text} [{unit}; default {dflt:g} from {pdef.source}]" if dflt is not None \
        else f"{text} [{unit}]"
    return click.option(*flags, key, type=ParamValue(key), default=dflt, help=text,
                        show_default=False, **kw)


def echo_json(obj) -> None:
    """Write one JSON document to stdout (and nothing else)."""
    click.echo(json.dumps(obj, indent=2, allow_nan=False))


def run_guarded(cli, argv=None) -> int:
    """Run the click group; afmcell errors become one line on stderr and an exit code."""
    try:
        cli.main(args=argv, prog_name="afmcell", standalone_mode=False)
        return 0
    except click.exceptions.Abort:
        click.echo("afmcell: aborted", err=True)
        return 1
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except click.exceptions.Exit as err:
        return err.exit_code
    except AfmcellError as err:
        click.echo(f"afmcell: error: {err}", err=True)
        return err.exit_code
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, as a Unix tool should
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        click.echo("afmcell: interrupted", err=True)
        return 130
    except Exception as err:  # a bug, not bad input: still one line unless debugging
        import os
        if os.environ.get("AFMCELL_DEBUG"):
            raise
        click.echo(f"afmcell: internal error: {type(err).__name__}: {err} "
                   "(set AFMCELL_DEBUG=1 for the traceback)", err=True)
        return 1
