"""Helpers shared by the CLI tests: run the command line in this process (`run_main`, the
default: it shares this process's compiled functions) or as `python -m jaxdrill` in a
subprocess (`run_cli`, once per subcommand family: the real entry point, exit codes and
streams of a fresh interpreter), and check PNG files. Both return an object with
`returncode`, `stdout` and `stderr`."""

import contextlib
import io
import os
import subprocess
import sys
import types

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(*args, cwd=None, timeout=180):
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    return subprocess.run(
        [sys.executable, "-m", "jaxdrill", *args],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout,
    )


def run_main(*args, cwd=None):
    """`jaxdrill ARGS...` through `jaxdrill.cli.main` in this process, in the folder `cwd`
    (default the current one), its stdout and stderr captured."""
    from jaxdrill.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(here)
    return types.SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue(), args=args)


def is_png(path):
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC and os.path.getsize(path) > 10_000
