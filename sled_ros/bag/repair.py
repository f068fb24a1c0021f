"""Repairing a bag cut short by a crash: its readable messages rewritten into a complete bag."""

from __future__ import annotations

import shutil
from pathlib import Path

from ..telemetry.qos import TOPIC_QOS
from .errors import BagError
from .reader import Bag, parse_qos


def repair(path: str | Path) -> Path:
    """Make a cut-short bag complete: its readable messages are rewritten by rosbags into a
    new bag at `path`; the original is kept beside it as `<path>.orig`. Returns that path.
    BagError, with nothing changed or left behind, for a bag with no whole message to keep (an
    empty or header-only file) or one that cannot be read or written."""
    from .writer import BagWriter  # rosbags' writer: not loaded by commands that only read
    path = Path(path)
    bag = Bag(path)
    storage = 'sqlite3' if bag.files[0].suffix == '.db3' else 'mcap'
    original = path.with_name(path.name + '.orig')
    if original.exists():
        raise BagError(f'{original}: exists already; move it away first')
    if not any(True for _ in bag.messages()):
        raise BagError(f'{path}: no whole message in it: nothing to repair (left as it is)')
    workdir = path.with_name(f'.{path.name}.repairing')
    shutil.rmtree(workdir, ignore_errors=True)
    fresh = workdir / path.name  # rosbags names the storage file after the folder
    try:
        with BagWriter(fresh, storage=storage) as out:
            for name, info in bag.topics.items():
                out.add_topic(name, info.msgtype, parse_qos(info.offered_qos) or TOPIC_QOS.get(name))
            for topic, stamp, raw in bag.messages():
                out.write(topic, stamp, raw)
    except BaseException:  # a full disk, a corrupt file, Ctrl-C: the half-made copy goes, the bag stays
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    path.rename(original)
    fresh.rename(path)
    workdir.rmdir()
    return original
