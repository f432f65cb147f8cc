"""The `jaxdrill` command line: `simulate` with every output option once as `python -m
jaxdrill` in a subprocess (the real entry point), bad arguments once that way; everything
else through `jaxdrill.cli.main` in this process (no interpreter start or JAX import per
run, and the compiled solves are shared with the other tests).

Runs are short (t1 = 10-20 s).
"""

import json

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.cli import main

from _cli_util import is_png, run_cli, run_main



def _run(*args, cwd=None, timeout=120):
    return run_cli(*args, cwd=cwd, timeout=timeout)


_is_png = is_png


@pytest.fixture(scope="module")
def simulate_run(tmp_path_factory):
    """One `simulate` run with every output option, shared by the checks below."""
    d = tmp_path_factory.mktemp("simulate")
    proc = _run(
        "simulate", "--preset", "bounce_whirl", "--set", "wob=50kN", "--t1", "10",
        "--plot", str(d / "fig.png"), "--spectra", "--save", str(d / "run.npz"), "--json",
    )
    return proc, d


def test_simulate_json(simulate_run):
    proc, _ = simulate_run
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # stdout is exactly one JSON object
    for key in ("command", "jaxdrill_version", "preset", "changed", "parameters", "t1", "t_transient",
                "solver", "flags", "metrics", "result", "success", "message", "wall_time_s", "files"):
        assert key in out, key
    assert out["preset"] == "bounce_whirl"
    assert out["changed"] == {"wob": 50e3}
    assert out["parameters"]["wob"] == 50e3 and out["parameters"]["l_dp"] == 5000.0
    assert out["t_transient"] == 5.0  # min(100, t1/2)
    assert out["result"] == 0 and out["success"] is True and out["message"] == "success"
    assert set(out["flags"]) == {"bit_bounce", "stick_slip", "whirl", "backward_whirl"}
    assert {"off_rock_fraction", "stuck_fraction", "max_r", "mean_rop", "mse"} <= set(out["metrics"])

    # The flag agrees with the same run done directly.
    p = jd.presets["bounce_whirl"].replace(wob=50e3)
    reg = jd.classify(jd.simulate(p, t1=10.0), p, t_transient=5.0)
    assert out["flags"]["bit_bounce"] == bool(reg.bit_bounce)
    np.testing.assert_allclose(out["metrics"]["off_rock_fraction"], float(reg.metrics["off_rock_fraction"]),
                               rtol=1e-6, atol=1e-9)


def test_simulate_save(simulate_run):
    proc, d = simulate_run
    assert proc.returncode == 0, proc.stderr
    with np.load(d / "run.npz") as f:
        names = set(f.files)
        assert {"t", "x", "y", "z", "z_dot", "phi_dot", "r", "theta_dot", "F_ob", "T_ob", "p_b", "result",
                "metadata"} <= names
        assert f["t"].shape == f["z"].shape == (1001,)
        assert f["t"][-1] == pytest.approx(10.0)
        meta = json.loads(str(f["metadata"]))  # a plain string: no pickle needed
    assert meta["preset"] == "bounce_whirl"
    assert meta["parameters"]["wob"] == 50e3
    assert meta["jaxdrill_version"] == jd.__version__
    assert meta["command"][:2] == ["jaxdrill", "simulate"]
    tr = jd.Trajectory.load(d / "run.npz")  # the Python reader of the same file
    with np.load(d / "run.npz") as f:
        np.testing.assert_array_equal(np.asarray(tr.z), f["z"])
        np.testing.assert_array_equal(np.asarray(tr.T_ob), f["T_ob"])
    assert int(tr.result) == 0 and tr.contact == "exact"


def test_simulate_plot(simulate_run):
    proc, d = simulate_run
    assert proc.returncode == 0, proc.stderr
    assert _is_png(d / "fig.png")
    assert _is_png(d / "fig_time.png")
    assert _is_png(d / "fig_spectra.png")
    assert json.loads(proc.stdout)["files"][-1].endswith("fig_spectra.png")


def test_simulate_text_summary(capsys):
    # In-process (same static configuration as the direct run above: no new compilation).
    assert main(["simulate", "--preset", "bounce_whirl", "--set", "wob=50e3", "--t1", "10",
                 "--t-transient", "2"]) == 0
    out = capsys.readouterr().out
    assert "preset bounce_whirl, changed wob=50000" in out
    assert out.count("wall start") == 1, out  # the header names the start once
    assert "wall time" in out
    assert "critical vibrations:" in out
    assert "bit-bounce" in out and "stick-slip" in out and "whirl" in out


def test_demo_quick(tmp_path):
    out = tmp_path / "demo"
    proc = run_main("demo", "--quick", "--out", out)
    assert proc.returncode == 0, proc.stderr
    for name in ("normal", "bounce_stickslip", "bounce_whirl"):
        assert _is_png(out / f"{name}_phase.png")
        assert _is_png(out / f"{name}_time.png")
        assert name in proc.stdout
    md = (out / "summary.md").read_text()
    assert "| preset" in md and "MSE" in md and "bounce_whirl" in md
    # bounce_stickslip has not settled at the demo's horizon: its caption says so
    assert "Note: bounce_stickslip: from rest this is a transient, not a settled regime" in md
    assert "note: bounce_stickslip: from rest this is a transient" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["t1"] == 20.0
    assert [r["preset"] for r in summary["presets"]] == ["normal", "bounce_stickslip", "bounce_whirl"]
    for r in summary["presets"]:
        assert r["result"] == 0
        assert set(r["flags"]) == {"bit_bounce", "stick_slip", "whirl", "backward_whirl"}


BAD_ARGS = [
    (["simulate", "--preset", "nosuch"], "nosuch"),
    (["simulate", "--set", "nosuch=1"], "nosuch"),
    (["simulate", "--set", "rpm=-5"], "rpm"),
    (["simulate", "--set", "rpm"], "FIELD=VALUE"),
    (["simulate", "--set", "rpm=fast"], "rpm"),
    (["simulate", "--set", "d_co_out=0.5"], "d_well"),
    (["simulate", "--t1", "-1"], "--t1"),
    (["simulate", "--t1", "10", "--t-transient", "20"], "--t-transient"),
    (["simulate", "--plot", "out.nosuchformat"], "format"),
    (["simulate", "--spectra"], "--spectra needs --plot"),
    (["nosuchcommand"], "nosuchcommand"),
    ([], "COMMAND"),
]


@pytest.mark.parametrize("args, word", BAD_ARGS[:1])
def test_bad_arguments_subprocess(args, word):
    proc = _run(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("jaxdrill: error: ") and word in lines[0]
    assert proc.stdout == ""


@pytest.mark.parametrize("args, word", BAD_ARGS)
def test_bad_arguments_in_process(args, word, capsys):
    # The same checks through `main` directly (fast: no new interpreter per case).
    assert main(args) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("jaxdrill: error: ") and word in lines[0]
    assert cap.out == ""


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert "simulate" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert jd.__version__ in capsys.readouterr().out


def test_stage_table_precision():
    import types

    from jaxdrill.cli.common import number_list, stage_table
    from jaxdrill.optimise import Stage

    metrics = {"off_rock_fraction": 0.25, "wall_contact_fraction": 0.0, "whirl_ratio": -1.23456,
               "stuck_fraction": 0.0, "stick_slip_severity": 0.5, "mean_rop": 1e-3}
    st = Stage(index=0, t_start=0.0, t_end=40.93741234, window=(20.46870617, 40.93741234), rpm=35.359571449231126,
               wob=66720.0, max_wob=66720.0, regime=types.SimpleNamespace(metrics=metrics))
    row = stage_table([st]).splitlines()[2]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["0", "0.0-40.9", "20.5-40.9", "35.36", "66.72", "25.0", "0.0", "-1.235", "0.0", "0.500", "3.60"]
    assert "40.9374" not in row and "35.3595" not in row
    assert number_list([35.359571449231126, 20.0, 40.5], 2) == "[35.36, 20, 40.5]"
    assert number_list(np.array([66720.0, 88960.0]) / 1e3, 2) == "[66.72, 88.96]"


def test_gitignore_covers_the_demo_output():
    import shutil
    import subprocess
    from pathlib import Path

    from jaxdrill.cli import _build_parser

    root = Path(__file__).resolve().parents[1]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    default = _build_parser().parse_args(["demo"]).out
    assert default == "jaxdrill_demo"
    for name in (f"{default}/summary.md", f"{default}/normal_phase.png"):
        proc = subprocess.run(["git", "check-ignore", "-q", name], cwd=root, check=False)
        assert proc.returncode == 0, f"{name} is not ignored by .gitignore"
