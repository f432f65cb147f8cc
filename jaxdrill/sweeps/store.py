"""Files of sweeps: atomic `.npz` writes with JSON metadata, and the store of finished
chunks that lets an interrupted sweep resume (`sweep(..., out=...)`)."""

from __future__ import annotations

import json
import os
import pathlib

import numpy as np

__all__ = ["atomic_savez", "load_npz", "json_default", "ChunkStore"]


def atomic_savez(path: pathlib.Path, arrays: dict, meta: dict) -> None:
    """`np.savez` of `arrays` plus the JSON `meta` (key `__meta__`), through a temporary
    file and a rename: a reader sees the old file or the new one, never half of one."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta, default=json_default)), **arrays)
    os.replace(tmp, path)  # atomic on POSIX


def json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def load_npz(path):
    """(arrays, meta) of a file written by `atomic_savez`; `ValueError` if unreadable."""
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("__meta__")))
    except Exception as e:  # truncated, not an npz, no metadata, ...
        raise ValueError(f"{path} is not a readable jaxdrill sweep file ({type(e).__name__}: {e}).") from None
    return arrays, meta


class ChunkStore:
    """Finished chunks of one sweep under `<out>.parts/`, with a manifest holding the
    sweep's fingerprint; the final result at `<out>`. A file or folder of a different
    sweep is refused unless `overwrite`."""

    def __init__(self, out: pathlib.Path, fingerprint: str, overwrite: bool):
        self.out, self.fp = out, fingerprint
        self.dir = out.with_name(out.name + ".parts")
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

    def _ensure_dir(self):
        # Created on the first finished chunk only: reusing a finished result leaves no folder.
        if not self.dir.exists():
            self.dir.mkdir(parents=True)
            (self.dir / "manifest.json").write_text(json.dumps({"fingerprint": self.fp}))

    def has_final(self) -> bool:
        """Whether `<out>` holds the finished result of this sweep."""
        if not self.out.exists():
            return False
        _, meta = load_npz(self.out)
        return meta.get("store_fingerprint", meta.get("fingerprint")) == self.fp

    def _path(self, ci):
        return self.dir / f"chunk_{ci:06d}.npz"

    def load_chunk(self, ci):
        path = self._path(ci)
        if not path.exists():
            return None
        try:
            arrays, meta = load_npz(path)
            if meta.get("fingerprint") != self.fp or meta.get("chunk") != ci:
                raise ValueError(f"{path} does not belong to this sweep.")
        except ValueError as e:
            if self.overwrite:  # recompute that chunk
                path.unlink()
                return None
            raise ValueError(f"{e} Remove the folder {self.dir} or pass overwrite=True to recompute it.") from None
        self.loaded += 1
        return arrays

    def save_chunk(self, ci, arrays: dict):
        self._ensure_dir()
        atomic_savez(self._path(ci), arrays, {"fingerprint": self.fp, "chunk": ci})

    def finish(self, res) -> None:
        """Write the finished `SweepResult` to `<out>` and remove the chunk folder."""
        res.meta["resumed_chunks"] = self.loaded
        res.meta["store_fingerprint"] = self.fp
        res.save(self.out)
        if self.dir.exists():
            for f in self.dir.glob("*"):
                f.unlink()
            self.dir.rmdir()
