"""The memory jaxdrill may use, and an estimate of what a save grid takes, checked before
it is allocated.

`simulate` keeps every save time of the run; a sweep keeps the window's save grid of every
lane of a chunk. A horizon such as `t1=1e9` s at the default 0.01 s spacing would ask for
terabytes: instead of an allocation failure deep inside XLA (or a machine that swaps), the
caller gets a `ValueError` with the estimate in GiB and the arguments that change it.

The limit (`memory_limit`) is `MEMORY_FRACTION` of the memory available now (Linux:
`MemAvailable` of /proc/meminfo; elsewhere the machine's physical memory), or of an
accelerator's memory; the environment variable `JAXDRILL_MEMORY_LIMIT` (bytes, or a
number with a unit: "200MB", "1.5GiB") sets it instead, for every check (tests use it to
set an artificially small limit).
"""

from __future__ import annotations

import os
import re

__all__ = ["BYTES_PER_SAMPLE", "MEMORY_FRACTION", "MEMORY_LIMIT_ENV", "check_save_memory", "memory_limit",
           "parse_bytes", "size_text"]

# float64 values held per lane and save time: 9 states, 8 forces and inputs (F_ob, T_ob,
# F_cr, F_ct, p_b, omega, wob, rop) and the time: a lower bound of what a solve holds.
BYTES_PER_SAMPLE = 8 * 18
MEMORY_FRACTION = 0.5  # of the device's (or, on the CPU, the machine's available) memory
MEMORY_LIMIT_ENV = "JAXDRILL_MEMORY_LIMIT"
GIB = 2.0**30
_UNITS = {"": 1, "b": 1, "kb": 1e3, "mb": 1e6, "gb": 1e9, "tb": 1e12,
          "k": 2**10, "kib": 2**10, "m": 2**20, "mib": 2**20, "g": 2**30, "gib": 2**30, "t": 2**40, "tib": 2**40}


def parse_bytes(text: str, name: str = MEMORY_LIMIT_ENV) -> float:
    """Bytes of `text`: a number with an optional unit (B, kB, MB, GB, TB powers of 1000;
    KiB, MiB, GiB, TiB or K, M, G, T powers of 1024), e.g. "200MB", "1.5 GiB", "123456";
    `ValueError` naming `name` and the text otherwise."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
    unit = m.group(2).lower() if m else None
    if m is None or unit not in _UNITS or float(m.group(1)) <= 0:
        raise ValueError(f"`{name}` must be a size > 0 in bytes, optionally with a unit (e.g. 200MB, 1.5GiB), "
                         f"got {text!r}.")
    return float(m.group(1)) * _UNITS[unit]


def size_text(n_bytes: float) -> str:
    """`n_bytes` for a message: "512 B", "3.4 MiB", "11.4 GiB"."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n_bytes >= size:
            return f"{n_bytes / size:,.1f} {unit}"
    return f"{n_bytes:,.0f} B"


def _host_memory() -> tuple[float, str]:
    """(bytes, description) of the host memory available now: MemAvailable (Linux), else
    the physical memory (os.sysconf), else 16 GiB."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    total = float(line.split()[1]) * 1024  # kB
                    return total, f"the {total / GIB:.1f} GiB this machine has available now"
    except OSError:
        pass
    try:
        total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        total = 16 * GIB
    return total, f"this machine's {total / GIB:.1f} GiB"


def memory_limit(device=None) -> tuple[float, str]:
    """(bytes, description) of the memory jaxdrill may use: `JAXDRILL_MEMORY_LIMIT` where set;
    else `MEMORY_FRACTION` of the accelerator's memory for a GPU/TPU `device`, or of the
    host memory available now."""
    env = os.environ.get(MEMORY_LIMIT_ENV)
    if env:
        limit = parse_bytes(env)
        return limit, f"{MEMORY_LIMIT_ENV}={env}"
    if device is not None and getattr(device, "platform", "cpu") != "cpu":
        try:
            stats = device.memory_stats() or {}
        except (RuntimeError, NotImplementedError, AttributeError):  # unsupported: the host's memory
            stats = {}
        if "bytes_limit" in stats:
            total = float(stats["bytes_limit"])
            return MEMORY_FRACTION * total, f"{MEMORY_FRACTION:.0%} of the {device.platform} device's {total / GIB:.1f} GiB"
    total, text = _host_memory()
    return MEMORY_FRACTION * total, f"{MEMORY_FRACTION:.0%} of {text}; {MEMORY_LIMIT_ENV} sets it"


def check_save_memory(n_save: int, lanes: int, what: str, options: str, device=None) -> float:
    """Raise `ValueError` if `lanes` trajectories of `n_save` save times each would take
    more than `memory_limit(device)`; returns the estimate in bytes otherwise. `what` says
    whose save grid it is (the message's start), `options` which arguments change it."""
    need = float(n_save) * float(lanes) * BYTES_PER_SAMPLE
    limit, limit_text = memory_limit(device)
    if need > limit:
        raise ValueError(
            f"{what}: the save grid of {int(n_save):,} save times x {int(lanes)} "
            f"{'lane' if lanes == 1 else 'lanes'} needs about "
            f"{f'{need / GIB:,.1f} GiB' if need >= GIB else size_text(need)}, more than the "
            f"{size_text(limit)} allowed ({limit_text}); {options}."
        )
    return need
