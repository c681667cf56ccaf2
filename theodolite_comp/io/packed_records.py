"""Many raw records held as spans of one byte buffer, without a bytes object per record.

The fast bag readers (:mod:`.mcap_chunks`) hand the vectorized decoder
(:mod:`.cdr_decoding`) the records of a topic this way: record ``i`` is
``buffer[starts[i] : starts[i] + lengths[i]]``, the buffer being the
decompressed MCAP chunks they lie in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

Indices = NDArray[np.int64]


@dataclass(frozen=True)
class PackedRecords:
    """Records as (start, length) spans of `buffer`, in order."""

    buffer: NDArray[np.uint8]
    starts: Indices
    lengths: Indices

    def __len__(self) -> int:
        return int(self.starts.size)

    def __getitem__(self, i: int) -> bytes:
        start = int(self.starts[i])
        return self.buffer[start : start + int(self.lengths[i])].tobytes()

    def grid(self, rows: NDArray[np.intp], length: int) -> NDArray[np.uint8]:
        """The records `rows`, all of `length` bytes, as a ``(rows.size, length)`` copy."""
        if length == 0 or rows.size == 0:
            return np.zeros((rows.size, length), dtype=np.uint8)
        windows = sliding_window_view(self.buffer, length)  # a view: row s is bytes s..s+length
        return windows[self.starts[rows]]


def packed(records: list[bytes]) -> PackedRecords:
    """`records` packed into one buffer (for tests and for storages read record by record)."""
    lengths = np.fromiter(map(len, records), dtype=np.int64, count=len(records))
    starts = np.zeros(len(records), dtype=np.int64)
    if len(records) > 1:
        np.cumsum(lengths[:-1], out=starts[1:])
    return PackedRecords(np.frombuffer(b"".join(records), dtype=np.uint8), starts, lengths)
