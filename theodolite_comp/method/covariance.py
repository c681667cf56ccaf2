"""The covariance of a calibration's parameters, named: what a result says of its own precision.

A calibration estimates ErrR, ErrP, ErrH (and, with the extended models, more
parameters); :class:`ParameterCovariance` keeps their covariance matrix with
the parameter names (CONTRACT field names: ``err_roll``, ``err_pitch``,
``err_heading``, ...), so that a record, a message and the compensation that
propagates it to each measurement all read the same matrix. Units are those
of the parameters (rad for angles): the matrix holds rad² and so on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.validation import FloatArray

#: The attitude errors of Eq. 6 under their CONTRACT names, in covariance order.
ATTITUDE_PARAMETERS: tuple[str, str, str] = ("err_roll", "err_pitch", "err_heading")

#: Relative asymmetry tolerated before a matrix is refused as not a covariance.
SYMMETRY_TOLERANCE: float = 1e-9


def correlation_matrix(covariance: ArrayLike) -> FloatArray:
    """Correlations of a covariance matrix (NaN where a variance is zero or not finite)."""
    c = np.asarray(covariance, dtype=np.float64)
    sigma = np.sqrt(np.clip(np.diag(c), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        out: FloatArray = c / np.outer(sigma, sigma)
    return out


@dataclass(frozen=True)
class ParameterCovariance:
    """A covariance matrix over named parameters.

    Attributes:
        parameters: Parameter names, e.g. ``("err_roll", "err_pitch", "err_heading")``.
        matrix: The n x n matrix, row-major, n = len(parameters).
    """

    parameters: tuple[str, ...]
    matrix: tuple[float, ...]

    def __post_init__(self) -> None:
        """Require unique names, a square, finite, symmetric matrix with variances >= 0."""
        names = tuple(self.parameters)
        if not names or len(set(names)) != len(names) or not all(isinstance(n, str) for n in names):
            raise InputError(f"covariance.parameters: expected unique names, got {names!r}")
        try:
            values = tuple(float(v) for v in self.matrix)
        except (TypeError, ValueError) as exc:
            raise InputError(f"covariance.matrix: expected numbers, got {self.matrix!r}") from exc
        n = len(names)
        if len(values) != n * n:
            raise InputError(
                f"covariance.matrix: expected {n}x{n} = {n * n} values for {', '.join(names)}, "
                f"got {len(values)}"
            )
        m = np.array(values).reshape(n, n)
        if not np.all(np.isfinite(m)):
            raise InputError("covariance.matrix: expected finite values")
        scale = float(np.max(np.abs(m))) or 1.0
        if np.max(np.abs(m - m.T)) > SYMMETRY_TOLERANCE * scale:
            raise InputError("covariance.matrix: not symmetric")
        if np.any(np.diag(m) < 0.0):
            raise InputError("covariance.matrix: a variance is negative")
        object.__setattr__(self, "parameters", names)
        object.__setattr__(self, "matrix", values)

    @classmethod
    def of(cls, parameters: Sequence[str], matrix: ArrayLike) -> ParameterCovariance:
        """From names and an n x n array (symmetrized against rounding)."""
        m = np.asarray(matrix, dtype=np.float64)
        m = 0.5 * (m + m.T) if m.ndim == 2 and m.shape[0] == m.shape[1] else m
        return cls(tuple(parameters), tuple(float(v) for v in m.ravel()))

    @property
    def array(self) -> FloatArray:
        """The matrix as an n x n array (a copy)."""
        n = len(self.parameters)
        return np.array(self.matrix, dtype=np.float64).reshape(n, n)

    @property
    def correlation(self) -> FloatArray:
        """The correlation matrix."""
        return correlation_matrix(self.array)

    def sigma(self, name: str) -> float:
        """Standard deviation of one parameter.

        Raises:
            KeyError: no such parameter.
        """
        i = self.parameters.index(name) if name in self.parameters else -1
        if i < 0:
            raise KeyError(name)
        return math.sqrt(max(self.matrix[i * len(self.parameters) + i], 0.0))

    def restricted(self, names: Sequence[str]) -> FloatArray:
        """The sub-matrix of some parameters, in the order given (0 rows for absent ones)."""
        n = len(names)
        out = np.zeros((n, n))
        full = self.array
        index = [self.parameters.index(x) if x in self.parameters else -1 for x in names]
        for a, i in enumerate(index):
            for b, j in enumerate(index):
                if i >= 0 and j >= 0:
                    out[a, b] = full[i, j]
        return out

    def to_json_dict(self) -> dict[str, object]:
        """``{"parameters": [...], "matrix": [[...], ...], "correlation": [[...], ...]}``.

        The correlation is written for people and ignored when read back.
        """
        corr = self.correlation
        n = len(self.parameters)
        return {
            "parameters": list(self.parameters),
            "matrix": [list(self.matrix[i * n : (i + 1) * n]) for i in range(n)],
            "correlation": [
                [None if not math.isfinite(v) else float(v) for v in row] for row in corr
            ],
        }

    @classmethod
    def from_json_dict(cls, data: Mapping[str, object]) -> ParameterCovariance:
        """From :meth:`to_json_dict`'s form.

        Raises:
            InputError: not that form (the message says what is wrong).
        """
        if not isinstance(data, Mapping) or "parameters" not in data or "matrix" not in data:
            raise InputError(
                f"covariance: expected an object with 'parameters' and 'matrix', got {data!r}"
            )
        names, rows = data["parameters"], data["matrix"]
        if not isinstance(names, list) or not isinstance(rows, list):
            raise InputError("covariance: 'parameters' and 'matrix' must be lists")
        flat: list[object] = []
        for row in rows:
            if not isinstance(row, list):
                raise InputError("covariance.matrix: expected a list of rows")
            flat.extend(row)
        if any(isinstance(v, bool) or not isinstance(v, int | float) for v in flat):
            raise InputError("covariance.matrix: expected numbers")
        return cls(tuple(str(n) for n in names), tuple(float(v) for v in flat))  # type: ignore[arg-type]
