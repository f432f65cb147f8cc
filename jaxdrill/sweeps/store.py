"""The store of a sweep's finished chunks, which lets an interrupted sweep resume
(`sweep(..., out=...)`); each file is written atomically (`jaxdrill.files.atomic_savez`)."""

from __future__ import annotations

import json
import os
import pathlib
import uuid

from ..files import atomic_savez, check_writable, load_npz

__all__ = ["ChunkStore"]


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
                _, meta = load_npz(out, mmap=True)  # the metadata; no array is read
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
        _, meta = load_npz(self.out, mmap=True)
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

    def finish(self, meta: dict, write):
        """Add the resumed chunks and the store's fingerprint to `meta`, write the finished
        result with `write(<out>, meta)`, remove the chunk folder; returns what `write` did."""
        meta["resumed_chunks"] = self.loaded
        meta["store_fingerprint"] = self.fp
        done = write(self.out, meta)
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
        return done
