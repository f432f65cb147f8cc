"""An estimate of the memory a save grid takes, checked before it is allocated.

`simulate` keeps every save time of the run; a sweep keeps the window's save grid of every
lane of a chunk. A horizon such as `t1=1e9` s at the default 0.01 s spacing would ask for
terabytes: instead of an allocation failure deep inside XLA (or a machine that swaps), the
caller gets a `ValueError` with the estimate in GiB and the arguments that change it.
"""

from __future__ import annotations

import os

__all__ = ["BYTES_PER_SAMPLE", "MEMORY_FRACTION", "check_save_memory", "memory_limit"]

# float64 values held per lane and save time: 9 states, 8 forces and inputs (F_ob, T_ob,
# F_cr, F_ct, p_b, omega, wob, rop) and the time: a lower bound of what a solve holds.
BYTES_PER_SAMPLE = 8 * 18
MEMORY_FRACTION = 0.5  # of the device's (or, on the CPU, the machine's) memory
GIB = 2.0**30


def memory_limit(device=None) -> tuple[float, str]:
    """(bytes, description) of the memory a save grid may take: `MEMORY_FRACTION` of the
    accelerator's memory for a GPU/TPU `device`, else of the machine's physical memory."""
    if device is not None and getattr(device, "platform", "cpu") != "cpu":
        try:
            stats = device.memory_stats() or {}
        except (RuntimeError, NotImplementedError, AttributeError):  # unsupported: the host's memory
            stats = {}
        if "bytes_limit" in stats:
            total = float(stats["bytes_limit"])
            return MEMORY_FRACTION * total, f"{MEMORY_FRACTION:.0%} of the {device.platform} device's {total / GIB:.1f} GiB"
    try:
        total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        total = 16 * GIB
    return MEMORY_FRACTION * total, f"{MEMORY_FRACTION:.0%} of this machine's {total / GIB:.1f} GiB"


def check_save_memory(n_save: int, lanes: int, what: str, options: str, device=None) -> float:
    """Raise `ValueError` if `lanes` trajectories of `n_save` save times each would take
    more than `memory_limit(device)`; returns the estimate in bytes otherwise. `what` says
    whose save grid it is (the message's start), `options` which arguments change it."""
    need = float(n_save) * float(lanes) * BYTES_PER_SAMPLE
    limit, limit_text = memory_limit(device)
    if need > limit:
        raise ValueError(
            f"{what}: the save grid of {int(n_save):,} save times x {int(lanes)} "
            f"{'lane' if lanes == 1 else 'lanes'} needs about {need / GIB:,.1f} GiB, more than the "
            f"{limit / GIB:.1f} GiB allowed ({limit_text}); {options}."
        )
    return need
