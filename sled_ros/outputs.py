"""Where a command writes: an output path checked before the work (a name the file system takes, in
UTF-8 as a bag's metadata names its files; a folder to go in; a suffix its writer knows; room on
its disk), a write that fails named by its file, and what JSON can hold. No ROS; of the package
only model.units.

    check_output('runs/e1', what='ensemble')          # ConfigError now, not after the work
    check_output('run.png', PLOT_SUFFIXES, 'plot')
    check_room(out, needed_bytes, 'the bag')          # ConfigError when it would not fit
    with writing(path): path.write_text(...)          # an OSError says which file
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import Iterator, Sequence

from .model.units import ConfigError

PLOT_SUFFIXES = ('.png', '.pdf', '.svg')  # what --plot writes (matplotlib's Agg, by the suffix)


def printable(path) -> str:
    """A path as text that prints anywhere: bytes that are not UTF-8 as \\x escapes."""
    return os.fsencode(path).decode('utf-8', 'backslashreplace')


def check_name(path, longest: str | None = None, error: type[Exception] = ConfigError) -> None:
    """`error` for a path the file system would refuse (a name over NAME_MAX bytes, a path over
    PATH_MAX) or that is not valid UTF-8. `longest`: the longest name written inside it (a
    bag's files: <name>_9999.mcap)."""
    text = os.fspath(path)
    try:
        text.encode()
    except UnicodeEncodeError:
        raise error(f'{printable(path)}: a name that is not valid UTF-8 (give one that is)') from None
    absolute = Path(text).absolute()
    shown = f'{text[:60]}...' if len(text) > 60 else text
    path_max = os.pathconf('/', 'PC_PATH_MAX')
    full = str(absolute / longest) if longest else str(absolute)
    if len(full.encode()) >= path_max:  # (before asking the file system anything of it: it would refuse)
        raise error(f'{shown}: a path of {len(full.encode())} bytes{" with its files" if longest else ""}: the file '
                    f'system takes {path_max - 1} at most')
    existing = next((p for p in absolute.parents if _exists(p)), Path('/'))
    name_max = os.pathconf(existing, 'PC_NAME_MAX')
    for part in (*absolute.parts[1:], *([longest] if longest else [])):
        if len(part.encode()) > name_max:
            added = len(longest) - len(absolute.name) if longest and longest.startswith(absolute.name) else 0
            raise error(f'{shown}: a name of {len(part.encode())} bytes ({part[:24]}...): the file system takes '
                        f'{name_max} at most' + (f' (its files add {added} to its name)' if added else ''))


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # a name too long for the file system, say: not there
        return False


def check_output(path, suffixes: Sequence[str] | None = None, what: str = 'file', fresh: bool = False) -> Path:
    """The path an output goes to, checked before the work: its name (check_name), its folder,
    its suffix (one of `suffixes`, if given) and, with `fresh`, that nothing is there yet."""
    check_name(path)
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f'{path}: a {what} is written as {", ".join(suffixes)}, not '
                          f'{path.suffix.lower() or "a name without a suffix"!r}')
    if not path.parent.is_dir():
        raise ConfigError(f'{path}: no folder {path.parent} to write the {what} into')
    if fresh and (path.exists() or path.is_symlink()):
        raise ConfigError(f'{path}: exists already; nothing is overwritten')
    return path


def _folder_of(path) -> Path:
    """The nearest folder of `path` that exists (the disk it would go to)."""
    path = Path(path)
    return next((p for p in (path.parent, *path.parent.parents) if _exists(p)), Path('.'))


def free_bytes(path) -> int:
    """The free space [bytes] of the disk `path` would go to."""
    import shutil
    return shutil.disk_usage(_folder_of(path)).free


def check_room(out, needed: int, what: str = 'the bag') -> None:
    """ConfigError, before the work, when `what` would not fit in the free space of its disk."""
    free = free_bytes(out)
    if needed > free:
        raise ConfigError(f'{out}: {what} would take about {needed / 1e6:.2g} MB and {_folder_of(out)} has '
                          f'{free / 1e6:.2g} MB free')


@contextlib.contextmanager
def writing(path) -> Iterator[None]:
    """An OSError inside (a full disk, say) names `path` when it names no file of its own."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None:
            exc.filename = os.fspath(path)
        raise


def json_safe(value):
    """`value` with every non-finite float as None: what JSON can hold."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
