"""sled_ros: ROS 2 emulation of a rocket sled's lateral/yaw and vertical/pitch telemetry."""

import os

# The models' matrices are 8 x 8: BLAS threads only spin and steal the cores that the
# integrator and a sweep's worker processes need (measured: 3x slower with two workers).
# Effective when sled_ros is imported before numpy (the commands, the nodes, the workers).
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

__version__ = '0.4.0'
