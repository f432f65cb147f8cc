"""Parts of one sweep computed by separate processes (`sweep(part=(k, n))`, `jaxdrill
sweep --part k/n`, a SLURM job array) and the checks that their merge is whole.

A part is identified by its sweep's fingerprint (the same in every part: the grid,
parameters, configuration and the whole sweep's chunk plan) and by `meta["part"] = [k,
n]`. Which points part k holds is decided by `plan.plan_chunks`: whole chunks where the
sweep has at least n of them, else every n-th point (or walk) from the k-th.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_part", "parse_part", "check_parts"]


def check_part(part) -> tuple[int, int] | None:
    """`part` as (k, n) with 0 <= k < n, or None; else `ValueError` naming it."""
    if part is None:
        return None
    try:
        k, n = part
    except (TypeError, ValueError):
        k = n = None
    integers = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (k, n))
    if not (integers and n >= 1 and 0 <= k < n):
        raise ValueError(f"`part` must be (k, n), integers with 0 <= k < n, got {part!r}.")
    return int(k), int(n)


def parse_part(text: str) -> tuple[int, int]:
    """`"k/n"` (the command line's `--part`, e.g. `$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`)
    as (k, n); `ValueError` naming the text otherwise."""
    k, sep, n = str(text).partition("/")
    try:
        if not sep:
            raise ValueError
        return check_part((int(k), int(n)))
    except ValueError:
        raise ValueError(f"--part must be K/N, integers with 0 <= K < N (part K of N, counted from 0), "
                         f"got {text!r}.") from None


def check_parts(metas: list[dict], names: list[str]) -> None:
    """Refuse, naming the offending ones, parts that cannot make one whole sweep: parts of
    different sweeps (fingerprints), a mix of labelled and unlabelled parts, different
    part counts, a part given twice, or a missing part. `names` label the parts in the
    messages (file paths on the command line)."""
    if not metas:
        raise ValueError("`merge` needs at least one SweepResult.")
    fp0 = metas[0].get("fingerprint")
    for m, name in zip(metas[1:], names[1:]):
        if m.get("fingerprint") != fp0:
            raise ValueError(f"`merge`: {name} is a part of a different sweep than {names[0]} "
                             f"(fingerprint {m.get('fingerprint')} != {fp0}); parts must come from the same call.")
    labels = [m.get("part") for m in metas]
    if all(lab is None for lab in labels):
        return  # parts made by hand (masks): the point count check of `merge` decides
    unlabelled = [name for lab, name in zip(labels, names) if lab is None]
    if unlabelled:
        raise ValueError(f"`merge`: {', '.join(unlabelled)} {'is' if len(unlabelled) == 1 else 'are'} not a part "
                         "(no `part` in its metadata) but the others are.")
    counts = {int(lab[1]) for lab in labels}
    if len(counts) != 1:
        raise ValueError(f"`merge`: the parts split the sweep different ways: "
                         f"{', '.join(f'{name} is part {lab[0]}/{lab[1]}' for lab, name in zip(labels, names))}.")
    (n,) = counts
    seen: dict[int, str] = {}
    for lab, name in zip(labels, names):
        k = int(lab[0])
        if k in seen:
            raise ValueError(f"`merge`: {seen[k]} and {name} are both part {k}/{n}.")
        seen[k] = name
    missing = [k for k in range(n) if k not in seen]
    if missing:
        raise ValueError(f"`merge`: part{'s' if len(missing) > 1 else ''} {', '.join(f'{k}/{n}' for k in missing)} "
                         f"of this sweep {'are' if len(missing) > 1 else 'is'} missing (given: "
                         f"{', '.join(f'{seen[k]} = {k}/{n}' for k in sorted(seen))}).")
