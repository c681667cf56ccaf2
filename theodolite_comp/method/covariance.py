"""The covariance of a calibration's parameters, named: what a result says of its own precision.

A calibration estimates ErrR, ErrP, ErrH (and, with the extended models, more
parameters); :class:`ParameterCovariance` keeps their covariance matrix with
the parameter names (CONTRACT field names: ``err_roll``, ``err_pitch``,
``err_heading``, ...), so that a record, a message and the compensation that
propagates it to each measurement all read the same matrix. Units are those
of the parameters (rad for angles): the matrix holds rad² and so on.

The numeric kernels every estimator shares are here too: the rank test of a
design (:func:`rank_deficient`, :func:`null_direction`, one tolerance,
:data:`RANK_RTOL`) and the small-sample correction of a (cluster-)robust
covariance (:func:`cr1_correction`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.validation import FloatArray

#: The attitude errors of Eq. 6 under their CONTRACT names, in covariance order.
ATTITUDE_PARAMETERS: tuple[str, str, str] = ("err_roll", "err_pitch", "err_heading")

#: Relative asymmetry tolerated before a matrix is refused as not a covariance.
SYMMETRY_TOLERANCE: float = 1e-9


#: The rank tolerance: a singular value at most this fraction of the largest counts as zero.
#: Relative, so that it does not depend on the units or the weights of the rows. 1e-12 is
#: above the rounding of an SVD (a design singular in exact arithmetic computes its smallest
#: at 1e-17..1e-15 of the largest in the tests, about sqrt(rows)·eps ≈ 3e-13 at most for the
#: 2·10⁶ rows of a 24 h record) and below any geometry that determines something (10¹² times
#: the noise in the estimates: undetermined whatever the tolerance). It is the one the
#: motion-term Gram matrices had; the Eq. 6 designs, the fusion-weight Jacobian and the
#: in-mission information matrices had 1e-10, and none of theirs in the tests lies between
#: the two, whereas 41 of the Gram matrices the motion-term tests solve do.
RANK_RTOL: float = 1e-12


def singular_values(matrix: ArrayLike, *, hermitian: bool = False) -> FloatArray:
    """The singular values of a matrix, largest first (``hermitian``: of a symmetric one)."""
    s: FloatArray = np.linalg.svd(
        np.asarray(matrix, dtype=np.float64), compute_uv=False, hermitian=hermitian
    )
    return s


def negligible(singular: FloatArray) -> NDArray[np.bool_]:
    """Which singular values (largest first) count as zero: ``s <= RANK_RTOL · s_max``."""
    s = np.asarray(singular, dtype=np.float64)
    out: NDArray[np.bool_] = s <= RANK_RTOL * (s[0] if s.size else 1.0)
    return out


def numerical_rank(matrix: ArrayLike, *, hermitian: bool = False) -> int:
    """The numerical rank: the singular values that are not :func:`negligible`."""
    s = singular_values(matrix, hermitian=hermitian)
    return int(np.count_nonzero(~negligible(s)))


def rank_deficient(matrix: ArrayLike) -> bool:
    """Whether the columns of a matrix are dependent (its smallest singular value negligible)."""
    s = singular_values(matrix)
    return bool(s.size and negligible(s)[-1])


def null_direction(matrix: ArrayLike) -> FloatArray | None:
    """The combination of the columns the matrix does not determine (its last right singular
    vector, unit norm) when it is :func:`rank_deficient`, else None."""
    _, s, vt = np.linalg.svd(np.asarray(matrix, dtype=np.float64), full_matrices=False)
    if not (s.size and negligible(s)[-1]):
        return None
    out: FloatArray = vt[-1]
    return out


class StackedFactor:
    """The triangular factor ``R`` of rows stacked a block at a time (QR updates).

    ``XᵀX = RᵀR`` without forming ``XᵀX`` (which squares the condition number): the
    singular values, the null direction and the least squares of the whole stack come
    from the few rows of ``R`` as from ``X`` itself, to rounding, with only one block of
    ``X`` held at a time. With the right-hand side as a last column (``[X | y]``),
    :meth:`solve` is the least squares of ``X β = y``.
    """

    def __init__(self, columns: int) -> None:
        """An empty stack of rows of ``columns`` entries."""
        self._r: FloatArray = np.zeros((0, columns))

    def add(self, rows: ArrayLike) -> None:
        """Stack some rows (m, columns)."""
        stacked = np.vstack((self._r, np.asarray(rows, dtype=np.float64)))
        self._r = np.asarray(np.linalg.qr(stacked, mode="r"), dtype=np.float64)

    @property
    def r(self) -> FloatArray:
        """The factor (at most ``columns`` rows; fewer while fewer rows were stacked)."""
        return self._r

    def solve(self) -> FloatArray:
        """The least squares ``β`` of the stack ``[X | y]`` (the last column the right-hand
        side), as ``np.linalg.lstsq(X, y)`` gives it."""
        r = self._r
        p = r.shape[1] - 1
        beta = np.linalg.lstsq(r[:p, :p], r[:p, p], rcond=None)[0]
        return np.asarray(beta, dtype=np.float64)


def cr1_correction(rows: int, parameters: int, clusters: int | None) -> float:
    """The small-sample factor (CR1) of a sandwich covariance: ``(m-1)/(m-p)``, times
    ``G/(G-1)`` over G clusters (None: every row its own, no cluster factor).

    The HC1 factor ``(m-1)/(m-p)`` corrects the residuals' shrinkage by the p
    fitted parameters; the cluster factor ``G/(G-1)`` that of the G cluster
    scores by their sum being zero (Cameron & Miller 2015, §VI.A). Each is
    floored at a divisor of 1 (no more rows or clusters than parameters: no
    correction can make that precise, the factor stays finite).
    """
    correction = (rows - 1) / max(rows - parameters, 1)
    if clusters is not None:
        correction *= clusters / max(clusters - 1, 1)
    return correction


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
