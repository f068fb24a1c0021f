"""The `sled` command: a table of commands, each module holding its commands' options and printing
around `sled_ros.api` (docs/interface.md).

Bad input (missing file, unknown parameter, invalid value, bad arguments) prints one line
on stderr and exits with status 2; nothing prints a traceback for it.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Sequence

from ..interrupt import exit_status, terminate_as_interrupt
from ..outputs import printable
from ..ros_env import clean_stale_shared_memory
from . import live, outside, recorded, simulate
from .common import EXIT_BAD_INPUT, Parser, UsageError, interrupted

COMMANDS = (simulate.add_run, simulate.add_modes, recorded.add_analyze, simulate.add_sweep, simulate.add_ensemble,
            recorded.add_compare, recorded.add_srs, outside.add_import, outside.add_export, recorded.add_bag, recorded.add_identify,
            live.add_play, live.add_demo)  # the table of commands, in --help's order


def build_parser() -> argparse.ArgumentParser:
    """The `sled` command's parser: a subparser a command, each added by its module's function
    (in the order `sled --help` lists them)."""
    parser = Parser(prog='sled', description='Rocket-sled telemetry emulation: offline commands.')
    sub = parser.add_subparsers(dest='command', parser_class=Parser)
    sub.required = True
    for add in COMMANDS:
        add(sub)
    return parser


def _refuse_empty(args) -> None:
    """An option given as '' (`--fit ""`, `--out ""`) is a mistake, not a default: no option of
    any command means anything by an empty value."""
    for name, value in vars(args).items():
        if value == '' or (isinstance(value, list) and '' in value):
            raise UsageError(f'--{name.replace("_", "-")} "": an empty value; leave the option out for its default')


def main(argv: Sequence[str] | None = None) -> int:
    # a file name that is not UTF-8 prints as its bytes, as ls prints it, instead of raising
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, 'reconfigure'):
            stream.reconfigure(errors='surrogateescape' if stream is sys.stdout else 'backslashreplace')
    terminate_as_interrupt()
    clean_stale_shared_memory()  # what a killed process of DDS left, whatever the command
    try:
        args = build_parser().parse_args(argv)
        _refuse_empty(args)
        status = args.func(args)
        sys.stdout.flush()  # a reader that has gone shows here, inside the handlers below
        return status
    except UsageError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        print(interrupted(exc), file=sys.stderr)
        return exit_status(exc)
    except BrokenPipeError:
        # the reader of the output has gone (`sled bag info BAG | head -1`): stop quietly, as
        # Unix tools do; what is still buffered goes nowhere instead of raising at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a tool ended by the pipe
    except OSError as exc:  # the machine, not the input: a full disk, a folder gone
        name = printable(exc.filename) if exc.filename else ''
        where = f'{name[:240]}{"..." if len(name) > 240 else ""}: ' if name else ''
        what = (exc.strerror or str(exc)).splitlines()[0]  # (h5py's errors: its internals on the lines after)
        if isinstance(exc, FileExistsError):  # made by another command in the meantime: the input's
            print(f'error: {where}exists already; nothing is overwritten', file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f'error: {where}{what}', file=sys.stderr)
        return EXIT_BAD_INPUT if exc.errno == errno.ENAMETOOLONG else 1
