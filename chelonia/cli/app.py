"""The chelonia command line (typer + rich): the commands by verb (one module each), and `run`, which
turns every failure into one line and an exit code. Every command has --json; the global options
--home DIR and --init may stand before or after the subcommand."""

from __future__ import annotations

import signal
import sqlite3
import sys
import threading
from pathlib import Path
from typing import Optional

import typer

try:  # typer >= 0.20 carries its own copy of click
    from typer._click.exceptions import ClickException
except ImportError:
    from click.exceptions import ClickException

from typer.core import TyperOption

from chelonia.cli import codesign, compare, demo, design, evaluate, export, hardware, learn, logs, migrate
from chelonia.cli.common import STATE
from chelonia.cli.output import console, error_line
from chelonia.errors import Stopped, UserError
from chelonia.version import __version__

_value_type = TyperOption.display_type_rich


def _flag_type(self: TyperOption, ctx) -> str | None:
    """No type after a flag (or a counted flag, -vv) in the rich help: it takes no value (typer 0.2x shows
    `<bool>` there, its plain help shows nothing)."""
    return None if self.is_flag or self.count else _value_type(self, ctx)


TyperOption.display_type_rich = _flag_type  # type: ignore[method-assign]

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Design, fabricate and teach laminate crawling robots inspired by sea turtles.",
)
design_app = typer.Typer(no_args_is_help=True, help="Generate and inspect tagged designs.")
fin_app = typer.Typer(no_args_is_help=True, help="The fin library.")
hardware_app = typer.Typer(no_args_is_help=True, help="The real robot: servos and camera.")
policy_app = typer.Typer(no_args_is_help=True, help="Learned policies as files.")
export_app = typer.Typer(no_args_is_help=True, help="The ledger's records as files for other tools.")
app.add_typer(design_app, name="design")
app.add_typer(fin_app, name="fin")
app.add_typer(hardware_app, name="hardware")
app.add_typer(policy_app, name="policy")
app.add_typer(export_app, name="export")
design_app.command("new")(design.design_new)
design_app.command("label")(design.design_label)
design_app.command("list")(design.design_list)
design_app.command("show")(design.design_show)
design_app.command("diff")(design.design_diff)
design_app.command("params")(design.design_params)
fin_app.command("list")(design.fin_list)
app.command("learn")(learn.learn_cmd)
app.command("runs")(learn.runs_cmd)
app.command("codesign")(codesign.codesign_cmd)
app.command("studies")(codesign.studies_cmd)
app.command("eval")(evaluate.eval_cmd)
policy_app.command("export")(evaluate.policy_export)
export_app.command("runs")(export.export_runs)
app.command("play")(evaluate.play_cmd)
app.command("compare")(compare.compare_cmd)
app.command("demo")(demo.demo_cmd)
hardware_app.command("check")(hardware.hardware_check)
hardware_app.command("scan")(hardware.hardware_scan)
app.command("migrate")(migrate.migrate_cmd)


def _print_version(wanted: bool) -> None:
    if wanted:
        console.print(f"chelonia {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _global(
    home: Optional[Path] = typer.Option(None, "--home", help="home folder (default $CHELONIA_HOME or ./outputs)"),
    init: bool = typer.Option(False, "--init", help="create the home folder with its parent folders if need be"),
    version: bool = typer.Option(
        False, "--version", is_eager=True, callback=_print_version, help="print the version and exit"
    ),
    verbose: int = typer.Option(
        0,
        "-v",
        "--verbose",
        count=True,
        show_default=False,
        help="log to stderr: -v runs and the robot's bus, -vv every bus packet",
    ),
    log_file: Optional[Path] = typer.Option(
        None, "--log-file", help="append the debug log (a robot session's bus traffic and all) to this file"
    ),
) -> None:
    STATE["home"] = home
    STATE["init"] = init
    logs.configure(verbose, log_file)


STOPPED_BY: list[int] = []  # the stop signal this process received, if any


def _stop_on_signal(signum: int, frame) -> None:
    STOPPED_BY.append(signum)
    raise Stopped(signum)


def _install_stop_signals() -> None:
    """SIGTERM and SIGHUP stop a command as Ctrl-C does (the run is recorded as interrupted, the robot
    goes limp); a signal that is ignored (SIGHUP under nohup) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _stop_on_signal)


def _not_utf8(args: list[str]) -> str | None:
    for a in args:
        try:
            a.encode("utf-8")
        except UnicodeEncodeError:
            return a.encode("utf-8", "backslashreplace").decode("utf-8")
    return None


def globals_first(args: list[str]) -> list[str]:
    """`args` with the global options (--home DIR, --home=DIR, --init) moved before the subcommand, so
    `chelonia runs --home DIR` means `chelonia --home DIR runs`; nothing after `--` is moved."""
    front: list[str] = []
    rest: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--":
            rest.extend(args[i:])
            break
        if a == "--home" and i + 1 < len(args):
            front += args[i : i + 2]
            i += 2
            continue
        (front if a == "--init" or a.startswith("--home=") else rest).append(a)
        i += 1
    return front + rest


def run(args: list[str]) -> int:
    """The command line on `args`: the exit code; every failure one line on stderr, never a traceback."""
    _install_stop_signals()
    try:
        bad = _not_utf8(args)
        if bad is not None:
            raise UserError(f"argument {bad!r} is not valid UTF-8 text")
        STATE.update(home=None, init=False)
        code = app(args=globals_first(list(args)), standalone_mode=False, prog_name="chelonia")
        if code == 130 and STOPPED_BY:  # typer turns every KeyboardInterrupt into 130
            return 128 + STOPPED_BY[-1]
        return code if isinstance(code, int) else 0
    except ClickException as e:
        if type(e).__name__ != "NoArgsIsHelpError":  # that one has printed the help already
            from chelonia.cli.option_errors import unreadable_value_line

            error_line(unreadable_value_line(e, args) or e.format_message())
        return e.exit_code
    except UserError as e:
        error_line(e)
        return 2
    except Stopped as e:
        error_line(e)
        return e.exit_code
    except (KeyboardInterrupt, typer.Abort):
        error_line("interrupted")
        return 130
    except sqlite3.DatabaseError as e:
        error_line(f"ledger: {e}")
        return 2
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        error_line(f"{where}{e.strerror or e}")
        return 2
    finally:
        logs.reset()


def main() -> None:
    code = run(sys.argv[1:])
    try:
        sys.stdout.flush()
    except OSError:  # a closed pipe (`chelonia runs | head`)
        pass
    sys.exit(code)


if __name__ == "__main__":
    main()
