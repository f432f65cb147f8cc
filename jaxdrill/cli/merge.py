"""`jaxdrill merge`: join the parts of one sweep (`jaxdrill sweep --part K/N --out ...`, e.g.
the tasks of a SLURM job array) into one result file."""

from __future__ import annotations

import argparse
import json

import numpy as np

import jaxdrill as jd

from .common import CLIError, add_mkdir_option, jsonable, output_path, register


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("parts", nargs="+", metavar="PART.npz",
                        help="the part files (jaxdrill sweep --part K/N --out PART.npz), all N of them, any order")
    parser.add_argument("--out", metavar="MAP.npz", required=True, help="the merged result")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_mkdir_option(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")


def run(args: argparse.Namespace) -> int:
    out_path = output_path(args.out, "--out", args.mkdir, suffix=".npz")
    if out_path.exists() and not args.overwrite:
        raise CLIError(f"--out {out_path}: exists; pass --overwrite to replace it")
    parts = []
    for name in args.parts:
        try:
            parts.append(jd.SweepResult.load(name))
        except OSError as e:  # missing, a directory, unreadable
            raise CLIError(f"{name}: {e.strerror or e}") from None
        except (ValueError, KeyError) as e:  # the message names the path and what the file is
            raise CLIError(" ".join(str(e).split())) from None
    try:
        res = jd.SweepResult.merge(parts, names=args.parts)
    except ValueError as e:  # names the offending part files
        raise CLIError(" ".join(str(e).split()).replace("`merge`: ", "")) from None
    try:
        res.save(out_path)
    except OSError as e:
        raise CLIError(f"--out {out_path}: {e.strerror or e}") from None
    n_failed = int(np.sum(res.failed))
    if args.json:
        print(json.dumps(jsonable({"parts": list(args.parts), "out": str(out_path), "dims": list(res.dims),
                                   "shape": list(res.shape), "failed_points": n_failed,
                                   "fingerprint": res.meta.get("fingerprint"), "timing": res.meta.get("timing", {})}),
                         indent=2, ensure_ascii=False))
    else:
        print(f"merged {len(parts)} parts")
        print(res.summary())
        print(f"wrote {out_path}")
    return 0 if n_failed == 0 else 1


register(
    "merge",
    help="join the parts of one sweep (jaxdrill sweep --part K/N) into one result",
    add_arguments=add_arguments,
    run=run,
    description="Join the N part files of one sweep, computed by separate processes with "
    "`jaxdrill sweep --part K/N --out PART.npz` (for instance the tasks of a SLURM job array), into one "
    "result file. Parts of a different sweep, parts split a different way, a part given twice or a "
    "missing part are refused, naming the files. Exit code 1 if some point's solve failed.",
)
