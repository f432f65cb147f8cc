"""The README's first two commands are what a new user runs: the first block (install and
demo) must run top to bottom as written in a fresh shell on a fresh clone, and `.ci/run`
must run exactly the second (the test command)."""

from __future__ import annotations

import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def bash_blocks(text: str) -> list[str]:
    """The bodies of the ```bash blocks of a Markdown text, in order."""
    return [m.group(1) for m in re.finditer(r"^```bash\n(.*?)^```", text, flags=re.S | re.M)]


def test_bash_blocks_parser():
    text = "x\n```bash\na b\nc\n```\n```python\nno\n```\n```bash\nd\n```\n"
    assert bash_blocks(text) == ["a b\nc\n", "d\n"]


def test_first_blocks_are_install_demo_and_tests():
    text = README.read_text()
    first_code = re.search(r"^```(\w*)", text, flags=re.M)
    assert first_code.group(1) == "bash", "the README's first code block must be the install + demo command"
    install, tests = bash_blocks(text)[:2]
    assert "python3 -m venv .venv" in install and ".venv/bin/jaxdrill demo" in install
    # Bare `jaxdrill` is not on PATH in a fresh shell: every command uses the venv's executables.
    for line in install.strip().splitlines():
        for cmd in re.split(r"&&|;", line):
            word = cmd.split()[0]
            assert word in ("python3", "cd", "git") or word.startswith(".venv/bin/"), cmd
    assert tests.strip() == ".venv/bin/python -m pytest -q"
    ci = (ROOT / ".ci" / "run").read_text()
    assert tests.strip() in ci.splitlines()  # .ci/run runs exactly the README's test command


def _fresh_copy(dst: pathlib.Path) -> pathlib.Path:
    """A clone of the repository's committed state (a copy of the tree where there is no git)."""
    if (ROOT / ".git").exists() and shutil.which("git"):
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(dst)], check=True)
    else:
        shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(".venv", "*.npz", "__pycache__", "jaxdrill_demo"))
    return dst


@pytest.mark.slow
def test_first_block_runs_as_written_in_a_fresh_shell(tmp_path):
    """Runs the install + demo block in a fresh clone with a clean environment (no
    activated venv, no jaxdrill on PATH), as a new user would; 85-100 s with a warm pip cache (2 cores)."""
    install = bash_blocks(README.read_text())[0]
    clone = _fresh_copy(tmp_path / "clone")
    # A new user's shell: no activated venv, and none of the test run's own settings
    # (tests/conftest.py's compilation cache and EQX_ON_ERROR).
    harness = ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "JAX_COMPILATION_CACHE_DIR",
               "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "EQX_ON_ERROR")
    env = {k: v for k, v in os.environ.items() if k not in harness and not k.startswith("PYTEST_")}
    venv_bin = str(pathlib.Path(sys.prefix) / "bin")
    env["PATH"] = os.pathsep.join(d for d in env.get("PATH", "").split(os.pathsep) if d != venv_bin)
    t0 = time.perf_counter()
    run = subprocess.run(["bash", "-e", "-c", install], cwd=clone, env=env, capture_output=True, text=True,
                         timeout=1200)
    wall = time.perf_counter() - t0
    print(f"README first block: rc {run.returncode}, {wall:.0f} s")
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    out = clone / "jaxdrill_demo"
    assert (out / "summary.md").is_file()
    summary = (out / "summary.md").read_text()
    for preset in ("normal", "bounce_stickslip", "bounce_whirl"):
        assert preset in summary
    assert len(list(out.glob("*.png"))) >= 3
