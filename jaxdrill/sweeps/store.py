"""Files of sweeps: atomic `.npz` writes with JSON metadata, and the store of finished
chunks that lets an interrupted sweep resume (`sweep(..., out=...)`)."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import pathlib
import threading
import uuid

import numpy as np

from ..solve.results import json_default

__all__ = ["atomic_savez", "check_folder", "check_writable", "load_npz", "ChunkStore"]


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


def load_npz(path, what: str = "jaxdrill sweep file"):
    """(arrays, meta) of a file written by `atomic_savez`. A missing file raises
    `FileNotFoundError`, any other unreadable one `ValueError`, each naming the path and
    saying what is wrong (a `jaxdrill simulate --save` trajectory is named as such)."""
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
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # truncated, corrupt member, object arrays, ...
        raise ValueError(f"{path} is not a readable {what}: a damaged or foreign .npz ({type(e).__name__}).") from None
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


class ChunkStore:
    """Finished chunks of one sweep under `<out>.parts/`, with a manifest holding the
    sweep's fingerprint; the final result at `<out>`. A file or folder of a different
    sweep is refused unless `overwrite`."""

    def __init__(self, out: pathlib.Path, fingerprint: str, overwrite: bool):
        self.out, self.fp = out, fingerprint
        self.dir = out.with_name(out.name + ".parts")
        check_writable(out)  # before any point is computed
        if out.exists():
            try:
                _, meta = load_npz(out)
                their = meta.get("store_fingerprint", meta.get("fingerprint"))
            except ValueError as e:
                if not overwrite:
                    raise ValueError(f"{e} Refusing to overwrite it; pass overwrite=True or remove it.") from None
                their = None
            if their != fingerprint and not overwrite:
                raise ValueError(
                    f"{out} holds a different sweep (fingerprint {their} != {fingerprint}); "
                    "refusing to overwrite it. Pass overwrite=True or choose another path."
                )
            if their != fingerprint:
                out.unlink()
        manifest = self.dir / "manifest.json"
        if self.dir.exists():
            try:
                theirs = json.loads(manifest.read_text())["fingerprint"]
            except Exception:
                theirs = None
            if theirs != fingerprint:
                if not overwrite:
                    raise ValueError(
                        f"{self.dir} holds parts of a different or unreadable sweep; refusing to mix "
                        "them. Pass overwrite=True or remove that folder."
                    )
                for f in self.dir.glob("*"):
                    f.unlink()
        self.overwrite = overwrite
        self.loaded = 0

    @classmethod
    def attach(cls, out, fingerprint: str) -> "ChunkStore":
        """A worker's view of a store that the client opened (and checked) with the same
        fingerprint: no checks of `<out>` or the folder here. A chunk file that is not
        this sweep's is never accepted: it is recomputed and replaced."""
        self = cls.__new__(cls)
        self.out, self.fp = pathlib.Path(out), fingerprint
        self.dir = self.out.with_name(self.out.name + ".parts")
        self.overwrite, self.loaded = True, 0
        return self

    def _ensure_dir(self):
        # Created on the first finished chunk only: reusing a finished result leaves no folder.
        # Several writers (workers of a cluster, two clients) may get here at once: the
        # folder is made idempotently and the manifest written through a private temporary
        # file, so a reader never sees half a manifest.
        manifest = self.dir / "manifest.json"
        if manifest.exists():
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / f".manifest.{uuid.uuid4().hex}.tmp"
        tmp.write_text(json.dumps({"fingerprint": self.fp}))
        os.replace(tmp, manifest)

    def has_final(self) -> bool:
        """Whether `<out>` holds the finished result of this sweep."""
        if not self.out.exists():
            return False
        _, meta = load_npz(self.out)
        return meta.get("store_fingerprint", meta.get("fingerprint")) == self.fp

    def _path(self, ci):
        return self.dir / f"chunk_{ci:06d}.npz"

    def load_chunk(self, ci):
        """The arrays of finished chunk `ci`, or None where it is not on disk. A file that
        is not this sweep's chunk `ci` (or unreadable) raises `ValueError`, or with
        `overwrite` is removed and None returned (the chunk is computed again)."""
        path = self._path(ci)
        if not path.exists():
            return None
        try:
            arrays, meta = load_npz(path)
            if meta.get("fingerprint") != self.fp or meta.get("chunk") != ci:
                raise ValueError(f"{path} does not belong to this sweep.")
        except FileNotFoundError:  # removed meanwhile (another writer finished the sweep)
            return None
        except ValueError as e:
            if self.overwrite:  # recompute that chunk
                path.unlink(missing_ok=True)
                return None
            raise ValueError(f"{e} Remove the folder {self.dir} or pass overwrite=True to recompute it.") from None
        self.loaded += 1
        return arrays

    def save_chunk(self, ci, arrays: dict):
        """Write chunk `ci` atomically. Two writers of the same chunk (a retried task whose
        first worker was not dead after all, two clients of one sweep) write identical
        arrays, each through a temporary file of its own (`atomic_savez`), renamed into
        place: the file is always one writer's whole."""
        for attempt in range(2):
            try:
                self._ensure_dir()
                atomic_savez(self._path(ci), arrays, {"fingerprint": self.fp, "chunk": ci})
                self._ensure_dir()  # a writer finishing meanwhile may have emptied the folder
                return
            except OSError:
                # The folder was removed under us (another client finished this sweep and
                # cleaned up): make it again, once.
                if attempt or self.dir.exists():
                    raise

    def finish(self, res) -> None:
        """Write the finished `SweepResult` to `<out>` and remove the chunk folder."""
        res.meta["resumed_chunks"] = self.loaded
        res.meta["store_fingerprint"] = self.fp
        res.save(self.out)
        if self.dir.exists():
            # Tolerant of another writer of the same sweep cleaning up (or still writing) at
            # the same time: what it leaves is a folder of valid chunks of this sweep.
            for f in self.dir.glob("*"):
                f.unlink(missing_ok=True)
            try:
                self.dir.rmdir()
            except FileNotFoundError:
                pass
            except OSError:  # not empty: another writer added a chunk; the folder stays valid
                self._ensure_dir()
