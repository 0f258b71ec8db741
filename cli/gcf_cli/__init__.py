"""The ``gcf`` command line: the training commands (`gcf_train.cli`) and the export commands
(`gcf_export.cli`) on one app. It lives apart from both packages so that neither imports the
other's commands: `gcf_export` depends on `gcf_train`, never the reverse.

Every command keeps the conventions of `gcf_rt.command_line`: ``-h``, ``--version``, one error
line ``gcf: error: ...``, exit 2 for bad input and 64 for a usage error.
"""
from __future__ import annotations

import functools
from typing import Callable

import typer

from gcf_export import cli as export_commands
from gcf_rt.command_line import HELP_OPTIONS, bad_input_exits, run_app, version_option
from gcf_train import cli as train_commands

PROG = "gcf"


def _clean_errors(command: Callable) -> Callable:
    """Bad input ends in one line on stderr and exit code 2, never a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        with bad_input_exits(PROG):
            return command(*args, **kwargs)

    return wrapper


def _typer(help_text: str) -> typer.Typer:
    return typer.Typer(add_completion=False, no_args_is_help=True, help=help_text,
                       context_settings=HELP_OPTIONS, pretty_exceptions_show_locals=False)


app = _typer("GContextFormer: train, evaluate and export trajectory predictors.")
data_app = _typer("Data tools.")
app.add_typer(data_app, name="data")
for name, command in (("train", train_commands.train), ("eval", train_commands.evaluate),
                      ("export", export_commands.export_command),
                      ("calibration", export_commands.calibration_command)):
    app.command(name)(_clean_errors(command))
data_app.command("synth")(_clean_errors(train_commands.synth))


@app.callback()
def _options(show_version: bool = version_option(PROG)) -> None:
    """GContextFormer: train, evaluate and export trajectory predictors."""


def main() -> None:
    """The ``gcf`` entry point."""
    run_app(app, PROG)
