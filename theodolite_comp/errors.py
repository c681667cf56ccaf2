"""Typed exceptions, one per subsystem, each naming what was wrong and where."""


class TheodoliteCompError(Exception):
    """Base of every error this package raises on purpose."""


class InputError(TheodoliteCompError, ValueError):
    """An argument is missing, of the wrong shape, not finite or out of range.

    The message names the argument and what was expected.
    """


class EstimationError(TheodoliteCompError):
    """The data cannot determine a requested estimate (too few samples, singular)."""


class EmptySegmentError(EstimationError):
    """A segment of the segmented dual regression (Eq. 8) has too few samples."""


class GeodesyError(TheodoliteCompError):
    """A geodetic computation got positions it cannot use."""


class ConfigError(TheodoliteCompError, ValueError):
    """The parameter file is missing a key or holds a value of the wrong kind."""


class DatabaseError(TheodoliteCompError):
    """The regression database is unreachable, of another schema, or refused a write."""


class BagError(TheodoliteCompError):
    """A rosbag2 is missing, truncated, corrupt or lacks the topics needed."""
