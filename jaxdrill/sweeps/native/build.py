"""Lazy build of the native sweep kernel (`kernel.cc`) and its registration with XLA.

The kernel's model is C++ generated from the JAX vector field (`codegen.py`, a `Generated`);
each model gets its own library, its generated source part of the library's key and its
FFI targets suffixed with the lane count and the model's key (`target_name`). At first use
of a model the kernel (with its header `vmath.h` and the generated header, kept beside the
library as `<key>.model.h`) is compiled with `$CXX`, else `g++`, else `clang++`, else the
`ziglang` wheel's `zig c++` (`compiler`): `-O3 -march=native -std=c++17 -ffp-contract=off
-shared -fPIC`, no `-ffast-math` (IEEE float64 arithmetic as in the JAX engines; the three
compilers give the same bits), into a cache directory (`$JAXDRILL_CACHE`, else
`$XDG_CACHE_HOME/jaxdrill`, else `~/.cache/jaxdrill`). One library per lane count
(`-DJD_LANES`: 4, 8, 16 or 32 doubles; default one native vector) and model, loaded on
demand. exp/log1p/pow come from glibc's libmvec where the compiler finds it, else from
vmath.h (`own_math`, `$JAXDRILL_NATIVE_MATH`); `$JAXDRILL_NATIVE_MARCH` builds for another
`-march` (x86-64: the generic lane type other CPUs get).

The file name is a key: a hash of the sources (the generated model's included), the flags
(the lane count included), the compiler's version, jaxlib's version and headers and the
CPU's flags line, so a `-march=native` binary is never reused on another CPU or against
other XLA headers. One
process builds a key at a time (a lock file beside the library; the others wait and load
its result), and the library is written to a temporary file and renamed into place, so a
reader never sees half of one. A failed compile leaves
`jaxdrill_native_<key>.failed` in its place, holding the compiler's messages: later
processes read it instead of running the compiler again (a build can take up to 600 s to
time out), until the sources, flags, compiler or CPU change (a new key) or the file is
deleted. `available()` says whether the kernel can be used here, and why not.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import numbers
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

__all__ = ["FLAGS", "LANE_COUNTS", "TARGETS", "available", "cache_dir", "check_lanes", "compiler",
           "kernel_lanes", "library_path", "load", "model_header", "status", "target_name"]

SOURCE = pathlib.Path(__file__).with_name("kernel.cc")
HEADERS = (pathlib.Path(__file__).with_name("vmath.h"),)  # included by kernel.cc (part of the key)
# -ffp-contract=off: no a*b+c fused where the source does not say so (clang contracts by
# default, g++ in ISO mode does not): the same roundings with either compiler.
FLAGS = ("-O3", "-march=native", "-std=c++17", "-ffp-contract=off", "-shared", "-fPIC", "-Wno-psabi")
# Another target than this CPU (`-march=` value, e.g. x86-64 for the generic lane type with
# no AVX, the path other CPUs take): for tests and for libraries shared between machines.
MARCH_ENV = "JAXDRILL_NATIVE_MARCH"


def _march() -> str:
    return f"-march={os.environ.get(MARCH_ENV, 'native').strip() or 'native'}"
LIBS = ("-lmvec", "-lm")
# The kernel's exp/log1p/pow: glibc's libmvec where the compiler finds it, else (or with
# JAXDRILL_NATIVE_MATH=own) vmath.h's own vector functions (-DJD_NO_LIBMVEC, no -lmvec).
MATH_ENV = "JAXDRILL_NATIVE_MATH"
# Doubles per kernel vector (vmath.h's JD_LANES), a multiple of the native width. The default
# is one native vector: on AVX2, 8 lanes (64-byte vectors) measured 3x slower than 4, the
# vectors no longer fit the registers.
LANE_COUNTS = (4, 8, 16, 32)
# FFI target name (before its lane suffix, `target_name`) -> exported handler symbol of kernel.cc.
TARGETS = {
    "jaxdrill_tsit5": "JaxdrillTsit5",
    "jaxdrill_rhs": "JaxdrillRhs",
    "jaxdrill_vmath": "JaxdrillVmath",
}
BUILD_TIMEOUT_S = 600

# Per process: "width" -> the CPU's native vector width in doubles; (lane count, model key)
# -> its loaded kernel (dict of lib, path, info) or the reason it cannot be loaded (str).
_STATE: dict = {}


def cache_dir() -> pathlib.Path:
    """Where compiled kernels are kept: `$JAXDRILL_CACHE`, `$XDG_CACHE_HOME/jaxdrill` or
    `~/.cache/jaxdrill`."""
    if os.environ.get("JAXDRILL_CACHE"):
        return pathlib.Path(os.environ["JAXDRILL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "jaxdrill"


def target_name(name: str, lanes: int, model) -> str:
    """The FFI target `name` (a key of `TARGETS`) of the library built for `lanes` lanes and
    the generated `model` (`codegen.Generated`)."""
    return f"{name}_w{lanes}_{model.key}"


def _default_model():
    if "default_model" not in _STATE:  # traced and generated once per process
        from .models import default_model

        _STATE["default_model"] = default_model()
    return _STATE["default_model"]


def model_header(model) -> str:
    """The generated header the kernel includes (`-DJD_MODEL`): the model's key, Tsit5's
    dense-output weights (generated from diffrax's interpolation) and the model's code."""
    if "dense" not in _STATE:
        from .codegen import dense_output

        _STATE["dense"] = dense_output().source
    return f'#define JD_MODEL_KEY "{model.key}"\n{_STATE["dense"]}\n{model.source}'


def check_lanes(lanes) -> None:
    """Raise `ValueError` unless `lanes` is None (one native vector) or a lane count the
    kernel is built for (4, 8, 16, 32)."""
    ok = isinstance(lanes, numbers.Integral) and not isinstance(lanes, bool) and lanes in LANE_COUNTS
    if lanes is not None and not ok:
        raise ValueError(f"`lanes` of the native engine must be 4, 8, 16 or 32 doubles (or None: one native "
                         f"vector of this CPU), got {lanes!r}.")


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


def compiler() -> str:
    """The C++ compiler: `$CXX` where set, else `g++`, else `clang++` on PATH, else the `zig c++`
    of the `ziglang` wheel where it is installed (`pip install 'jaxdrill[zig]'`: a compiler
    for machines without one; called through a two-line wrapper script in the cache
    directory). Raises `RuntimeError` naming what is missing."""
    cxx = os.environ.get("CXX")
    if cxx:
        found = shutil.which(cxx)
        if found is None:
            raise RuntimeError(f"no C++ compiler ($CXX={cxx!r} is not an executable file)")
        return found
    for name in ("g++", "clang++"):
        found = shutil.which(name)
        if found is not None:
            return found
    zig = _zig_wrapper()
    if zig is not None:
        return zig
    raise RuntimeError("no C++ compiler (neither g++ nor clang++ is on PATH, $CXX is not set and the `ziglang` "
                       "wheel is not installed: pip install 'jaxdrill[zig]')")


def _zig_wrapper() -> str | None:
    """A script running the `ziglang` wheel's `zig c++` (None where the wheel is absent)."""
    try:
        import ziglang
    except ImportError:
        return None
    zig = pathlib.Path(ziglang.__file__).resolve().parent / "zig"
    if not zig.exists():
        return None
    wrapper = cache_dir() / "zig-c++"
    text = f'#!/bin/sh\nexec "{zig}" c++ "$@"\n'
    if not wrapper.exists() or wrapper.read_text() != text:
        wrapper.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(wrapper, text)
        wrapper.chmod(0o755)
    return str(wrapper)


def _first_error(stderr: str) -> str:
    """The compiler's first error line (the one a user needs: later ones often follow from
    it), else its last line."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for marker in ("error:", "error"):
        for ln in lines:
            if marker in ln:
                return ln
    return lines[-1] if lines else "no message from the compiler"


def _native_width(cxx: str) -> int:
    """Doubles per native vector under `-march=native`, as vmath.h decides it: 8 where the
    compiler enables AVX-512, else 4 (AVX2 or scalar code). Asked of the compiler's
    preprocessor, not guessed from the CPU: it is the compiler's choice that counts."""
    if "width" not in _STATE:
        cmd = [cxx, _march(), "-dM", "-E", "-x", "c++", os.devnull]
        try:
            r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError) as e:
            raise RuntimeError(f"the C++ compiler {cxx} does not run: {e}") from e
        if r.returncode != 0:
            raise RuntimeError(f"the C++ compiler {cxx} fails on `{' '.join(cmd)}`: {_first_error(r.stderr)}")
        _STATE["width"] = 8 if "__AVX512F__" in r.stdout else 4
    return _STATE["width"]


def kernel_lanes(lanes: int | None = None) -> int:
    """The lane count the kernel runs for `lanes`: `lanes` itself (checked: 4, 8, 16 or 32,
    a multiple of the CPU's vector width, else `ValueError`) or, for None, one native
    vector. Raises `RuntimeError` where no compiler can say the vector width."""
    check_lanes(lanes)
    if sys.platform != "linux":
        raise RuntimeError(f"the native kernel is built on Linux only (this platform is {sys.platform!r})")
    width = _native_width(compiler())
    if lanes is None:
        return width
    if lanes % width:
        raise ValueError(f"`lanes` of the native engine must be a multiple of this CPU's vector width "
                         f"({width} doubles), got {lanes}.")
    return int(lanes)


def _flags(lanes: int) -> tuple[str, ...]:
    return (*(_march() if f == "-march=native" else f for f in FLAGS), f"-DJD_LANES={int(lanes)}")


def own_math(cxx: str) -> bool:
    """Whether the kernel uses its own exp/log1p/pow: `$JAXDRILL_NATIVE_MATH` = "own" (or
    "libmvec"), else where `cxx` finds no libmvec (not glibc, another CPU)."""
    choice = os.environ.get(MATH_ENV, "").strip().lower()
    if choice in ("own", "libmvec"):
        return choice == "own"
    if choice:
        raise ValueError(f"${MATH_ENV} must be 'own' or 'libmvec', got {choice!r}.")
    key = ("libmvec", cxx)
    if key not in _STATE:  # asked once per compiler and process
        try:
            r = subprocess.run([cxx, "-print-file-name=libmvec.so"], check=False, capture_output=True, text=True,
                               timeout=60)
            _STATE[key] = os.path.isabs(r.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            _STATE[key] = False
    return not _STATE[key]


def _link(cxx: str, lanes: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(compile flags, libraries) for `lanes` lanes with `cxx`."""
    if own_math(cxx):
        return (*_flags(lanes), "-DJD_NO_LIBMVEC"), ("-lm",)
    return _flags(lanes), LIBS


def _key(cxx: str, lanes: int, model) -> str:
    import jax
    import jaxlib

    try:
        version = subprocess.run([cxx, "--version"], check=False, capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        version = "?"
    h = hashlib.sha256()
    sources = (SOURCE.read_bytes(), *(hd.read_bytes() for hd in HEADERS), model_header(model).encode())
    flags, libs = _link(cxx, lanes)
    for part in (*sources, " ".join(flags + libs).encode(), version.encode(),
                 jaxlib.__version__.encode(), jax.ffi.include_dir().encode(), _cpu_flags().encode(),
                 sys.platform.encode()):
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:24]


def _write_atomic(path: pathlib.Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _compile(cmd: list[str], tmp: str, lib: pathlib.Path, failed: pathlib.Path, what: str) -> None:
    """Run the compile `cmd` (writing `tmp`) and rename its output to `lib`; a failure is
    written to `failed` (first line: the reason) and raised as `RuntimeError`."""
    try:
        r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        summary, details = f"{what} did not finish in {BUILD_TIMEOUT_S} s", ""
    except OSError as e:  # the compiler could not be started: nothing to remember
        raise RuntimeError(f"{what} could not start the compiler: {e}") from e
    else:
        if r.returncode == 0:
            os.replace(tmp, lib)  # atomic: a concurrent build renames an identical file
            return
        summary, details = f"{what} failed: {_first_error(r.stderr)}", r.stderr
    _write_atomic(failed, f"{summary}\n\n$ {' '.join(cmd)}\n{details}")
    raise RuntimeError(f"{summary} (the compiler's messages are in {failed})")


def library_path(lanes: int, model=None, directory: os.PathLike | None = None) -> pathlib.Path:
    """The compiled kernel of `lanes` lanes (4, 8, 16, 32) for the generated `model`
    (default: the paper's field, `models.default_model()`), this source, compiler, jaxlib and CPU,
    built into `directory` (default `cache_dir()`) if it is not there yet.
    Raises `RuntimeError` when it cannot be built (no compiler, compile error), also where
    an earlier build of the same key failed (its `.failed` file, read, not rerun)."""
    import jax

    if lanes not in LANE_COUNTS:
        raise ValueError(f"`lanes` must be one of {LANE_COUNTS}, got {lanes!r}.")
    cxx = compiler()
    model = _default_model() if model is None else model
    out_dir = pathlib.Path(directory) if directory is not None else cache_dir()
    stem = f"jaxdrill_native_{_key(cxx, lanes, model)}"
    lib, failed = out_dir / f"{stem}.so", out_dir / f"{stem}.failed"
    if lib.exists():
        return lib
    _remembered(failed)
    out_dir.mkdir(parents=True, exist_ok=True)
    # One build per key at a time: processes that start together (test workers, a cluster's
    # workers) wait for the first one's library instead of each running the compiler.
    lock_path = out_dir / f"{stem}.lock"
    with open(lock_path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if lib.exists():
            return lib
        _remembered(failed)
        fd, tmp = tempfile.mkstemp(prefix=stem + ".", suffix=".tmp.so", dir=out_dir)
        os.close(fd)
        header = out_dir / f"{stem}.model.h"  # kept beside the library: the C++ a user can read
        _write_atomic(header, model_header(model))
        flags, libs = _link(cxx, lanes)
        cmd = [cxx, *flags, f'-DJD_MODEL="{header}"', "-I", jax.ffi.include_dir(), str(SOURCE), "-o", tmp, *libs]
        try:
            _compile(cmd, tmp, lib, failed, f"compiling {SOURCE.name} ({lanes} lanes) with {cxx}")
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
            # Done (a library or a .failed file): a process that waits on this lock finds
            # it, and one that comes later finds it before it takes a lock.
            lock_path.unlink(missing_ok=True)
    return lib


def _remembered(failed: pathlib.Path) -> None:
    """Raise the `RuntimeError` of an earlier failed build of this key, if there was one."""
    if failed.exists():
        summary = failed.read_text().partition("\n")[0]
        raise RuntimeError(f"{summary} (remembered from an earlier build with the same compiler, flags and "
                           f"sources: delete {failed} to retry)")


def _register(lanes: int, model) -> dict:
    """Build (if needed) and load the library of `lanes` lanes and `model`, register its FFI
    targets."""
    import jax

    path = library_path(lanes, model)
    lib = ctypes.CDLL(str(path))  # RTLD_LOCAL: each lane count's symbols stay in its own library
    lib.jaxdrill_native_info.restype = ctypes.c_char_p
    info = lib.jaxdrill_native_info().decode()
    if f"lanes={lanes} " not in info + " " or f"model={model.key}" not in info:
        raise RuntimeError(f"the kernel {path} reports {info!r}, not {lanes} lanes and model {model.key}: delete it "
                           "to rebuild")
    for name, sym in TARGETS.items():
        jax.ffi.register_ffi_target(target_name(name, lanes, model), jax.ffi.pycapsule(getattr(lib, sym)),
                                    platform="cpu")
    return {"lib": lib, "path": path, "info": info}


def load(lanes: int | None = None, model=None):
    """Build (if needed), load and register the kernel of `lanes` lanes (None: one native
    vector) for the generated `model` (default `models.default_model()`) once per process; returns
    the `ctypes.CDLL`. Raises `RuntimeError` where that is not possible here (the reason is
    kept for the process), `ValueError` for a lane count the kernel cannot run
    (`kernel_lanes`)."""
    n = kernel_lanes(lanes)
    model = _default_model() if model is None else model
    key = (n, model.key)
    if key not in _STATE:
        try:
            _STATE[key] = _register(n, model)
        except (RuntimeError, OSError, AttributeError) as e:  # remembered, reported by available()
            _STATE[key] = str(e) if isinstance(e, RuntimeError) else f"loading the native kernel failed: {e}"
    if isinstance(_STATE[key], str):
        raise RuntimeError(_STATE[key])
    return _STATE[key]["lib"]


def available(lanes: int | None = None) -> tuple[bool, str]:
    """`(True, description)` where the native kernel of `lanes` lanes (None: one native
    vector) is built and registered, else `(False, reason)`. Builds it at the first call
    (3-8 s for 4 or 8 lanes, 35-80 s for 16 or 32, measured on 2 cores); later calls are
    free. `ValueError` for a lane count it cannot run."""
    try:
        load(lanes)
    except RuntimeError as e:
        return False, str(e)
    kernel = _STATE[(kernel_lanes(lanes), _default_model().key)]
    return True, f"native kernel {kernel['info']} ({kernel['path']})"


def status(lanes: int | None = None) -> dict:
    """The kernel of `lanes` lanes (None: one native vector) as `jaxdrill info` reports it:
    `available`, else the `reason`; where available its `lanes`, `kernel` (ISA, lanes,
    columns) and `library` path; the `compiler` (or why there is none) and the `cache`
    directory. Builds the kernel like `available()`."""
    ok, why = available(lanes)
    try:
        cxx = compiler()
    except RuntimeError as e:
        cxx = str(e)
    out = {"available": ok, "reason": None if ok else why, "lanes": None, "kernel": None, "library": None,
           "compiler": cxx, "cache": str(cache_dir())}
    if ok:
        n = kernel_lanes(lanes)
        k = _STATE[(n, _default_model().key)]
        out.update(lanes=n, kernel=k["info"], library=str(k["path"]))
    return out
