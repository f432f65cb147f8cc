"""The command line of the experiments that come in named sizes (`top_drive.py`,
`uncertainty.py`, `whirl_recovery.py`): `--size NAME` (default "default") and `--out DIR`
(default `experiments/out/`). No side effects on import (unlike `_common`, which sets the
host device count before JAX)."""

from __future__ import annotations

import argparse
import json
import pathlib

OUT = pathlib.Path(__file__).resolve().parent / "out"


def size_args(doc: str, sizes: dict, argv=None) -> tuple[argparse.Namespace, dict]:
    """(the parsed `--size`/`--out`, the chosen size's settings); `doc` is the script's
    docstring (its first line describes the command)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--size", choices=sorted(sizes), default="default")
    ap.add_argument("--out", type=pathlib.Path, default=OUT)
    args = ap.parse_args(argv)
    return args, sizes[args.size]


def write_results(out: pathlib.Path, stem: str, doc: dict, lines: list[str]) -> None:
    """`doc` as `<stem>.json` and `lines` as `<stem>.md` in `out` (created), and the lines
    printed: what every sized script leaves behind."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=1))
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
