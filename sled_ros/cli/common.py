"""What every `sled` command shares: bad input as one line and status 2, --set, JSON, warnings,
progress bars. Imports only the library's rooms and no numerics."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from typing import Any, Sequence

from ..interrupt import signal_name
from ..outputs import json_safe

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f'{self.prog}: {message}')


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """NAME=VALUE pairs; VALUE is read as YAML (numbers as ROS reads them, booleans, strings)."""
    if not items:
        return {}
    import yaml

    from ..model.parameter_files import load_yaml
    out = {}
    for item in items or ():
        name, sep, value = item.partition('=')
        if not sep or not name:
            raise UsageError(f'--set {item!r}: expected NAME=VALUE')
        try:
            out[name.strip()] = load_yaml(value)
        except yaml.YAMLError:
            raise UsageError(f'--set {item!r}: cannot read the value') from None
    return out


def emit_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2))


def warn_cut(result) -> None:
    """A bag read that ends before its run did says so, whatever else is printed."""
    if result.get('cut_short'):
        print(f'warning: {result["cut_short"]}: what follows is of that part', file=sys.stderr)


@contextlib.contextmanager
def bad_input():
    """The library's ConfigError and BagError as one line and status 2."""
    from ..bag import BagError
    from ..model.units import ConfigError
    try:
        yield
    except (ConfigError, BagError) as exc:
        raise UsageError(str(exc)) from None


def fraction(text: str, option: str) -> float:
    """'5%' or '0.05' as 0.05."""
    try:
        value = float(text[:-1]) / 100 if text.endswith('%') else float(text)
    except ValueError:
        raise UsageError(f'{option} {text!r}: expected a percentage (5%) or a fraction (0.05)') from None
    return value


def bar(line, state: dict, what: str):
    """progress(done, total) drawing a bar of runs on `line`, with the time left."""
    def show(done: int, total: int) -> None:
        state['done'] = done
        elapsed = time.monotonic() - state['start']
        left = elapsed / max(done - state['first'], 1) * (total - done)
        drawn = '#' * int(30 * done / total)
        line.show(f'  [{drawn:<30}] {done}/{total} {what}, {elapsed:.1f} s, {left:.1f} s left', final=done == total)
    return show


def interrupted(exc: KeyboardInterrupt) -> str:
    return f'interrupted ({signal_name(exc)})'
