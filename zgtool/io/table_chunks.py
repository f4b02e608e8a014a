"""A large table parsed on every core: the file is cut at line ends into one byte range per core
and each range is parsed by pandas' C engine in its own thread (the engine releases the GIL
while it tokenises and converts numbers), the columns joined in file order.

pandas 3 parallelises ``read_csv`` itself, but only when every column is read; a command that
reads a few columns of a wide log (``usecols``) would otherwise parse on one core. Cutting at a
line end is only right when no quoted field spans lines, which the caller checks (the field
scan of ``table_fields`` sees every quote) before it keeps the result. Measured on a 1.1 GB,
3.6 M-row flight log, 8 of 29 columns: 1.75 s on 2 threads against 3.1 s on one.
"""

from __future__ import annotations

import io
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:           # pandas loads where a table is parsed (zgtool.io.table says why)
    import pandas as pd

#: Below this size one thread is about as quick (thread start and the join cost ~0.1 s).
PARALLEL_MIN_BYTES = 1 << 24


def workers() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not on Linux
        return os.cpu_count() or 1


class _Range(io.RawIOBase):
    """Bytes ``start`` to ``end`` of an open file, read with ``os.pread`` (no shared offset, so
    threads read their ranges of one descriptor side by side)."""

    def __init__(self, fd: int, start: int, end: int):
        super().__init__()
        self._fd, self._pos, self._end = fd, start, end

    def readable(self) -> bool:
        return True

    def readinto(self, buf) -> int:
        n = min(len(buf), self._end - self._pos)
        if n <= 0:
            return 0
        data = os.pread(self._fd, n, self._pos)
        buf[:len(data)] = data
        self._pos += len(data)
        return len(data)


def cut_points(path: Path, parts: int) -> list[int]:
    """Byte offsets that cut ``path`` into about ``parts`` ranges, each just after a line feed
    (the first range keeps the header)."""
    size = path.stat().st_size
    points = [0]
    with open(path, "rb") as fh:
        fh.readline()                               # never cut inside the header line
        first = fh.tell()
        for k in range(1, parts):
            fh.seek(max(size * k // parts, first) - 1)
            fh.readline()                           # to the end of the line the target falls in
            if points[-1] < fh.tell() < size:
                points.append(fh.tell())
    return [*points, size]


def read_parallel(path: Path, options: dict, n_workers: int) -> list[pd.DataFrame] | None:
    """The frames of each range in file order (``options``: ``pandas.read_csv`` keywords for
    the whole file, header included), or None when the file is too small to split. Any error of
    a range propagates: the caller re-reads the file whole, which names it properly."""
    points = cut_points(path, n_workers) if path.stat().st_size >= PARALLEL_MIN_BYTES and n_workers > 1 else []
    if len(points) < 3:
        return None
    import pandas as pd

    fd = os.open(path, os.O_RDONLY)
    try:
        def part(k: int) -> pd.DataFrame:
            source = io.BufferedReader(_Range(fd, points[k], points[k + 1]), 1 << 20)
            return pd.read_csv(source, **{**options, "header": options["header"] if k == 0 else None})

        with ThreadPoolExecutor(max_workers=len(points) - 1) as pool:
            return list(pool.map(part, range(len(points) - 1)))
    finally:
        os.close(fd)


def join_column(frames: list[pd.DataFrame], column: int, text: bool) -> np.ndarray | pd.Categorical:
    """One column of every range, in file order: float64, or the categories of a text column."""
    if text:
        import pandas as pd

        return pd.api.types.union_categoricals([f[column].array for f in frames])
    return np.concatenate([f[column].to_numpy(dtype=np.float64) for f in frames])
