"""File errors as one line naming the path and the cause: the command line (exit code 2,
`jaxdrill: error: ...`, before anything is computed) and Python (proper exceptions), and
the save-grid memory check."""

import json

import numpy as np
import pytest
from _cli_util import run_main

import jaxdrill as jd
from jaxdrill.cli import main
from jaxdrill.cli.common import CLIError, output_path
from jaxdrill.solve.results import Trajectory
from jaxdrill.files import atomic_savez

P = jd.presets["normal"]


def _trajectory(n=5):
    t = np.linspace(0.0, 1.0, n)
    ys = np.arange(n * 9, dtype=float).reshape(n, 9) / 7.0
    f = {k: np.sin(t + i) for i, k in enumerate(("F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop"))}
    return Trajectory(t=t, ys=ys, result=np.asarray(0), stats={"num_steps": np.asarray(42)}, contact="exact", **f)


def _one_error_line(capsys, *words):
    err = capsys.readouterr().err
    assert err.startswith("jaxdrill: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
    return err


# -------------------------------------------------------------------------- Python


def test_load_missing_file(tmp_path):
    path = tmp_path / "nothing.npz"
    with pytest.raises(FileNotFoundError, match="nothing.npz"):
        jd.SweepResult.load(path)
    with pytest.raises(FileNotFoundError, match="nothing.npz"):
        Trajectory.load(path)


def test_load_garbage_file(tmp_path):
    path = tmp_path / "garbage.npz"
    path.write_bytes(b"this is not an npz file at all")
    with pytest.raises(ValueError) as e:
        jd.SweepResult.load(path)
    msg = str(e.value)
    assert str(path) in msg and "not an .npz archive" in msg and "allow_pickle" not in msg
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty file"):
        jd.SweepResult.load(empty)


def test_trajectory_file_loaded_as_sweep_says_what_it_is(tmp_path):
    path = _trajectory().save(tmp_path / "run.npz", meta={"preset": "normal"})
    with pytest.raises(ValueError) as e:
        jd.SweepResult.load(path)
    assert "is a trajectory file" in str(e.value) and "Trajectory.load" in str(e.value)
    assert "__meta__" not in str(e.value) and str(path) in str(e.value)


def test_sweep_file_loaded_as_trajectory_says_what_it_is(tmp_path):
    path = tmp_path / "map.npz"
    atomic_savez(path, {"result": np.zeros(2, int)}, {"dims": ["rpm"]})
    with pytest.raises(ValueError, match="is a sweep file .*SweepResult.load"):
        Trajectory.load(path)


def _truncated(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # a torn copy or an interrupted download
    return path


def test_truncated_files_are_one_line_errors(tmp_path):
    """A truncated file of either kind is a one-line `ValueError` naming the path (not
    zipfile's `BadZipFile`), whichever reader opens it."""
    run = _truncated(_trajectory().save(tmp_path / "run.npz", meta={"preset": "normal"}))
    sweep = tmp_path / "map.npz"
    atomic_savez(sweep, {"result": np.zeros(2, int)}, {"dims": ["rpm"]})
    _truncated(sweep)
    for load, path, what in ((Trajectory.load, run, "jaxdrill trajectory file"),
                             (Trajectory.load, sweep, "jaxdrill trajectory file"),
                             (jd.SweepResult.load, run, "jaxdrill sweep file"),
                             (jd.SweepResult.load, sweep, "jaxdrill sweep file")):
        with pytest.raises(ValueError) as e:
            load(path)
        msg = str(e.value)
        assert msg == f"{path} is not a readable {what}: not a complete .npz archive " \
                      "(truncated or corrupt: File is not a zip file).", msg


def test_cli_reads_a_truncated_sweep_file_as_one_line(tmp_path, capsys):
    sweep = tmp_path / "map.npz"
    atomic_savez(sweep, {"result": np.zeros(2, int)}, {"dims": ["rpm"]})
    _truncated(sweep)
    assert main(["plot-sweep", str(sweep), "--plot", str(tmp_path / "x.png")]) == 2
    _one_error_line(capsys, "map.npz", "truncated or corrupt")
    assert main(["merge", str(sweep), str(sweep), "--out", str(tmp_path / "m.npz")]) == 2
    _one_error_line(capsys, "map.npz", "truncated or corrupt")


def test_trajectory_save_load_round_trip(tmp_path):
    tr = _trajectory()
    path = tr.save(tmp_path / "run.npz", meta={"preset": "normal", "t1": 1.0})
    back = Trajectory.load(path)
    for k in ("t", "ys", "F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop"):
        np.testing.assert_array_equal(np.asarray(getattr(back, k)), np.asarray(getattr(tr, k)), err_msg=k)
    assert int(back.result) == 0 and int(back.stats["num_steps"]) == 42 and back.contact == "exact"
    with np.load(path) as z:  # the metadata entry of `jaxdrill simulate --save`
        meta = json.loads(str(z["metadata"]))
    assert meta["preset"] == "normal" and meta["kind"] == "jaxdrill.Trajectory"


def test_sweep_out_is_a_directory(tmp_path):
    with pytest.raises(IsADirectoryError) as e:
        jd.sweep(P, {"rpm": [30.0]}, t1=2.0, out=tmp_path, progress=False)
    assert str(tmp_path) in str(e.value)


def test_sweep_out_unwritable_before_computing(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(OSError) as e:
        jd.sweep(P, {"rpm": [30.0]}, t1=2.0, out=blocker / "map.npz", progress=False)
    assert "cannot write" in str(e.value) and str(blocker / "map.npz") in str(e.value)


def test_python_writers_never_create_a_missing_folder(tmp_path, monkeypatch):
    # A typo in a folder name must not silently create a tree (the CLI has --mkdir).
    missing = tmp_path / "no_such_dir" / "deeper"
    calls = []
    monkeypatch.setattr(jd.sweeps.chunk, "run_chunk", lambda *a, **k: calls.append(1))
    with pytest.raises(FileNotFoundError) as e:
        jd.sweep(P, {"rpm": [30.0]}, t1=2.0, out=missing / "map.npz", progress=False)
    assert str(missing) in str(e.value) and "does not exist" in str(e.value)
    assert calls == []  # refused before any point is computed
    arrays = {"x": np.zeros(3)}
    with pytest.raises(FileNotFoundError, match="no_such_dir"):
        atomic_savez(missing / "f.npz", arrays, {})
    with pytest.raises(FileNotFoundError):
        _trajectory().save(missing / "traj.npz")
    assert not (tmp_path / "no_such_dir").exists()
    atomic_savez(tmp_path / "f.npz", arrays, {"a": 1})  # an existing folder works
    assert (tmp_path / "f.npz").exists()


def test_simulate_huge_save_grid_is_refused():
    with pytest.raises(ValueError) as e:
        jd.simulate(P, t1=1e9)
    msg = str(e.value)
    assert "GiB" in msg and "`t1`" in msg and "`ts`" in msg
    # 1e11 save times x 144 B = 1.3e13 B = 13411 GiB, written as such
    assert "13,411" in msg


def test_sweep_huge_save_grid_is_refused():
    with pytest.raises(ValueError) as e:
        jd.sweep(P, {"rpm": [30.0, 40.0]}, t1=1e9, progress=False)
    msg = str(e.value)
    for w in ("GiB", "t_transient", "save_dt", "t1"):
        assert w in msg, (w, msg)


# ----------------------------------------------------------------------- command line


def test_cli_out_is_a_directory(tmp_path, capsys):
    assert main(["sweep", "--grid", "rpm=20,30", "--t1", "4", "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, f"--out {tmp_path}", "is a directory")
    assert not (tmp_path.parent / (tmp_path.name + ".npz")).exists()


@pytest.mark.parametrize("cmd, option, name", [
    (["sweep", "--grid", "rpm=20,30", "--t1", "4"], "--out", "map.npz"),
    (["sweep", "--grid", "rpm=20,30", "--t1", "4"], "--plot", "map.png"),
    (["simulate", "--t1", "4"], "--save", "run.npz"),
    (["simulate", "--t1", "4"], "--plot", "run.png"),
])
def test_cli_missing_folder_needs_mkdir(tmp_path, capsys, cmd, option, name):
    target = tmp_path / "missing" / name
    assert main([*cmd, option, str(target)]) == 2
    _one_error_line(capsys, option, str(target), "does not exist", "--mkdir")
    assert not (tmp_path / "missing").exists()


def test_output_path_with_mkdir_creates_the_folder(tmp_path):
    path = output_path(str(tmp_path / "new" / "deeper" / "map"), "--out", True, suffix=".npz")
    assert path == tmp_path / "new" / "deeper" / "map.npz" and path.parent.is_dir()
    with pytest.raises(CLIError, match="not a folder"):
        (tmp_path / "f").write_text("x")
        output_path(str(tmp_path / "f" / "map.npz"), "--out")


def test_cli_huge_t1_names_the_estimate(capsys):
    assert main(["simulate", "--t1", "1e9"]) == 2
    assert "`ts`" not in _one_error_line(capsys, "GiB", "shorten --t1")  # no such option on the command line
    assert main(["sweep", "--grid", "rpm=20,30", "--t1", "1e9"]) == 2
    _one_error_line(capsys, "GiB", "--save-dt", "t_transient")


def test_plot_sweep_of_missing_and_of_trajectory_files(tmp_path, capsys):
    out = str(tmp_path / "x.png")
    assert main(["plot-sweep", str(tmp_path / "none.npz"), "--plot", out]) == 2
    _one_error_line(capsys, "none.npz", "No such file")
    run = _trajectory().save(tmp_path / "run.npz")
    assert main(["plot-sweep", str(run), "--plot", out]) == 2
    _one_error_line(capsys, "run.npz", "is a trajectory file")


def test_cli_unwritable_out_is_one_line():
    # A path nobody (root included) can create: one line, no traceback, nothing computed.
    proc = run_main("sweep", "--grid", "rpm=20,30", "--t1", "4", "--quiet", "--out", "/proc/jaxdrill_test/map.npz")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("jaxdrill: error: --out /proc/jaxdrill_test/map.npz") and \
        proc.stderr.count("\n") == 1, proc.stderr
    proc = run_main("sweep", "--grid", "rpm=20,30", "--t1", "4", "--quiet", "--out", "/proc/map.npz")
    assert proc.returncode == 2 and "cannot write in /proc" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
