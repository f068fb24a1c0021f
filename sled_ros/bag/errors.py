"""BagError: a bag that cannot be written or read (imports nothing)."""


class BagError(RuntimeError):
    """A bag that cannot be written or read; the message names the path."""
