"""Numba kernels built ahead of time (numba.pycc) into extension modules that a process loads
without numba, and found again by the source they were built from. Imports numpy; numba only
in `build` (the set-up: sled_ros.warmup)."""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import warnings
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

JIT_ONLY = 'SLED_ROS_JIT'  # set (to 1) in the environment: always numba's compiler, never a build


class Build:
    """The ahead-of-time build of the kernels `exports` ({name: numba signature}) of one source
    file, in a module `prefix`_<hash>: the hash is of the source, numpy's version, the
    interpreter's and the signatures, so that a build of other code is never loaded."""

    def __init__(self, prefix: str, source: str | Path, exports: Mapping[str, str]):
        self.prefix, self.source, self.exports = prefix, Path(source).resolve(), dict(exports)

    def module(self) -> tuple[str, Path]:
        """(module name, file), in numba's cache directory (NUMBA_CACHE_DIR, else __pycache__
        beside the source)."""
        key = hashlib.sha256(self.source.read_bytes())
        key.update(f'{np.__version__} {sys.version} {sorted(self.exports.items())}'.encode())
        name = f'{self.prefix}_{key.hexdigest()[:16]}'
        folder = Path(os.environ.get('NUMBA_CACHE_DIR') or self.source.parent / '__pycache__')
        return name, folder / (name + importlib.machinery.EXTENSION_SUFFIXES[0])

    def file(self) -> Path | None:
        """The build to load: its own (module()), else an installed copy's of the same name on
        sys.path (its name says it is of this very source: `colcon test` imports the source
        tree, whose build is in the installed package). None without one, or with JIT_ONLY set."""
        if os.environ.get(JIT_ONLY):
            return None
        own = self.module()[1]
        if own.is_file() or os.environ.get('NUMBA_CACHE_DIR'):
            return own if own.is_file() else None
        package = self.source.parent.relative_to(Path(__file__).resolve().parent.parent.parent)
        for entry in sys.path:
            found = Path(entry or '.') / package / '__pycache__' / own.name
            if found.is_file():
                return found
        return None

    def load(self):
        """The built module, or None (no build of this source, one that does not load, or
        JIT_ONLY set)."""
        path = self.file()
        if path is None:
            return None
        name = self.module()[0]
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        try:
            module = importlib.util.module_from_spec(importlib.util.spec_from_file_location(name, path, loader=loader))
            loader.exec_module(module)
        except ImportError:  # a file cut short, say: numba's compiler is as good, only slower to load
            return None
        return module

    def build(self, functions: Mapping[str, Callable]) -> None:
        """Build each export from its Python function for this machine's CPU into module()'s
        file, replacing builds of other versions of the source. Raises where no build can be
        made (no C compiler)."""
        import tempfile  # (here: every command loads a build, only the set-up makes one)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # pycc is pending deprecation since numba 0.57; numba is pinned
            from numba.pycc import CC
        name, path = self.module()
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=path.parent) as scratch:
            cc = CC(name)
            cc.output_dir, cc.target_cpu = scratch, 'host'
            for export, signature in self.exports.items():
                cc.export(export, signature)(functions[export])
            cc.compile()
            os.replace(os.path.join(scratch, path.name), path)  # whole or not at all: another process may load it
        for old in path.parent.glob(f'{self.prefix}_*'):  # files only: the scratch folder is tmp*
            if old != path:
                old.unlink()
