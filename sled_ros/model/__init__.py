"""The physics of the sled (numpy/numba, no ROS): units, parameters, profile, rails, equations
of motion, simulation, instruments. Its names load when first used, so that a command that
needs only the units or the channel names does not compile the integrator."""

import importlib

_NAMES = {'ConfigError': 'units', 'load_config': 'parameter_files', 'resolve': 'parameters',
          'MODELS': 'simulation', 'Block': 'simulation', 'Simulation': 'simulation', 'Status': 'simulation'}
__all__ = list(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(f'.{_NAMES[name]}', __name__), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
