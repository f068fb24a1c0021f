"""rosbag2 bags: the project's only bag code (rosbags for writing; no analysis).

    from sled_ros.bag import Bag, BagWriter, BagError, repair

`writer.py` writes (split files, flush, QoS metadata) through `fast_storage.py`, the one
module that relies on rosbags' internals; `reader.py` reads complete and cut-short bags;
`repair.py` completes a cut-short one; `paths.py` checks a new bag's path. Every name but
BagError loads with its first use: catching BagError imports no numpy, and reading a bag does
not import rosbags' writer.
"""

from .errors import BagError

_LATER = {'Bag': 'reader', 'Topic': 'reader', 'repair': 'repair', 'BagWriter': 'writer', 'STORAGES': 'writer',
          'add_custom_data': 'writer'}


def __getattr__(name: str):
    if name in _LATER:
        import importlib
        value = getattr(importlib.import_module(f'.{_LATER[name]}', __name__), name)
        globals()[name] = value  # kept: `repair` the function, not the module its import just set here
        return value
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

__all__ = ['Bag', 'BagError', 'BagWriter', 'STORAGES', 'Topic', 'add_custom_data', 'repair']
