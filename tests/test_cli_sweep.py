"""`jaxdrill sweep` and `jaxdrill plot-sweep`: one sweep with every output option as
`python -m jaxdrill` in a subprocess (the real entry point), and a bad grid once that way;
everything else through `jaxdrill.cli.main` in this process (argument errors, a continue
sweep, `--engine` (its help, native without a compiler, the fallback's warning and reason)
and `jaxdrill info`).

Grids are 2×2 (and 2 points) with t1 = 6 s.
"""

import json

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.analysis import REGIME_NAMES
from jaxdrill.cli import main

from _cli_util import is_png, run_cli, run_main

GRID = ["--grid", "rpm=20,60", "--grid", "wob=20e3:80e3:2"]


def _run(*args, cwd=None, timeout=180):
    return run_cli(*args, cwd=cwd, timeout=timeout)


_is_png = is_png


@pytest.fixture(scope="module")
def map_run(tmp_path_factory):
    """A 2×2 rpm × wob sweep with every output option."""
    d = tmp_path_factory.mktemp("sweep")
    proc = _run("sweep", "--preset", "bounce_whirl", *GRID, "--t1", "6", "--out", str(d / "map.npz"),
                "--plot", str(d / "map.png"), "--json", "--quiet")
    return proc, d


def test_sweep_json(map_run):
    proc, d = map_run
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # stdout is exactly one JSON object
    for key in ("command", "jaxdrill_version", "preset", "changed", "parameters", "dims", "shape", "coords",
                "mode", "axis", "reverse", "order", "chunk_size", "t1", "t_transient", "solver",
                "regime_counts", "failed_points", "result_codes", "timing", "lane_efficiency", "files"):
        assert key in out, key
    assert out["dims"] == ["rpm", "wob"] and out["shape"] == [2, 2]
    assert out["coords"] == {"rpm": [20.0, 60.0], "wob": [20e3, 80e3]}
    assert out["mode"] == "reset" and out["t1"] == 6.0 and out["t_transient"] == 3.0
    assert out["start"] == "wall"  # bounce_whirl's own start
    assert set(out["regime_counts"]) == set(REGIME_NAMES.values())
    assert sum(out["regime_counts"].values()) == 4
    assert out["failed_points"] == 0 and out["result_codes"] == {"0": 4}
    assert out["timing"]["computed_points"] == 4 and out["timing"]["wall_s"] > 0
    assert 0 < out["lane_efficiency"] <= 1
    assert out["parameters"]["l_dp"] == 5000.0
    assert out["files"] == [str(d / n) for n in ("map.npz", "map.png", "map_severity.png")]
    # --quiet: no progress bar (the warnings, here of the penalty wall, still come)
    assert "sweep" not in "".join(x for x in proc.stderr.splitlines(True) if not x.startswith("jaxdrill: warning:"))


def test_sweep_out_loads(map_run):
    proc, d = map_run
    assert proc.returncode == 0, proc.stderr
    res = jd.SweepResult.load(d / "map.npz")
    assert res.dims == ("rpm", "wob") and res.shape == (2, 2)
    np.testing.assert_array_equal(res.coords["wob"], [20e3, 80e3])
    assert res.metrics["off_rock_fraction"].shape == (2, 2)
    assert res.peaks["z"].shape[:2] == (2, 2)
    counts = json.loads(proc.stdout)["regime_counts"]
    codes = res.regime_code
    assert all(counts[REGIME_NAMES[c]] == int(np.sum(codes == c)) for c in REGIME_NAMES)
    assert not (d / "map.npz.parts").exists()  # the chunk store is cleaned up when finished


def test_sweep_plots_written(map_run):
    proc, d = map_run
    assert proc.returncode == 0, proc.stderr
    assert _is_png(d / "map.png")
    assert _is_png(d / "map_severity.png")


def test_sweep_rerun_reuses_result_and_replots(map_run, capsys):
    # In-process: reading a finished result and drawing it compiles nothing.
    proc, d = map_run
    assert proc.returncode == 0, proc.stderr
    before = (d / "map.npz").stat().st_mtime_ns
    assert main(["sweep", "--preset", "bounce_whirl", *GRID, "--t1", "6", "--out", str(d / "map.npz"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "nothing computed" in out
    assert "sweep of preset bounce_whirl, every point from the wall start" in out and out.count("wall start") == 1
    assert "sweep over rpm[2] x wob[2] = 4 points (reset mode, t1=6.0 s, window t >= 3.0 s)" in out
    assert (d / "map.npz").stat().st_mtime_ns == before

    assert main(["plot-sweep", str(d / "map.npz"), "--plot", str(d / "again.png")]) == 0
    assert _is_png(d / "again.png") and _is_png(d / "again_severity.png")
    assert f"wrote {d / 'again.png'}" in capsys.readouterr().out

    assert main(["plot-sweep", str(d / "map.npz"), "--select", "wob=20e3", "--plot", str(d / "row.png"),
                 "--variables", "z,phi_dot"]) == 0
    assert _is_png(d / "row.png") and not (d / "row_severity.png").exists()
    # The paper's maxima-only diagrams, with the stick-slip severity drawn under them.
    capsys.readouterr()
    assert main(["plot-sweep", str(d / "map.npz"), "--select", "wob=20e3", "--plot", str(d / "row_max.png"),
                 "--extrema", "max", "--metrics", "stick_slip_severity"]) == 0
    assert _is_png(d / "row_max.png")
    assert main(["plot-sweep", str(d / "map.npz"), "--select", "wob=20e3", "--plot", str(d / "bad.png"),
                 "--metrics", "nosuch"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown metric 'nosuch'" in err[0], err


def test_sweep_start_option(capsys):
    """`--start` as in `simulate`: every point from that start, named once in the header."""
    assert main(["sweep", "--preset", "bounce_whirl", *GRID, "--t1", "6", "--start", "steady", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].endswith("sweep of preset bounce_whirl, every point from the steady start"), out
    assert out.count(" start") == 1, out


def test_sweep_continue_text_summary(tmp_path):
    proc = run_main("sweep", "--preset", "bounce_whirl", "--grid", "rpm=20,40", "--mode", "continue",
                "--t1", "6", "--plot", str(tmp_path / "bif.png"))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.startswith("jaxdrill ") and "sweep of preset bounce_whirl" in out
    # The start is named once: the first point's, then each from the previous final state.
    assert "first point from the wall start, each next from the previous point's final state" in out
    assert out.count("wall start") == 1, out
    assert "walking rpm" in out
    assert "sweep over rpm[2] = 2 points (continue mode, t1=6.0 s, window t >= 3.0 s)" in out
    assert "points computed in" in out and "lane efficiency" in out
    assert f"wrote {tmp_path / 'bif.png'}" in out
    assert _is_png(tmp_path / "bif.png")
    # Not a terminal: the header, then plain progress lines over points (no bar redraws).
    lines = [x for x in proc.stderr.splitlines() if not x.startswith("jaxdrill: warning:")]
    assert lines[0].startswith("jaxdrill sweep: rpm[2] = 2 points, continue mode"), proc.stderr
    assert "0/2" in lines[1] and "2/2" in lines[-1] and "\r" not in proc.stderr


BAD_SWEEP = [
    (["--grid", "rpm=10:80"], "START:STOP:N"),
    (["--grid", "rpm=10:80:x"], "integer"),
    (["--grid", "rpm=10:80:0"], ">= 1"),
    (["--grid", "rpm=fast:80:3"], "rpm='fast': needs a finite number"),
    (["--grid", "rpm=10,x"], "rpm='x': needs a finite number"),
    (["--grid", "rpm=10kN,20"], "'kN' is a unit of force"),
    (["--grid", "wob=10kN:100ft:3"], "wob='100ft'"),
    (["--grid", "rpm"], "FIELD=START:STOP:N"),
    (["--grid", "rpmm=1,2"], "did you mean 'rpm'"),
    (["--grid", "lateral_stiffness=1,2"], "numeric"),
    (["--grid", "rpm=1,2", "--grid", "rpm=3,4"], "already swept"),
    (["--grid", "rpm=-10:80:3"], "rpm"),  # the package's value check
    ([], "--grid is required"),
    (["--grid", "rpm=10,20", "--set", "rpm=30"], "both"),
    (["--grid", "rpm=10,20", "--grid", "wob=1e4,2e4", "--mode", "continue"], "--axis"),
    (["--grid", "rpm=10,20", "--mode", "continue", "--axis", "wob"], "--axis wob"),
    (["--grid", "rpm=10,20", "--axis", "rpm"], "--mode continue"),
    (["--grid", "rpm=10,20", "--chunk-size", "0"], "--chunk-size"),
    (["--grid", "rpm=10,20", "--plot", "map.nosuchformat"], "format"),
    (["--grid", "rpm=10,20", "--t1", "6", "--t-transient", "6"], "--t-transient"),
]


def test_bad_grid_subprocess():
    proc = _run("sweep", "--grid", "rpm=10:80")
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("jaxdrill: error: --grid rpm=10:80:")
    assert proc.stdout == ""


@pytest.mark.parametrize("args, word", BAD_SWEEP)
def test_bad_sweep_arguments(args, word, capsys):
    assert main(["sweep", *args]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("jaxdrill: error: ") and word in lines[0], lines[0]
    assert cap.out == ""


def test_bad_plot_sweep_arguments(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz")
    for args, word in [
        ([str(bad), "--plot", str(tmp_path / "x.png")], "bad.npz is not a jaxdrill sweep file: not an .npz archive"),
        ([str(tmp_path / "missing.npz"), "--plot", str(tmp_path / "x.png")], "missing.npz"),
        ([str(bad)], "--plot"),
        ([str(bad), "--plot", str(tmp_path / "x.nosuchformat")], "format"),
    ]:
        assert main(["plot-sweep", *args]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("jaxdrill: error: ") and word in lines[0], lines


def test_out_mismatch_refused(tmp_path, capsys):
    # A file that is not a sweep result is never overwritten silently.
    out = tmp_path / "map.npz"
    out.write_bytes(b"precious")
    assert main(["sweep", "--grid", "rpm=10,20", "--t1", "6", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0], err
    assert out.read_bytes() == b"precious"


# --------------------------------------------------------------------------------------
# The engine on the command line, and `jaxdrill info` (in-process)
# --------------------------------------------------------------------------------------


@pytest.fixture
def no_compiler(monkeypatch, tmp_path):
    """Empty per-process build state, no C++ compiler, a temporary kernel cache (the real
    state comes back afterwards)."""
    from jaxdrill.sweeps import engines
    from jaxdrill.sweeps.native import build

    monkeypatch.setattr(build, "_STATE", {})
    monkeypatch.setattr(engines, "_WARNED", set())
    monkeypatch.setenv("JAXDRILL_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    return f"no C++ compiler ($CXX='{tmp_path / 'no-such-compiler'}' is not an executable file)"


def test_sweep_help_names_every_engine_and_what_auto_does(capsys):
    assert main(["sweep", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--engine {auto,native,refill,vmap}" in text
    assert "auto (default): the native kernel where it can run the sweep" in text and ", else refill, else vmap" in text
    # No other option or the description calls another engine the default.
    assert "by default on the native kernel where it runs here, else on the pure-" in text
    assert "refill (default" not in text and "default refill" not in text and "vmapped" not in text


def test_sweep_engine_native_without_a_compiler_is_one_error_line(no_compiler, capsys):
    assert main(["sweep", "--grid", "rpm=10,20", "--t1", "1", "--engine", "native", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == f"jaxdrill: error: engine='native' is not available here: {no_compiler}", err
    assert main(["sweep", "--grid", "rpm=10,20", "--t1", "1", "--engine", "native", "--lanes", "12"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lanes of the native engine must be 4, 8, 16 or 32" in err[0], err


def test_sweep_auto_without_a_compiler_warns_and_says_why(no_compiler, capsys):
    args = ["sweep", "--grid", "rpm=60,80", "--t1", "1", "--quiet"]
    assert main(args) == 0
    cap = capsys.readouterr()
    warning = f"jaxdrill: warning: engine='native' is not available here: {no_compiler}. Sweeps run on the refill"
    assert [ln for ln in cap.err.splitlines() if ln.startswith("jaxdrill: warning:")] == [
        warning + " engine instead, slower on the CPU; `jaxdrill info` shows the native kernel's status, and "
        "engine='refill' chooses it without this warning."], cap.err
    assert "engine refill" in cap.out and f"engine chosen automatically: engine='native' is not available here: " \
        f"{no_compiler}" in cap.out
    assert main([*args, "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["engine"] == "refill" and no_compiler in out["engine_reason"] and out["lanes"] >= 1
    assert "warning" not in cap.err  # once per process


def test_info_without_a_compiler(no_compiler, capsys):
    import jax

    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"jaxdrill {jd.__version__}: jax {jax.__version__}, jaxlib ")
    assert "JAX devices (" in out and "$XLA_FLAGS: " in out
    assert f"native kernel: not available: {no_compiler}" in out
    assert "sweeps with engine=None run on the refill engine" in out and "kernel cache: " in out
    assert main(["info", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert set(rec["versions"]) == {"jaxdrill", "jax", "jaxlib", "diffrax", "equinox", "optax", "numpy", "python"}
    assert rec["versions"]["jax"] == jax.__version__ and rec["devices"][0]["platform"] == "cpu"
    assert rec["native"]["available"] is False and rec["native"]["reason"] == no_compiler
    assert rec["native"]["cache"].endswith("cache") and rec["native"]["compiler"] == no_compiler


def test_info_with_the_kernel(capsys, monkeypatch):
    from jaxdrill.sweeps.native import build

    ok, why = build.available()
    if not ok:
        pytest.skip(f"native kernel not available: {why}")
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")  # printed as it is
    assert main(["info", "--json"]) == 0
    nat = json.loads(capsys.readouterr().out)
    assert nat["xla_flags"] == "--xla_force_host_platform_device_count=2"
    nat = nat["native"]
    assert nat["available"] and nat["reason"] is None and nat["lanes"] == build.kernel_lanes()
    assert f"lanes={nat['lanes']}" in nat["kernel"] and nat["library"].endswith(".so")
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert f"native kernel: available, {nat['lanes']} lanes ({nat['kernel']})" in out and nat["library"] in out
