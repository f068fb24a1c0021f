"""Compile the integrator once so that numba's on-disk cache is warm: `python -m sled_ros.model.warmup`."""

import time

from .simulation import Simulation


def main() -> None:
    start = time.perf_counter()
    Simulation(model='both').advance(3)
    print(f'sled_ros: integrator compiled and cached in {time.perf_counter() - start:.1f} s')


if __name__ == '__main__':
    main()
