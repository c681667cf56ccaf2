"""The compact on-disk store (array_spool.py): what is read back is what was appended.

Each batch is compared with an independent copy taken before it was appended (dtype,
shape and every value, NaN included), over hypothesis-drawn batches of the dtypes the
decoders and the observations make; the file is gone from the directory at once and the
process' memory does not hold what was written; a full disk raises OSError and keeps the
batches written before.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from file_systems import full_disk
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from theodolite_comp.array_spool import ArraySpool

DTYPES = st.sampled_from(
    [np.dtype(d) for d in ("<f8", "<f4", "<i8", "<u4", "<i4", "?", "<U7", "<U1", "u1")]
)
ARRAYS = hnp.arrays(DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6))
BATCHES = st.dictionaries(st.text(min_size=1, max_size=8), ARRAYS, max_size=5)


def _same(a: NDArray[Any], b: NDArray[Any]) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=60, deadline=None)
@given(st.lists(BATCHES, max_size=6))
def test_batches_read_back_as_appended(batches: list[dict[str, NDArray[Any]]]) -> None:
    copies = [{k: v.copy() for k, v in b.items()} for b in batches]
    with ArraySpool() as spool:
        for b in batches:
            spool.append(b)
        assert len(spool) == len(batches)
        for _ in range(2):  # each iteration reads the file again
            read = list(spool)
            assert [list(r) for r in read] == [list(c) for c in copies]
            for r, c in zip(read, copies, strict=True):
                assert all(_same(r[k], c[k]) for k in c)
        assert spool.nbytes == sum(v.nbytes for c in copies for v in c.values())


def test_views_objects_and_nan_read_back() -> None:
    strided = np.arange(24.0).reshape(4, 6)[:, ::2]  # not contiguous
    texts = np.array(["M1\x00", "M2"], dtype=object)  # what text_column makes of a NUL
    with ArraySpool() as spool:
        spool.append({"s": strided, "t": texts, "nan": np.array([np.nan, -0.0, np.inf])})
        got = spool.batch(0)
    assert np.array_equal(got["s"], [[0, 2, 4], [6, 8, 10], [12, 14, 16], [18, 20, 22]])
    assert got["t"].dtype == object and got["t"].tolist() == ["M1\x00", "M2"]
    assert got["nan"].tobytes() == np.array([np.nan, -0.0, np.inf]).tobytes()
    assert got["s"].flags.writeable and got["s"].flags.c_contiguous


def test_the_file_is_never_left_in_the_directory(tmp_path: Path) -> None:
    with ArraySpool(tmp_path) as spool:
        spool.append({"x": np.ones(1000)})
        assert list(tmp_path.iterdir()) == []  # unlinked at once
        assert float(spool.batch(0)["x"].sum()) == 1000.0
    assert list(tmp_path.iterdir()) == []


def _resident_mib() -> float:
    """This process' resident memory now (not its peak: an earlier test's may be higher)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_what_is_written_is_not_held_in_memory(tmp_path: Path) -> None:
    before = _resident_mib()
    with ArraySpool(tmp_path) as spool:
        block = np.ones(1 << 20)  # 8 MiB, written 64 times: 512 MiB on disk
        for _ in range(64):
            spool.append({"x": block})
        del block
        total = sum(float(b["x"].sum()) for b in spool)
        grown = _resident_mib() - before
        assert spool.nbytes == 64 * 8 * (1 << 20)
    assert total == 64.0 * (1 << 20)
    assert grown < 64, f"resident memory grew by {grown:.0f} MiB for 512 MiB spooled"


def test_a_full_disk_raises_and_keeps_what_was_written(tmp_path: Path) -> None:
    with full_disk(tmp_path / "full") as full:
        os.remove(full / "filler")  # 256 KiB free again
        with ArraySpool(full) as spool:
            spool.append({"x": np.arange(1000.0)})  # 8 KB: fits
            with pytest.raises(OSError):
                spool.append({"y": np.zeros(1 << 16), "z": np.zeros(1 << 16)})  # 1 MiB
            assert len(spool) == 1
            assert np.array_equal(spool.batch(0)["x"], np.arange(1000.0))
