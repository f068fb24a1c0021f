"""A bag's path checked before anything is made or imported (imports only the outputs' checks):
what `sled run` and `sled import` refuse at once, and BagWriter again."""

from __future__ import annotations

from pathlib import Path

from ..outputs import check_name
from .errors import BagError


def check_bag_path(path: Path, storage: str) -> None:
    """BagError, before anything is made, for a path whose folder or files the file system would
    refuse (a bag's files are named after its folder: <name>_<n>.<ext>)."""
    check_name(path, f'{path.name}_9999.{"db3" if storage == "sqlite3" else storage}', BagError)
