"""Compile the kernels once, at set-up: `python -m sled_ros.warmup` builds the integrator's
`advance` and the SRS filter bank ahead of time (numba.pycc: extension modules a process loads
without numba) and warms numba's on-disk cache, the fallback where a build is missing."""

import time

from .model import dynamics as dyn
from .model.simulation import Simulation


def build_ahead_of_time() -> None:
    """Build `advance` (dynamics.BUILD) and the SRS bank (analysis.srs_kernel.BUILD) for this
    machine's CPU. Raises where no build can be made (no C compiler)."""
    from .analysis import srs_kernel
    dyn.BUILD.build({'advance': dyn._compiled()['advance'].py_func})
    srs_kernel.BUILD.build({'bank_extremes': srs_kernel.bank_extremes})


def main() -> None:
    start = time.perf_counter()
    try:
        build_ahead_of_time()
        built = f'and SRS bank built ahead of time in {time.perf_counter() - start:.1f} s'
    except Exception as exc:  # noqa: BLE001 - any failure leaves numba's compiler, which needs no build
        built = f'not built ahead of time ({type(exc).__name__}: {exc}); numba compiles it in each process'
    start = time.perf_counter()
    Simulation(model='both').advance(3)  # numba's cache: in this process, the kernels are numba's
    print(f'sled_ros: integrator {built}; numba cache warmed in {time.perf_counter() - start:.1f} s')


if __name__ == '__main__':
    main()
