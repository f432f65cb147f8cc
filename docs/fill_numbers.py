"""Measured numbers from one source: the pages quote the data files their scripts wrote.

Every experiment and benchmark writes what it measured (values, command, date, machine,
package version) to a JSON file in `docs/data/`. A page that quotes a measured number
does not type it; it marks it, and this script fills the mark from the file:

    the native engine runs <!--n:bench_pipe:rows.3.real_time_x_1core:.0f-->2900<!--/n-->x real time

- `<!--n:FILE:PATH:FORMAT-->...<!--/n-->`: the value at PATH (dot-separated keys and list
  indices) of `docs/data/FILE.json`, formatted with FORMAT (a Python format spec; empty: str,
  `%` suffix: a fraction shown in per cent, e.g. `.1f%`);
- `<!--table:FILE:PATH-->...<!--/table-->`: the markdown lines (a list of strings) at PATH,
  e.g. the table a script rendered.

    python docs/fill_numbers.py           # rewrite README.md and docs/*.md in place
    python docs/fill_numbers.py --check   # exit 1 and list the pages whose numbers are stale

`tests/test_docs_numbers.py` runs the check, so a page cannot drift from its measurement and
two pages cannot disagree about one number.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data"
NUMBER = re.compile(r"<!--n:([\w.-]+):([^:>]+):([^>]*)-->(.*?)<!--/n-->", re.S)
TABLE = re.compile(r"<!--table:([\w.-]+):([^>]+)-->\n(.*?)<!--/table-->", re.S)

__all__ = ["render", "pages", "value"]


def value(doc, path: str):
    """The entry of `doc` (parsed JSON) at the dotted `path` (list indices as numbers)."""
    cur = doc
    for part in path.split("."):
        if isinstance(cur, list):
            cur = cur[int(part)]
        elif part in cur:
            cur = cur[part]
        else:
            raise KeyError(f"no entry {part!r} (path {path!r}); keys: {sorted(cur)[:12]}")
    return cur


def _fmt(v, spec: str) -> str:
    if spec.endswith("%"):
        return format(100.0 * float(v), spec[:-1])
    return format(v, spec) if spec else str(v)


def render(text: str, cache: dict | None = None) -> str:
    """`text` with every number and table mark filled from `docs/data/`."""
    cache = {} if cache is None else cache

    def load(name):
        if name not in cache:
            cache[name] = json.loads((DATA / f"{name}.json").read_text())
        return cache[name]

    def number(m):
        name, path, spec, _ = m.groups()
        return f"<!--n:{name}:{path}:{spec}-->{_fmt(value(load(name), path), spec)}<!--/n-->"

    def table(m):
        name, path, _ = m.groups()
        lines = value(load(name), path)
        return f"<!--table:{name}:{path}-->\n" + "\n".join(lines) + "\n<!--/table-->"

    return NUMBER.sub(number, TABLE.sub(table, text))


def pages() -> list[pathlib.Path]:
    """The pages that may quote measurements: the README and every docs page."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only list the stale pages (exit 1 if any)")
    args = ap.parse_args(argv)
    cache, stale, broken = {}, [], []
    for page in pages():
        text = page.read_text()
        try:
            new = render(text, cache)
        except (OSError, KeyError, IndexError, ValueError, TypeError) as e:
            # a mark naming a missing file or entry: name the page, leave it as it is
            broken.append(f"{page.relative_to(ROOT)}: {type(e).__name__}: {e}")
            continue
        if new != text:
            stale.append(page.relative_to(ROOT))
            if not args.check:
                page.write_text(new)
    if broken:
        print("marks that do not resolve:\n  " + "\n  ".join(broken))
    if args.check and stale:
        print("stale numbers in: " + ", ".join(map(str, stale)) + " (run python docs/fill_numbers.py)")
        return 1
    if broken:
        return 1
    print(("rewrote " if stale else "up to date: ") + (", ".join(map(str, stale)) or f"{len(pages())} pages"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
