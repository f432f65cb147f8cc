"""Lazy build of the native sweep kernel (`kernel.cc`) and its registration with XLA.

At first use the kernel (with its header `vmath.h`) is compiled with the system's `g++` (`-O3 -march=native
-std=c++17 -shared -fPIC`, no `-ffast-math`: IEEE float64 arithmetic as in the JAX engines)
into a cache directory (`$JAXDRILL_CACHE`, else `$XDG_CACHE_HOME/jaxdrill`, else
`~/.cache/jaxdrill`). The file name is a hash of the sources, the flags, the compiler's
version, jaxlib's version and the CPU's flags line, so a `-march=native` binary is never
reused on another CPU or against other XLA headers. The library is written to a temporary
file and renamed into place, so two processes building at once both end up with a complete
library. `available()` says whether the kernel can be used here, and why not.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

__all__ = ["BUILD_COUNT", "FLAGS", "TARGETS", "available", "cache_dir", "lanes", "library_path", "load"]

SOURCE = pathlib.Path(__file__).with_name("kernel.cc")
HEADERS = (pathlib.Path(__file__).with_name("vmath.h"),)  # included by kernel.cc (part of the key)
FLAGS = ("-O3", "-march=native", "-std=c++17", "-shared", "-fPIC", "-Wno-psabi")
LIBS = ("-lmvec", "-lm")
# FFI target name -> exported handler symbol of kernel.cc.
TARGETS = {
    "jaxdrill_tsit5_exact": "JaxdrillTsit5Exact",
    "jaxdrill_tsit5_smooth": "JaxdrillTsit5Smooth",
    "jaxdrill_vmath": "JaxdrillVmath",
}
BUILD_COUNT = {"compile": 0}  # compiler runs in this process (tests check cache reuse)

_STATE: dict = {}


def cache_dir() -> pathlib.Path:
    """Where compiled kernels are kept: `$JAXDRILL_CACHE`, `$XDG_CACHE_HOME/jaxdrill` or
    `~/.cache/jaxdrill`."""
    if os.environ.get("JAXDRILL_CACHE"):
        return pathlib.Path(os.environ["JAXDRILL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "jaxdrill"


def _cpu_flags() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    return line.strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("g++")


def _flags() -> tuple[str, ...]:
    """FLAGS plus the lane count where `$JAXDRILL_NATIVE_LANES` sets one (4, 8, 16 or 32: a
    multiple of the CPU's vector width); default one native vector, 4 doubles with AVX2, 8
    with AVX-512 (wider on AVX2 measured 3x slower: 64-byte vectors leave the registers)."""
    lanes = os.environ.get("JAXDRILL_NATIVE_LANES")
    if lanes is None:
        return FLAGS
    if not lanes.isdigit() or int(lanes) not in (4, 8, 16, 32):
        raise RuntimeError(f"$JAXDRILL_NATIVE_LANES must be 4, 8, 16 or 32, got {lanes!r}")
    return (*FLAGS, f"-DJD_LANES={int(lanes)}")


def _key(cxx: str) -> str:
    import jax
    import jaxlib

    try:
        version = subprocess.run([cxx, "--version"], check=False, capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        version = "?"
    h = hashlib.sha256()
    sources = (SOURCE.read_bytes(), *(hd.read_bytes() for hd in HEADERS))
    for part in (*sources, " ".join(_flags() + LIBS).encode(), version.encode(),
                 jaxlib.__version__.encode(), jax.ffi.include_dir().encode(), _cpu_flags().encode(),
                 sys.platform.encode()):
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:24]


def library_path(directory: os.PathLike | None = None) -> pathlib.Path:
    """The compiled kernel for this source, compiler, jaxlib and CPU, built into
    `directory` (default `cache_dir()`) if it is not there yet. Raises `RuntimeError` when
    it cannot be built (no compiler, compile error)."""
    import jax

    cxx = _compiler()
    if cxx is None:
        raise RuntimeError("no C++ compiler (g++ not found on PATH, $CXX not set)")
    out_dir = pathlib.Path(directory) if directory is not None else cache_dir()
    lib = out_dir / f"jaxdrill_native_{_key(cxx)}.so"
    if lib.exists():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp.so", dir=out_dir)
    os.close(fd)
    cmd = [cxx, *_flags(), "-I", jax.ffi.include_dir(), str(SOURCE), "-o", tmp, *LIBS]
    try:
        BUILD_COUNT["compile"] += 1
        r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            errors = [ln for ln in r.stderr.splitlines() if "error" in ln] or r.stderr.splitlines()[-20:]
            raise RuntimeError(f"compiling {SOURCE.name} failed ({' '.join(cmd)}):\n" + "\n".join(errors[:20]))
        os.replace(tmp, lib)  # atomic: a concurrent build renames an identical file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def load():
    """Build (if needed), load and register the kernel once per process; returns the
    `ctypes.CDLL`. Raises `RuntimeError` when that is not possible."""
    if "lib" in _STATE:
        return _STATE["lib"]
    if "error" in _STATE:
        raise RuntimeError(_STATE["error"])
    import jax

    try:
        if sys.platform != "linux":
            raise RuntimeError(f"the native kernel is built for Linux only (platform {sys.platform})")
        path = library_path()
        lib = ctypes.CDLL(str(path))
        for name, sym in TARGETS.items():
            jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(getattr(lib, sym)), platform="cpu")
        lib.jaxdrill_native_info.restype = ctypes.c_char_p
    except Exception as e:  # any failure: remembered, reported by available()
        _STATE["error"] = f"{type(e).__name__}: {e}"
        raise RuntimeError(_STATE["error"]) from e
    _STATE["lib"], _STATE["path"] = lib, path
    _STATE["info"] = lib.jaxdrill_native_info().decode()
    return lib


def available() -> tuple[bool, str]:
    """`(True, description)` where the native kernel is built and registered, else
    `(False, reason)`. Builds it at the first call (seconds); later calls are free."""
    try:
        load()
    except RuntimeError as e:
        return False, str(e)
    return True, f"native kernel {_STATE['info']} ({_STATE['path']})"


def lanes() -> int | None:
    """SIMD lanes of the loaded kernel (None where it is not loaded)."""
    info = _STATE.get("info", "")
    for part in info.split():
        if part.startswith("lanes="):
            return int(part[6:])
    return None
