"""Measured numbers from one source: every number or table a page quotes from a measurement
is a mark on a data file of `docs/data/` (`docs/fill_numbers.py`), and the pages hold what the
files say. A page whose marks no longer match its data file fails here, and so does a mark
that names a missing file or an entry the file does not have."""

from __future__ import annotations

import importlib.util
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _numbers():
    """docs/fill_numbers.py as a module (it is a script beside the pages, not part of the package)."""
    spec = importlib.util.spec_from_file_location("docs_numbers", ROOT / "docs" / "fill_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _marks():
    """(page, line, kind, file, path, format) of every mark of every page."""
    nb = _numbers()
    out = []
    for page in nb.pages():
        text = page.read_text()
        for kind, rx in (("n", nb.NUMBER), ("table", nb.TABLE)):
            for m in rx.finditer(text):
                line = text.count("\n", 0, m.start()) + 1
                spec = m.group(3) if kind == "n" else None
                out.append((page.relative_to(ROOT), line, kind, m.group(1), m.group(2), spec))
    return out


def test_the_pages_quote_their_data_files():
    """Some pages do quote measurements (the marks are found at all)."""
    files = {f for *_, f, _, _ in _marks()}
    assert {"pipe", "bench_pipe", "wall_stiffness"} <= files, files


def test_every_mark_resolves():
    """Every mark names a data file that exists and an entry it holds; a number's format
    applies to its value and a table's entry is a list of lines."""
    nb = _numbers()
    docs, bad = {}, []
    for page, line, kind, name, path, spec in _marks():
        where = f"{page}:{line} <!--{kind}:{name}:{path}-->"
        file = nb.DATA / f"{name}.json"
        if not file.is_file():
            bad.append(f"{where}: no data file {file.relative_to(ROOT)}")
            continue
        doc = docs.setdefault(name, json.loads(file.read_text()))
        try:
            v = nb.value(doc, path)
        except (KeyError, IndexError, ValueError, TypeError) as e:
            bad.append(f"{where}: {e}")
            continue
        if kind == "table":
            if not (isinstance(v, list) and all(isinstance(s, str) for s in v)):
                bad.append(f"{where}: not a list of markdown lines")
        else:
            try:
                nb._fmt(v, spec)
            except (TypeError, ValueError) as e:
                bad.append(f"{where}: format {spec!r} of {v!r}: {e}")
    assert not bad, "marks that do not resolve:\n" + "\n".join(bad)


def test_numbers_check_passes():
    """`python docs/fill_numbers.py --check` finds no stale page (run it without --check to fill
    the marks after a data file changed)."""
    run = subprocess.run([sys.executable, str(ROOT / "docs" / "fill_numbers.py"), "--check"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr


def test_render_fills_numbers_and_tables(tmp_path, monkeypatch):
    """The mark syntax: a number with a format, a per-cent format, a table; text outside the
    marks untouched."""
    nb = _numbers()
    (tmp_path / "d.json").write_text(json.dumps({"rows": [{"x": 0.1234}], "t": ["| a |", "|---|"]}))
    monkeypatch.setattr(nb, "DATA", tmp_path)
    text = ("a <!--n:d:rows.0.x:.2f-->?<!--/n--> b <!--n:d:rows.0.x:.1f%-->?<!--/n-->\n"
            "<!--table:d:t-->\nold\n<!--/table-->\n")
    assert nb.render(text) == ("a <!--n:d:rows.0.x:.2f-->0.12<!--/n--> b <!--n:d:rows.0.x:.1f%-->12.3<!--/n-->\n"
                               "<!--table:d:t-->\n| a |\n|---|\n<!--/table-->\n")


def test_no_line_starts_with_a_number_mark():
    """A line that starts with an HTML comment opens an HTML block in markdown (on the site
    and on GitHub), which cuts the paragraph in two: a mark needs a word before it."""
    nb = _numbers()
    bad = []
    for page in nb.pages():
        fence = False
        for i, line in enumerate(page.read_text().splitlines(), 1):
            fence ^= line.lstrip().startswith("```")
            if not fence and line.lstrip().startswith("<!--n:"):
                bad.append(f"{page.relative_to(ROOT)}:{i}")
    assert not bad, bad
