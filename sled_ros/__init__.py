"""sled_ros: ROS 2 emulation of a rocket sled's lateral/yaw and vertical/pitch telemetry.

The commands' library (no ROS): `sled_ros.run`, `modes`, `analyze`, `compare`, `srs`, `sweep`,
`ensemble`, `import_recording`, `export_bag` (sled_ros.api; `sled_ros.api.identify` too, the package
`sled_ros.identify` having its name); they load on first use. No module of the package has one
of their names (grids.py and ensembles.py hold the sweeps' and the ensembles' work).
"""

import os

# The models' matrices are 8 x 8: BLAS threads only spin and steal the cores that the
# integrator and a sweep's worker processes need (docs/performance.md).
# Effective when sled_ros is imported before numpy (the commands, the nodes, the workers).
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

__version__ = '0.4.0'
_API = ('run', 'modes', 'analyze', 'compare', 'srs', 'sweep', 'ensemble', 'import_recording', 'export_bag')
__all__ = ['__version__', *_API]


def __getattr__(name):
    if name in _API:
        from . import api
        return getattr(api, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
