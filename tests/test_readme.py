"""The README's first two commands are what a new user runs: the first block (install and
demo) must run top to bottom as written in a fresh shell on a fresh clone, and `.ci/run`
must run exactly the second (the test command). Its Python examples run top to bottom in
one fresh folder (`-m slow`), and no two of its examples write the same result file (a
sweep refuses to overwrite another sweep's file)."""

from __future__ import annotations

import json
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


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```python blocks of a Markdown text, in order."""
    return [m.group(1) for m in re.finditer(r"^```python\n(.*?)^```", text, flags=re.S | re.M)]


# A Python block that cannot run here starts with this line, followed by why.
NOT_RUN = "# not run by tests:"

# Result files (.npz, .nc, .json) an example writes: CLI options and Python keywords or
# methods with a literal. Figures and the demo's folder may be written again: they are
# replaced, never refused.
_WRITES = re.compile(r"""(?:--out[ =]|--save[ =]|\bout=f?"|\.save\(f?"|\.to_netcdf\(f?")([^\s"';,)]+\.(?:npz|nc|json))""")


def test_python_blocks_parser():
    text = "```python\na = 1\n```\n```bash\nno\n```\n```python\nb = 2\nc\n```\n"
    assert python_blocks(text) == ["a = 1\n", "b = 2\nc\n"]
    assert _WRITES.findall('x --out map.npz; jd.sweep(p, g, out="m2.npz"); r.save("b.npz")') == \
        ["map.npz", "m2.npz", "b.npz"]


def test_examples_write_distinct_result_files():
    """Run in one folder, the README's examples never meet another example's result file
    (a sweep of another grid there is refused: "holds a different sweep")."""
    text = README.read_text()
    blocks = bash_blocks(text) + python_blocks(text)
    seen: dict[str, str] = {}
    for block in blocks:  # within one block a name may recur (alternatives: merge by CLI or in Python)
        for name in dict.fromkeys(_WRITES.findall(block)):
            assert name not in seen, f"{name} is written by two examples:\n{seen[name]}\n---\n{block}"
            seen[name] = block
    assert {"map.npz", "map_steady.npz", "map_dask.npz", "map64.npz"} <= set(seen), sorted(seen)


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
    activated venv, no jaxdrill on PATH), as a new user would; 1.5-2 min with a warm pip cache (2 cores)."""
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


# Runs the blocks as one interactive session would (a notebook, `python -i`): one namespace,
# in order, with `__name__ == "__main__"`; from `-c`, so that Dask's spawned worker
# processes find no main file to import again (with a script they would run every block).
_SESSION = r"""
import json, sys, time
timings = []
for i, code in enumerate(json.load(open(sys.argv[1]))):
    if code.startswith(sys.argv[2]):
        timings.append(None)
        continue
    t0 = time.perf_counter()
    exec(compile(code, f"README.md python block {i}", "exec"), globals())
    timings.append(time.perf_counter() - t0)
    print(f"README python block {i}: {timings[-1]:.1f} s", file=sys.stderr, flush=True)
json.dump(timings, open("timings.json", "w"))
"""


@pytest.mark.slow
def test_python_blocks_run_in_order_in_one_fresh_folder(tmp_path):
    """Every ```python block of the README, top to bottom, in one process and one empty
    folder: no example stops on another's file, and every file they name is written. A
    block marked `# not run by tests: <why>` is left out (only the `jax.distributed` one,
    which needs one process per host). Measured 2026-12-21 on 2 cores with the tests'
    compilation cache filled: 170 s (the first run 14 s, sensitivities 13 s, settings 2 s,
    the 32×32 map and the two rpm walks 54 s, the local Dask cluster 12 s, basin stability
    and whirl thresholds 74 s); 349 s the first time, with two other test runs on the
    machine."""
    blocks = python_blocks(README.read_text())
    skipped = [b for b in blocks if b.startswith(NOT_RUN)]
    assert len(skipped) == 1 and "jax.distributed.initialize()" in skipped[0], skipped
    assert all(b.splitlines()[0].removeprefix(NOT_RUN).strip() for b in skipped)  # each says why
    (tmp_path / "blocks.json").write_text(json.dumps(blocks))
    env = dict(os.environ, MPLBACKEND="Agg")
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", _SESSION, "blocks.json", NOT_RUN], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=1500)
    wall = time.perf_counter() - t0
    print(f"README python blocks: rc {run.returncode}, {wall:.0f} s")
    print("\n".join(line for line in run.stderr.splitlines() if line.startswith("README python block")))
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-5000:]
    assert len(json.loads((tmp_path / "timings.json").read_text())) == len(blocks)
    ran = "\n".join(b for b in blocks if not b.startswith(NOT_RUN))
    written = set(_WRITES.findall(ran)) | set(re.findall(r"""savefig\("([^"]+)"\)""", ran))
    assert {"map_steady.npz", "map_steady.png", "map_dask.npz", "basin.npz", "run.png"} <= written, written
    missing = sorted(n for n in written if not (tmp_path / n).is_file())
    assert not missing, missing


def test_notebook_command_is_in_dev_and_its_output_is_ignored():
    """The README's command that executes a notebook needs only `[dev]`, and what it writes
    lands where the README says, a folder git ignores."""
    import tomllib

    dev = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["dev"]
    assert any(re.match(r"nbconvert\b", d) for d in dev), dev
    command = ".venv/bin/jupyter nbconvert --to notebook --execute notebooks/"
    for doc in (README, ROOT / "notebooks" / "README.md"):
        text = doc.read_text()
        assert command in text and "--output-dir notebooks/notebook_out" in text, doc
        assert "`notebooks/notebook_out/`" in text and "git-ignored" in text, doc
    # The notebooks' default output folder, relative to the kernel's folder (notebooks/).
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        source = "".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
        assert 'os.environ.get("JAXDRILL_NB_OUT", "notebook_out")' in source, nb.name
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    for name in ("notebooks/notebook_out/04_regime_maps.ipynb", "notebooks/notebook_out/map.png"):
        proc = subprocess.run(["git", "check-ignore", "-q", name], cwd=ROOT, check=False)
        assert proc.returncode == 0, f"{name} is not ignored by .gitignore"
