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


class DatabaseConfigError(DatabaseError, ValueError):
    """The database URL cannot be used: unparsable, malformed, or an unsupported backend.

    Bad configuration, like `ConfigError` (the command line exits 2 for it).
    """


class DatabaseUnavailableError(DatabaseError):
    """The database cannot be reached or is locked by another writer for now: worth retrying."""


class BagError(TheodoliteCompError):
    """A rosbag2 is missing, truncated, corrupt or lacks the topics needed."""


class OutputError(TheodoliteCompError):
    """An output could not be written (a disk full, an I/O error): the machine's fault, not
    the input's (the command line exits 1 for it); nothing half-written is left."""


class SegmentShortfallError(EmptySegmentError):
    """One or more segments of Eq. 8 cannot give their parameter.

    Attributes:
        shortfalls: One entry per failing segment: (segment name, samples
            selected, samples needed, where targets would fill it).
    """

    def __init__(self, shortfalls: tuple[tuple[str, int, int, str], ...], detail: str) -> None:
        """Build the message from the shortfalls.

        Args:
            shortfalls: (segment, n_samples, min_samples, sectors text) per segment.
            detail: Extra context (selection thresholds, the attitude planned for).
        """
        self.shortfalls = shortfalls
        lines = [
            f"segment {name}: {n} usable sample(s), at least {need} needed; "
            f"targets at (A, E) that would fill it:\n    {where}"
            for name, n, need, where in shortfalls
        ]
        super().__init__(
            "segmented regression (Eq. 8) cannot estimate every parameter. "
            + detail
            + "\n"
            + "\n".join(lines)
        )

    @property
    def segment(self) -> str:
        """The first failing segment's name (e.g. "ErrP_A")."""
        return self.shortfalls[0][0]

    @property
    def n_samples(self) -> int:
        """The first failing segment's usable sample count."""
        return self.shortfalls[0][1]

    @property
    def min_samples(self) -> int:
        """The minimum the first failing segment needed."""
        return self.shortfalls[0][2]


class TransitionError(TheodoliteCompError, RuntimeError):
    """An event that the pre-mission state machine does not accept in its current state.

    The message names the state and the event.
    """
