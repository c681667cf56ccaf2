"""The regression database of a long-running service (the calibration node).

Connected at start-up, and again on the next use after a failure: an
unreachable database does not stop the service, it is reported (``problem``,
without credentials: the error's text masks them) and each use that needs it
raises the caller's error with that reason. What the pre-mission procedure
needs is here as the callables it takes (``store``, ``extrapolate``,
``stored_terms``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from theodolite_comp.database.core import RegressionDatabase
from theodolite_comp.errors import DatabaseError, EstimationError
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.regression_history import StoredTerm

UNREACHABLE = "database unreachable"


class ServiceConnection:
    """One connection, made when needed (see the module docstring)."""

    def __init__(self, url: Callable[[], str], report: Callable[[str], object]) -> None:
        """``url``: the database's URL now (a parameter); ``report``: says a failed connection."""
        self._url = url
        self._report = report
        self._db: RegressionDatabase | None = None
        self._db_url = ""
        self.problem = ""

    def connect(self) -> bool:
        """Connect if not connected, or connected to another URL than the one now given;
        False (``problem`` says why) when it cannot."""
        url = self._url()
        if self._db is not None and url == self._db_url:
            return True
        self.close()  # (a changed database_url: the next use connects to the new one)
        try:
            self._db = RegressionDatabase(url).__enter__()
            self._db_url = url
        except DatabaseError as err:
            self.problem = str(err)
            self._report(f"regression database unreachable: {err}")
            return False
        self.problem = ""
        return True

    def _connected(self, error: type[Exception], what: str = UNREACHABLE) -> RegressionDatabase:
        if not self.connect():
            raise error(f"{what}: {self.problem}")
        assert self._db is not None
        return self._db

    def latest_in_force(self) -> CalibrationRecord | None:
        """The result in force, if connected (a failure is kept in ``problem``)."""
        if self._db is None or not self.connect():
            return None
        try:
            return self._db.latest_in_force()
        except DatabaseError as err:
            self.problem = str(err)
            return None

    def store(self, record: CalibrationRecord, *, campaign: str, run: str) -> None:
        """Store a record; DatabaseError when the database cannot be reached."""
        self._connected(DatabaseError).store(record, campaign=campaign, run=run)

    def extrapolate(self, ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        """Eq. 14 at (Ks, power-on duration); EstimationError without a database."""
        db = self._connected(EstimationError, f"no extrapolation: {UNREACHABLE}")
        return db.extrapolate(ks, power_on_s).at(ks)

    def stored_terms(self, ks: float, power_on_s: float | None) -> Mapping[str, StoredTerm]:
        """The stored results' motion terms at (Ks, power-on duration)."""
        return self._connected(EstimationError).stored_terms(ks, power_on_s)

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None
