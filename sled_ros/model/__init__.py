"""The physics of the sled (numpy/numba, no ROS): parameters, profile, rails, equations of motion."""

from .parameters import ConfigError, load_config, resolve
from .simulation import MODELS, Block, Simulation, Status

__all__ = ['ConfigError', 'load_config', 'resolve', 'MODELS', 'Block', 'Simulation', 'Status']
