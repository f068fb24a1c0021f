"""`python -m sled_ros.cli`: the `sled` command, as the console script starts it."""

import sys

from . import main

sys.exit(main())
