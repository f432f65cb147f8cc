"""Sweep progress through tqdm (header, points counts, plain lines off a terminal, silence
with progress=False) and the one default rule of `t_transient`: min(100 s, t1/2)."""

import io
import sys

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.analysis import default_t_transient
from jaxdrill.cli.common import CLIError, transient
from jaxdrill.plots.trajectory import _default_transient
from jaxdrill.sweeps import progress as progress_mod
from jaxdrill.sweeps.progress import Progress

P = jd.presets["bounce_whirl"]


class FakeStream(io.StringIO):
    """A stream that is not a terminal (like a log file or CI's stderr)."""

    def isatty(self):
        return False


def test_plain_lines_on_a_non_terminal_stream():
    buf = FakeStream()
    with Progress(50, "sweep", stream=buf, header="jaxdrill sweep: rpm[50] = 50 points") as bar:
        for _ in range(50):
            bar.update(1)
    lines = buf.getvalue().splitlines()
    assert lines[0] == "jaxdrill sweep: rpm[50] = 50 points"  # the header comes first
    assert "0/50" in lines[1] and "50/50" in lines[-1] and "points/s" in lines[-1]
    # A line per 10 % of the points (the run is far shorter than the 10 s interval), no redraws.
    counts = [int(line.split("|")[2].split("/")[0]) for line in lines[1:]]
    assert counts == [0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]
    assert "\r" not in buf.getvalue()


def test_a_line_every_interval_when_points_come_slowly(monkeypatch):
    clock = iter(np.arange(0.0, 1000.0, 11.0))  # 11 s between updates
    monkeypatch.setattr(progress_mod, "_now", lambda: float(next(clock)))
    buf = FakeStream()
    with Progress(1000, "sweep", stream=buf) as bar:
        for _ in range(3):
            bar.update(1)
    counts = [int(line.split("|")[2].split("/")[0]) for line in buf.getvalue().splitlines()]
    assert counts == [0, 1, 2, 3]  # 3 points are 0.3 %: only the 10 s rule draws them


def test_progress_false_writes_nothing():
    buf = FakeStream()
    with Progress(10, "sweep", stream=buf, enabled=False, header="header") as bar:
        bar.update(10)
    assert buf.getvalue() == ""


def test_default_t_transient_rule():
    assert default_t_transient(20.0) == 10.0
    assert default_t_transient(200.0) == 100.0
    assert default_t_transient(1000.0) == 100.0
    assert default_t_transient(20.0, 3.0) == 3.0
    assert transient(20.0, None) == 10.0  # the CLI's
    assert _default_transient(np.linspace(0.0, 20.0, 2001)) == 10.0  # the figures'
    with pytest.raises(CLIError, match="--t-transient"):
        transient(20.0, 20.0)


def test_sweep_defaults_t_transient_and_shows_progress(monkeypatch):
    # The case: `jd.sweep(p, grid, t1=20.0)` raised (t_transient was 100 s).
    grid = {"rpm": [30.0, 40.0]}
    err = FakeStream()
    monkeypatch.setattr(sys, "stderr", err)
    res = jd.sweep(P, grid, t1=4.0, chunk_size=1)
    assert res.meta["config"]["t_transient"] == 2.0
    lines = err.getvalue().splitlines()
    assert lines[0].startswith("jaxdrill sweep: rpm[2] = 2 points, reset mode"), lines
    assert "t1 = 4 s, window t >= 2 s, 2 chunks" in lines[0]
    assert "0/2" in lines[1] and "2/2" in lines[-1]  # over points, not chunks
    quiet = FakeStream()
    monkeypatch.setattr(sys, "stderr", quiet)
    res2 = jd.sweep(P, grid, t1=4.0, t_transient=2.0, chunk_size=1, progress=False)
    assert quiet.getvalue() == ""
    np.testing.assert_array_equal(res.metrics["max_r"], res2.metrics["max_r"])


def test_classify_defaults_to_the_same_rule():
    tr = jd.simulate(P, t1=4.0)
    a, b = jd.classify(tr, P), jd.classify(tr, P, 2.0)
    for k in a.metrics:
        np.testing.assert_array_equal(np.asarray(a.metrics[k]), np.asarray(b.metrics[k]), err_msg=k)
    c = jd.classify(tr, P, 1.0)
    assert float(c.metrics["mean_phi_dot"]) != float(a.metrics["mean_phi_dot"])  # the window matters
