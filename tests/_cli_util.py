"""Helpers shared by the CLI tests: run `python -m jaxdrill` and check PNG files."""

import os
import subprocess
import sys

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(*args, cwd=None, timeout=180):
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    return subprocess.run(
        [sys.executable, "-m", "jaxdrill", *args],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout,
    )


def is_png(path):
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC and os.path.getsize(path) > 10_000
