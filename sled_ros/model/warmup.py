"""Compile the integrator once, at set-up: `python -m sled_ros.model.warmup` builds `advance`
ahead of time (numba.pycc: an extension module a process loads without numba) and warms
numba's on-disk cache, the fallback where that build is missing."""

import os
import tempfile
import time
import warnings

from . import dynamics as dyn
from .simulation import Simulation


def build_ahead_of_time() -> None:
    """Build `advance` for this machine's CPU into dyn.ahead_of_time_module()'s file, replacing
    builds of other versions of the source. Raises where no build can be made (no C compiler)."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')  # pycc is pending deprecation since numba 0.57; numba is pinned
        from numba.pycc import CC
    name, path = dyn.ahead_of_time_module()
    path.parent.mkdir(parents=True, exist_ok=True)
    kernels = dyn._compiled()
    with tempfile.TemporaryDirectory(dir=path.parent) as scratch:
        cc = CC(name)
        cc.output_dir, cc.target_cpu = scratch, 'host'
        cc.export('advance', dyn.ADVANCE_SIGNATURE)(kernels['advance'].py_func)
        cc.compile()
        built = os.path.join(scratch, path.name)
        os.replace(built, path)  # whole or not at all: another process may be loading it
    for old in path.parent.glob('sled_kernel_*'):  # files only: the scratch folder is tmp*
        if old != path:
            old.unlink()


def main() -> None:
    start = time.perf_counter()
    try:
        build_ahead_of_time()
        built = f'built ahead of time in {time.perf_counter() - start:.1f} s'
    except Exception as exc:  # noqa: BLE001 - any failure leaves numba's compiler, which needs no build
        built = f'not built ahead of time ({type(exc).__name__}: {exc}); numba compiles it in each process'
    start = time.perf_counter()
    Simulation(model='both').advance(3)  # numba's cache: in this process, the kernels are numba's
    print(f'sled_ros: integrator {built}; numba cache warmed in {time.perf_counter() - start:.1f} s')


if __name__ == '__main__':
    main()
