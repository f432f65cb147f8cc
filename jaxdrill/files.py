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
import struct
import threading
import uuid
import zipfile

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


def atomic_savez(path: pathlib.Path, arrays: dict, meta: dict, files: dict | None = None) -> None:
    """An `.npz` of `arrays` plus the JSON `meta` (key `__meta__`), as `np.savez` writes it
    (uncompressed members), through a temporary file and a rename: a reader sees the old
    file or the new one, never half of one. `files`: name -> path of an `.npy` file, copied
    in as that member without being read into memory. A failure raises `OSError` naming
    `path` and the cause (no temporary file is left); a missing folder is not created
    (`FileNotFoundError` naming it)."""
    path = pathlib.Path(path)
    check_folder(path)
    tmp = path.with_name(f".{path.name}.tmp{_unique()}")
    members = dict(arrays, __meta__=np.array(json.dumps(meta, default=json_default)))
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, a in members.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asanyarray(a), allow_pickle=False)
            for name, src in (files or {}).items():
                zf.write(src, arcname=f"{name}.npy")
        os.replace(tmp, path)  # atomic on POSIX
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from None
    except BaseException:  # an array that cannot be written (objects), an interrupt: no file left
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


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


def _mapped_members(path, zf: zipfile.ZipFile) -> dict:
    """The members of the open `.npz` `zf` at `path`, each uncompressed one as a read-only
    `np.memmap` into the file (its data is read from disk when it is used), the others
    read into memory."""
    out = {}
    with open(path, "rb") as fh:
        for info in zf.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            fh.seek(info.header_offset + 26)  # the local header: its name and extra lengths
            n_name, n_extra = struct.unpack("<HH", fh.read(4))
            fh.seek(info.header_offset + 30 + n_name + n_extra)
            version = np.lib.format.read_magic(fh) if info.compress_type == zipfile.ZIP_STORED else None
            if name == "__meta__" or version not in ((1, 0), (2, 0)):
                with zf.open(info) as member:
                    out[name] = np.lib.format.read_array(member, allow_pickle=False)
                continue
            read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, fortran, dtype = read_header(fh)
            if dtype.hasobject:
                raise ValueError(f"member {name} holds Python objects")
            order = "F" if fortran else "C"
            out[name] = (np.memmap(path, dtype=dtype, mode="r", offset=fh.tell(), shape=shape, order=order)
                         if int(np.prod(shape)) else np.zeros(shape, dtype, order=order))
    return out


def _short(e: Exception, width: int = 80) -> str:
    """The first line of an exception's message (its type where it has none), at most
    `width` characters: the cause in a one-line error."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return text if len(text) <= width else text[: width - 3] + "..."


def read_npz(path, what: str, mmap: bool = False) -> dict:
    """Every array of the `.npz` file `path` (no pickles), read whole, or with `mmap` each
    uncompressed one as a read-only memory map into the file. A missing file raises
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
        if mmap:
            with zipfile.ZipFile(path) as zf:
                return _mapped_members(path, zf)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile (truncated), bad CRC, bad header, object arrays, ...
        raise ValueError(f"{path} is not a readable {what}: not a complete .npz archive "
                         f"(truncated or corrupt: {_short(e)}).") from None


def load_npz(path, what: str = "jaxdrill sweep file", mmap: bool = False):
    """(arrays, meta) of a file written by `atomic_savez`. With `mmap`, the arrays are
    read-only memory maps into the file (nothing is read until used). A missing file raises
    `FileNotFoundError`, any other unreadable one `ValueError` (`read_npz`), each naming the
    path and saying what is wrong (a `jaxdrill simulate --save` trajectory is named as such)."""
    arrays = read_npz(path, what, mmap)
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
