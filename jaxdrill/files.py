"""Files jaxdrill writes and reads everywhere: the one JSON encoder of its metadata,
atomic `.npz` writes with JSON metadata, and the checks of a path before a long computation.

A leaf module (it imports nothing of jaxdrill), so every layer can use it: trajectories
(`jaxdrill.solve`), schedules (`jaxdrill.model`), sweep results and their chunk store
(`jaxdrill.sweeps`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import pathlib
import threading
import uuid

import numpy as np

__all__ = ["atomic_savez", "check_folder", "check_writable", "json_default", "load_npz", "read_npz"]


def json_default(o):
    """`json.dumps(..., default=json_default)`: numpy arrays as lists, numpy scalars as
    Python numbers; the one JSON encoder of jaxdrill's files and metadata."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _unique() -> str:
    """A name part no other writer uses at the same time: threads of one process, and
    processes of several hosts on a shared file system, can share a pid."""
    return f"{os.getpid()}.{threading.get_ident()}.{uuid.uuid4().hex[:8]}"


def atomic_savez(path: pathlib.Path, arrays: dict, meta: dict) -> None:
    """`np.savez` of `arrays` plus the JSON `meta` (key `__meta__`), through a temporary
    file and a rename: a reader sees the old file or the new one, never half of one. A
    failure raises `OSError` naming `path` and the cause (no temporary file is left); a
    missing folder is not created (`FileNotFoundError` naming it)."""
    path = pathlib.Path(path)
    check_folder(path)
    tmp = path.with_name(f".{path.name}.tmp{_unique()}")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, __meta__=np.array(json.dumps(meta, default=json_default)), **arrays)
        os.replace(tmp, path)  # atomic on POSIX
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from None


def check_folder(path: pathlib.Path) -> None:
    """`path`'s folder exists (it is never created silently: a typo would scatter files);
    else `FileNotFoundError` naming the folder."""
    folder = pathlib.Path(path).parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise FileNotFoundError(errno.ENOENT, f"cannot write {path}: folder {folder} {what} (create it first)",
                                str(folder))


def check_writable(path: pathlib.Path) -> None:
    """Before a long computation: `path` is not a directory and a file can be created in
    its folder, which must exist; else `IsADirectoryError`/`FileNotFoundError`/`OSError`
    naming the path."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, f"is a directory; name a file in it, e.g. {path / 'sweep.npz'}", str(path))
    check_folder(path)
    probe = path.with_name(f".{path.name}.probe{_unique()}")
    try:
        probe.touch()
        probe.unlink()
    except OSError as e:
        raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from None


_ZIP_MAGIC = b"PK\x03\x04"


def _short(e: Exception, width: int = 80) -> str:
    """The first line of an exception's message (its type where it has none), at most
    `width` characters: the cause in a one-line error."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return text if len(text) <= width else text[: width - 3] + "..."


def read_npz(path, what: str) -> dict:
    """Every array of the `.npz` file `path` (no pickles), read whole. A missing file raises
    `FileNotFoundError`, a directory `IsADirectoryError`; a file that is not an `.npz`
    archive, or a truncated or corrupt one (`zipfile.BadZipFile`, a bad CRC or array
    header, ...), one-line `ValueError`s naming the path as not a readable `what` and the
    cause. The one reader under `load_npz` and `Trajectory.load`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, f"is a directory, not a {what}", str(path))
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head != _ZIP_MAGIC:
        raise ValueError(f"{path} is not a {what}: not an .npz archive"
                         f"{' (empty file)' if not head else ''}.")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile (truncated), bad CRC, bad header, object arrays, ...
        raise ValueError(f"{path} is not a readable {what}: not a complete .npz archive "
                         f"(truncated or corrupt: {_short(e)}).") from None


def load_npz(path, what: str = "jaxdrill sweep file"):
    """(arrays, meta) of a file written by `atomic_savez`. A missing file raises
    `FileNotFoundError`, any other unreadable one `ValueError` (`read_npz`), each naming the
    path and saying what is wrong (a `jaxdrill simulate --save` trajectory is named as such)."""
    arrays = read_npz(path, what)
    if "__meta__" not in arrays:
        if "metadata" in arrays and "ys" not in arrays and "t" in arrays:
            raise ValueError(f"{path} is a trajectory file (`jaxdrill simulate --save`, `Trajectory.save`), "
                             f"not a {what}; read it with `jaxdrill.Trajectory.load`.")
        raise ValueError(f"{path} is not a {what}: an .npz without jaxdrill metadata "
                         f"(arrays {', '.join(sorted(arrays)[:6])}{', ...' if len(arrays) > 6 else ''}).")
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
    except ValueError:
        raise ValueError(f"{path} is not a readable {what}: its metadata is not JSON.") from None
    return arrays, meta
