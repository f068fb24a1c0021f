"""rosbag2 bags: the project's only bag code (rosbags and the mcap library; no analysis).

    from sled_ros.bag import Bag, BagWriter, BagError, repair

`writer.py` writes (split files, flush, QoS metadata) through `fast_storage.py`, the one
module that relies on rosbags' internals; `reader.py` reads complete and cut-short bags;
`repair.py` completes a cut-short one.
"""

from .errors import BagError
from .reader import Bag, Topic
from .repair import repair
from .writer import STORAGES, BagWriter

__all__ = ['Bag', 'BagError', 'BagWriter', 'STORAGES', 'Topic', 'repair']
