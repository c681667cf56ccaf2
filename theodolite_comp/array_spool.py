"""Batches of named numpy arrays kept on disk and read back in order: a compact store.

What a long recording's later passes read again (`compensate`'s decoded records, the
observations of `regress`' fits) without holding it in memory or reading and decoding the
bag once more. Each batch's arrays are written as their raw bytes to one temporary file,
unlinked at once (nothing is left behind, whatever ends the process); what is kept in
memory is each array's name, dtype, shape and place (some 100 bytes an array). Reading
goes through ``os.preadv`` into fresh arrays, so the file's pages are the kernel's page
cache, not the process' memory (a memory map would count them in its RSS).

Arrays of Python objects (strings that end in NUL, :func:`.cdr_decoding.text_column`) are
pickled, every other dtype kept as it is.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class _Placed:
    """Where one array of a batch is in the file."""

    name: str
    dtype: np.dtype[Any]
    shape: tuple[int, ...]
    offset: int
    nbytes: int
    pickled: bool


class ArraySpool:
    """Batches (``{name: array}``) appended to a temporary file and read back in order.

    Each iteration reads the file again; a batch read back equals, array by array (dtype,
    shape, values), the batch appended. A context manager: leaving it closes the file.

    Args:
        directory: Where the temporary file goes (None: ``tempfile.gettempdir()``, i.e.
            ``$TMPDIR`` or ``/tmp``).
    """

    def __init__(self, directory: str | Path | None = None) -> None:
        # Open as long as the spool is: close() (or leaving the context) closes it.
        self._file = tempfile.TemporaryFile(dir=directory, prefix="theodolite_comp-spool-")  # noqa: SIM115
        self._fd = self._file.fileno()
        self._batches: list[tuple[_Placed, ...]] = []
        self._end = 0

    def append(self, batch: Mapping[str, NDArray[Any]]) -> None:
        """Write `batch`'s arrays at the end of the file.

        Raises:
            OSError: The file could not be written (a full disk): the spool keeps the
                batches written before.
        """
        placed: list[_Placed] = []
        end = self._end
        for name, array in batch.items():
            a = np.asarray(array)
            pickled = a.dtype.hasobject
            data = (
                pickle.dumps(a, protocol=pickle.HIGHEST_PROTOCOL)
                if pickled
                else _bytes_of(np.ascontiguousarray(a)).data
            )
            written = os.pwrite(self._fd, data, end)
            if written != len(data):
                # pwrite on a regular file writes all or raises, short only at a full disk.
                raise OSError(f"spool: {written} of {len(data)} bytes written (disk full?)")
            placed.append(_Placed(name, a.dtype, a.shape, end, len(data), pickled))
            end += len(data)
        self._end = end
        self._batches.append(tuple(placed))

    def __len__(self) -> int:
        return len(self._batches)

    @property
    def nbytes(self) -> int:
        """Bytes written to the file."""
        return self._end

    def batch(
        self, index: int, wanted: Callable[[str], bool] | None = None
    ) -> dict[str, NDArray[Any]]:
        """The `index`-th batch appended, read from the file (only the arrays whose names
        `wanted` takes, if given)."""
        return {
            p.name: self._read(p) for p in self._batches[index] if wanted is None or wanted(p.name)
        }

    def __iter__(self) -> Iterator[dict[str, NDArray[Any]]]:
        for i in range(len(self._batches)):
            yield self.batch(i)

    def _read(self, p: _Placed) -> NDArray[Any]:
        if p.pickled:
            raw = os.pread(self._fd, p.nbytes, p.offset)
            loaded: NDArray[Any] = pickle.loads(raw)  # this process' own bytes
            return loaded
        out = np.empty(p.shape, dtype=p.dtype)
        if p.nbytes and os.preadv(self._fd, [_bytes_of(out).data], p.offset) != p.nbytes:
            msg = f"spool: short read of {p.name!r} at {p.offset} ({p.nbytes} bytes)"
            raise OSError(msg)
        return out

    def close(self) -> None:
        """Close (and so remove) the file."""
        self._file.close()

    def __enter__(self) -> ArraySpool:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def _bytes_of(a: NDArray[Any]) -> NDArray[np.uint8]:
    """A contiguous array's bytes as a flat uint8 view (any dtype, str_ and 0-d included)."""
    return a.reshape(-1).view(np.uint8)
