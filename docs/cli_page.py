"""The command line's reference page, written from the parsers themselves.

`docs/api/cli.md` is the `--help` of `jaxdrill` and of each of its subcommands, as
`jaxdrill.cli` builds them (`jaxdrill.cli.SUBCOMMANDS`, in the order of `jaxdrill --help`),
so the page and the help a user gets cannot disagree:

    python docs/cli_page.py           # rewrite docs/api/cli.md
    python docs/cli_page.py --check   # exit 1 if docs/api/cli.md is not what the parsers give

`tests/test_docs_site.py` runs the check. The help is formatted at a fixed width, so the page
does not depend on the terminal that wrote it.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Run as `python docs/cli_page.py`, docs/ comes first on the path, where a script named like a
# standard module would shadow it: the imports come from the root instead.
sys.path[:] = [str(ROOT)] + [d for d in sys.path if pathlib.Path(d or ".").resolve() != ROOT / "docs"]
PAGE = ROOT / "docs" / "api" / "cli.md"
WIDTH = 100  # columns of the formatted help (argparse reads $COLUMNS)

HEADER = """# Command line

The `jaxdrill` command (also `python -m jaxdrill`), installed with the package. Every
subcommand that solves takes the fields of `SolveSettings` as options (`--solver --rtol --atol
--contact --delta --max-steps`), every subcommand that builds a drill string takes `--preset`,
`--set FIELD=VALUE` (a value in the field's unit or with a unit suffix, `jaxdrill params`) and
`--top-drive`. Exit codes: 0 success; 1 a run failed (a solver result code other than 0); 2 bad
arguments (one line `jaxdrill: error: ...` on stderr).

This page is the help the parsers print, written by `python docs/cli_page.py` from
`jaxdrill.cli` (`tests/test_docs_site.py` checks that it is current). The Python functions
behind the subcommands are in the [API reference](index.md); examples of each command are in
[Getting started](../getting-started.md) and the [guide](../guide/sweeps.md).
"""

FOOTER = """## Extending the command line (Python)

A subcommand is a function that adds its options to an `argparse` parser and a function
`run(args) -> int`, registered with `register`; the helpers below are what the built-in
subcommands share (`jaxdrill.cli`).

::: jaxdrill.cli.main

::: jaxdrill.cli.register

::: jaxdrill.cli.Subcommand

::: jaxdrill.cli.SUBCOMMANDS

::: jaxdrill.cli.CLIError

::: jaxdrill.cli.add_parameter_options

::: jaxdrill.cli.parameters_from_args

::: jaxdrill.cli.add_solver_options

::: jaxdrill.cli.solve_settings
"""


def _parsers():
    """(name, one-line help, parser) of `jaxdrill` itself and of every subcommand."""
    from jaxdrill import cli

    root = cli._build_parser()
    sub = next(a for a in root._actions if isinstance(a, argparse._SubParsersAction))
    out = [("jaxdrill", root.description, root)]
    for name, cmd in cli.SUBCOMMANDS.items():
        out.append((name, cmd.help, sub.choices[name]))
    return out


def render() -> str:
    """The page's text."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        parts = [HEADER]
        for name, help_line, parser in _parsers():
            title = "`jaxdrill`" if name == "jaxdrill" else f"`jaxdrill {name}`"
            line = help_line.strip().rstrip(".")
            parts.append(f"## {title}\n\n{line[:1].upper() + line[1:]}.\n\n```text\n{parser.format_help().rstrip()}\n```\n")
        parts.append(FOOTER)
        return "\n".join(parts)
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check docs/api/cli.md (exit 1 if it is stale)")
    args = ap.parse_args(argv)
    text = render()
    current = PAGE.read_text() if PAGE.exists() else ""
    if args.check:
        if current != text:
            print(f"{PAGE.relative_to(ROOT)} is stale (run python docs/cli_page.py)")
            return 1
        print(f"up to date: {PAGE.relative_to(ROOT)}")
        return 0
    if current != text:
        PAGE.write_text(text)
        print(f"rewrote {PAGE.relative_to(ROOT)}")
    else:
        print(f"up to date: {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
