"""Per-vertex arrays on disk as ``.npy`` files, read and written in blocks (bounded memory).

Every array of a tiled run lives in one ``.npy`` file (``np.load(path, mmap_mode="r")`` opens
it for anyone). Blocks are read and written with plain file reads/writes at the right offset,
not through a long-lived memory map, so the pages of a 50 M-row array never pile up in the
resident memory of the process; scattered writes (one tile's core vertices) go through a
short-lived memory map that is flushed and closed at once.
"""

from __future__ import annotations

import os

import numpy as np


class ArrayStore:
    """A folder of per-vertex ``.npy`` arrays of ``n`` rows."""

    def __init__(self, folder: str | os.PathLike, n: int):
        self.folder = os.fspath(folder)
        self.n = int(n)
        os.makedirs(self.folder, exist_ok=True)
        self._info: dict[str, tuple[int, np.dtype, tuple]] = {}

    def path(self, name: str) -> str:
        """The ``.npy`` file of array ``name``."""
        return os.path.join(self.folder, f"{name}.npy")

    def exists(self, name: str) -> bool:
        """Whether array ``name`` exists with this store's row count."""
        try:
            self.info(name)
            return True
        except (OSError, ValueError):
            return False

    def names(self) -> list[str]:
        """The arrays of the store, sorted."""
        return sorted(f[:-4] for f in os.listdir(self.folder) if f.endswith(".npy"))

    def info(self, name: str) -> tuple[int, np.dtype, tuple]:
        """(data offset, dtype, shape) from the file's header."""
        if name not in self._info:
            with open(self.path(name), "rb") as fh:
                major, _ = np.lib.format.read_magic(fh)
                read = (np.lib.format.read_array_header_1_0 if major == 1
                        else np.lib.format.read_array_header_2_0)
                shape, fortran, dtype = read(fh)
                if fortran or shape[0] != self.n:
                    raise ValueError(f"{self.path(name)}: not a C-order array of {self.n} rows")
                self._info[name] = (fh.tell(), np.dtype(dtype), tuple(shape))
        return self._info[name]

    def create(self, name: str, code: str, width: int = 1, *, fill=None,
               chunk: int = 1 << 20) -> None:
        """Create a new array (replacing any old one), filled block by block.

        ``code``: numpy type, ``width``: columns; ``fill``: default NaN for floats, 0
        otherwise.
        """
        shape = (self.n,) if int(width) == 1 else (self.n, int(width))
        dt = np.dtype(code)
        self._info.pop(name, None)
        mm = np.lib.format.open_memmap(self.path(name), mode="w+", dtype=dt, shape=shape)
        del mm
        value = (np.nan if dt.kind == "f" else 0) if fill is None else fill
        if value != 0 or dt.kind == "f":
            for s in range(0, self.n, chunk):
                e = min(s + chunk, self.n)
                self.write(name, s, np.full((e - s,) + shape[1:], value, dtype=dt))

    def write(self, name: str, start: int, values: np.ndarray) -> None:
        """Rows ``start : start + len(values)`` (one contiguous write)."""
        off, dt, shape = self.info(name)
        row = dt.itemsize * int(np.prod(shape[1:], dtype=np.int64))
        a = np.ascontiguousarray(values, dtype=dt)
        if a.shape[1:] != shape[1:]:
            a = a.reshape((-1,) + shape[1:])
        if start < 0 or start + len(a) > self.n:
            raise IndexError(f"rows {start}..{start + len(a)} outside 0..{self.n}")
        with open(self.path(name), "r+b") as fh:
            fh.seek(off + int(start) * row)
            fh.write(a.tobytes())

    def scatter(self, name: str, rows: np.ndarray, values: np.ndarray) -> None:
        """``array[rows] = values`` through a memory map closed right after."""
        off, dt, shape = self.info(name)
        mm = np.memmap(self.path(name), dtype=dt, mode="r+", offset=off, shape=shape)
        mm[np.asarray(rows, dtype=np.int64)] = values
        mm.flush()
        del mm

    def read(self, name: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows ``start:stop`` (one read into a fresh array)."""
        off, dt, shape = self.info(name)
        stop = self.n if stop is None else min(int(stop), self.n)
        start = max(int(start), 0)
        row = dt.itemsize * int(np.prod(shape[1:], dtype=np.int64))
        with open(self.path(name), "rb") as fh:
            fh.seek(off + start * row)
            a = np.fromfile(fh, dtype=dt, count=(stop - start) * (row // dt.itemsize))
        return a.reshape((stop - start,) + shape[1:])

    def load(self, name: str) -> np.ndarray:
        """The whole array in memory."""
        return self.read(name)

    def mmap(self, name: str) -> np.ndarray:
        """A read-only memory map of the whole array."""
        return np.load(self.path(name), mmap_mode="r")
