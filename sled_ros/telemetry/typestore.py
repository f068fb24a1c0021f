"""rosbags' type stores for the project (rosbags only, no ROS): `TYPESTORE`, the project's own
message types, and `for_type`, which gives it or, for any other type, rosbags' whole Kilted
store.

Building the whole Kilted store costs a process about 85 ms (rosbags defines its some 400
types, through every distribution's store before Kilted), more than `sled analyze` leaves
for it. The project's types, and the types they contain, are taken from it once and kept in
a cache beside this file, named by the project's type names and the installed rosbags' Kilted
module; a process then registers only those into an empty store (some 20 ms). The telemetry's
templates are kept the same way (`serialized`).
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path
from typing import Any, Callable

import rosbags.typesys
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from .topics import IMU_TYPE, TOPIC_TYPES

PROJECT_TYPES = tuple(sorted(set(TOPIC_TYPES.values()) | {IMU_TYPE}))
_KILTED = Path(rosbags.typesys.__file__).parent / 'stores' / 'ros2_kilted.py'
_whole: Typestore | None = None


def kilted() -> Typestore:
    """rosbags' whole Kilted store, built at the first call."""
    global _whole
    if _whole is None:
        _whole = get_typestore(Stores.ROS2_KILTED)
    return _whole


def contained(store: Typestore, names) -> dict:
    """The field definitions of `names` and of every type their fields contain, from `store`."""
    found: dict = {}

    def visit(name):
        if name not in found:
            found[name] = store.fielddefs[name]
            for _, desc in found[name][1]:
                walk(desc)

    def walk(desc):
        kind, rest = desc
        if kind == Nodetype.NAME:
            visit(rest)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            walk(rest[0])

    for name in names:
        visit(name)
    return found


def _key(*parts) -> str:
    """A name for what depends on `parts` and on the installed rosbags' Kilted module."""
    stat = _KILTED.stat()
    text = ' '.join(map(str, (PROJECT_TYPES, _KILTED, stat.st_mtime_ns, stat.st_size, *parts)))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cached(name: str, make: Callable[[], Any]) -> Any:
    """make()'s result, kept pickled beside this file as `name` for the next process; made
    again wherever the cache cannot be read (or, then, not written: made each time)."""
    cache = Path(__file__).parent / '__pycache__' / f'{name}.pickle'
    try:
        return pickle.loads(cache.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError):
        pass
    value = make()
    import tempfile  # (here: a process that finds the cache never writes one)
    try:  # whole or not at all: another process may be reading it
        cache.parent.mkdir(exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=cache.parent, delete=False) as part:
            part.write(pickle.dumps(value))
        os.replace(part.name, cache)
    except OSError:
        pass
    return value


def serialized(msg, msgtype: str) -> bytes:
    """TYPESTORE.serialize_cdr of a message, from the cache when this very message (its repr)
    was serialized before: rosbags generates each type's serializer at its first use, most of
    what building the telemetry's templates costs a process."""
    return cached(f'message-{_key(msgtype, repr(msg))}', lambda: bytes(TYPESTORE.serialize_cdr(msg, msgtype)))


def _project_store() -> Typestore:
    store = get_typestore(Stores.EMPTY)
    store.register(cached(f'types-{_key()}', lambda: contained(kilted(), PROJECT_TYPES)))
    return store


TYPESTORE = _project_store()


def for_type(msgtype: str) -> Typestore:
    """TYPESTORE if it knows msgtype, else rosbags' whole Kilted store."""
    return TYPESTORE if msgtype in TYPESTORE.fielddefs else kilted()
