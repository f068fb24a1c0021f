"""Units, constants and the configuration error of the model (imports nothing of the project).

The 1961 paper is in ft, lb and slug; the code is SI. `ConfigError` lives here, not in
`parameters.py`, so that every module of the model can raise it without importing the
parameter table; MACHINE_ERRORS beside it: the errors that are the machine's, not the input's.
"""

import errno

FT = 0.3048  # m
LB = 4.4482216  # N
SLUG = 14.593903  # kg
LB_PER_FT = LB / FT  # N/m
G = 9.80665  # standard gravity [m/s^2]


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the file and the key."""


# errors of the machine rather than of the input: a full disk, a quota, an I/O error, a
# read-only file system (exit status 1, not 2: docs/interface.md)
MACHINE_ERRORS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS})
