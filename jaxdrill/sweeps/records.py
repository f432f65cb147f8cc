"""The per-point records of a running sweep: flat buffers (C order over the grid) that its
finished chunks are written into, in memory (`out=None`: `MemoryRecords`) or in `.npy`
files on disk (`out=`: `FileRecords`).

A `FileRecords` file is mapped only while one chunk is written into it (or a walk's final
states read from it) and unmapped right after, so the sweep's resident memory holds one
chunk's records at a time, whatever the size of the grid; the files become the members of
the finished `.npz` without being read into memory (`SweepResult.write_files`).
"""

from __future__ import annotations

import pathlib
import shutil
import tempfile

import numpy as np

__all__ = ["INT64_NAMES", "MemoryRecords", "FileRecords", "fill_value", "stored_dtype"]

INT64_NAMES = ("result", "num_steps")  # stored as int64, whatever an engine returns
_BLOCK = 1 << 16  # points per block when the rows of points not computed are filled


def stored_dtype(name: str, dtype) -> np.dtype:
    """The dtype a record array `name` is kept with."""
    return np.dtype(np.int64) if name in INT64_NAMES else np.dtype(dtype)


def fill_value(dtype):
    """The value of a point not computed: flags False, codes -1 (`RESULTS.NOT_COMPUTED`),
    everything else NaN."""
    dtype = np.dtype(dtype)
    return False if dtype.kind == "b" else (-1 if np.issubdtype(dtype, np.integer) else np.nan)


class MemoryRecords:
    """Flat buffers in memory for `n` points, shaped like one chunk's `template` arrays
    (leading axis its points), filled with `fill_value`."""

    def __init__(self, template: dict, n: int):
        self.arrays = {}
        for k, v in template.items():
            dt = stored_dtype(k, np.asarray(v).dtype)
            self.arrays[k] = np.full((n,) + np.shape(v)[1:], fill_value(dt), dtype=dt)

    def write(self, rows, flat: dict) -> None:
        for k, v in flat.items():
            self.arrays[k][rows] = v

    def take(self, name: str, rows) -> np.ndarray:
        return self.arrays[name][rows]


class FileRecords:
    """Buffers as `.npy` files of the grid's `shape` (+ each array's own trailing shape),
    one per record array of the chunk `template`, in a new private folder beside `out`
    (`.<out name>.records.<random>/`); `remove()` deletes it. The files start sparse: a
    point is written once, when its chunk finishes; `fill_missing` writes the others."""

    def __init__(self, template: dict, shape: tuple, out: pathlib.Path):
        out = pathlib.Path(out)
        self.folder = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.records.", dir=out.parent))
        self.shape, self.n = tuple(shape), int(np.prod(shape))
        self.paths = {}
        for k, v in template.items():
            self.paths[k] = self.folder / f"{k}.npy"
            m = np.lib.format.open_memmap(self.paths[k], mode="w+", dtype=stored_dtype(k, np.asarray(v).dtype),
                                          shape=self.shape + np.shape(v)[1:])
            del m

    def _mapped(self, name: str, mode: str) -> np.ndarray:
        m = np.load(self.paths[name], mmap_mode=mode)
        return m.reshape((self.n,) + m.shape[len(self.shape):])

    def write(self, rows, flat: dict) -> None:
        for k, v in flat.items():
            m = self._mapped(k, "r+")
            m[rows] = v
            del m  # unmapped: the pages go to the file, out of this process's memory

    def take(self, name: str, rows) -> np.ndarray:
        m = self._mapped(name, "r")
        out = np.array(m[rows])
        del m
        return out

    def fill_missing(self, filled: np.ndarray) -> None:
        """Write `fill_value` into the rows of the points not `filled` (another part's)."""
        for k in self.paths:
            for s in range(0, self.n, _BLOCK):
                missing = ~filled[s:s + _BLOCK]
                if missing.any():
                    m = self._mapped(k, "r+")
                    block = m[s:s + _BLOCK]
                    block[missing] = fill_value(m.dtype)
                    del m, block

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
