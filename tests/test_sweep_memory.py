"""Sweeps of any size (issue 20, item 3): the records' memory is estimated from the record's
structure before anything is computed; without `out` a sweep whose records would not fit
the allowed memory is refused (an artificially small `JAXDRILL_MEMORY_LIMIT` here), with
`out` the same sweep streams its records to disk and its result opens memory-mapped; the
time comes from a pilot or from the sweep's own chunks after the first. And `schedule=`
is refused saying where schedules go.

One static configuration (t1 = 2 s, chunks of 2 points, the default engine), compiled once.
"""

import mmap
import warnings

import numpy as np
import pytest

import jaxdrill as jd
import jaxdrill.sweeps.chunk as chunk_mod
from jaxdrill.cli import main
from jaxdrill.analysis import FLAG_NAMES
from jaxdrill.analysis.regime import PEAK_VARIABLES
from jaxdrill.solve.memory import MEMORY_FRACTION, MEMORY_LIMIT_ENV, memory_limit, parse_bytes, size_text
from jaxdrill.sweeps.estimate import RateClock, SweepEstimate

P = jd.presets["bounce_whirl"].replace(start="steady")
KW = dict(t1=2.0, progress=False, chunk_size=2)
GRID = {"rpm": np.array([60.0, 70.0]), "wob": np.array([50e3, 60e3])}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """GRID swept with `out=` (no limit): (its file, the result returned)."""
    out = tmp_path_factory.mktemp("memory") / "map.npz"
    return out, jd.sweep(P, GRID, out=out, **KW)


@pytest.fixture()
def no_compute(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the sweep computed a chunk")

    monkeypatch.setattr(chunk_mod, "run_chunk", boom)


def _mapped(a) -> bool:
    """Whether the array `a` is a view of a memory-mapped file (its data not in memory)."""
    while a is not None and not isinstance(a, mmap.mmap):
        a = getattr(a, "base", None)
    return a is not None


def _same_records(a, b):
    fa, fb = a.record.to_flat(), b.record.to_flat()
    assert sorted(fa) == sorted(fb)
    for k in fa:
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)


def test_estimated_bytes_are_the_records_bytes(saved):
    out, res = saved
    est = res.meta["estimate"]
    arrays = jd.SweepResult.load(out, mmap=False).record.to_flat()
    counted = sum(a.nbytes for a in arrays.values())  # what the file's record arrays hold
    assert est["record_bytes"] == counted and est["bytes_per_point"] * 4 == counted
    assert est["n_points"] == 4 and est["out"] == str(out)
    # Fewer peaks: the maxima and minima of each peak variable shrink by 8 B per peak.
    small = jd.sweep_estimate(P, GRID, n_peaks=4, pilot_points=0, **KW)
    assert est["bytes_per_point"] - small.bytes_per_point == 2 * len(PEAK_VARIABLES) * (32 - 4) * 8
    assert small.rate is None and small.seconds is None  # no pilot: nothing computed


def test_too_large_for_memory_is_refused_before_computing(monkeypatch, no_compute, saved):
    per_point = saved[1].meta["estimate"]["bytes_per_point"]
    grid = {"rpm": np.linspace(40.0, 80.0, 40), "wob": np.linspace(40e3, 60e3, 50)}
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "1MB")
    with pytest.raises(ValueError) as e:
        jd.sweep(P, grid, **KW)
    msg = str(e.value)
    assert "\n" not in msg
    for part in ("rpm[40] x wob[50] = 2,000 points", f"would take {size_text(2000 * per_point)} in memory",
                 f"({per_point:,} B per point with n_peaks=32)", "more than the 976.6 KiB allowed",
                 f"({MEMORY_LIMIT_ENV}=1MB)", "pass out='map.npz'", "fewer points", "`n_peaks`"):
        assert part in msg, (part, msg)


def test_command_line_refusal_names_its_options(monkeypatch, no_compute, capsys):
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "300kB")  # the records (570 kB) do not fit, one chunk does
    rpm = ",".join(f"{v:g}" for v in np.linspace(40.0, 80.0, 200))
    assert main(["sweep", "--grid", f"rpm={rpm}", "--t1", "2", "--chunk-size", "2"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxdrill: error: sweep: the records of rpm[200] = 200 points") and err.count("\n") == 1
    assert "pass --out MAP.npz" in err and "out=" not in err and "n_peaks" not in err.split("allowed")[1]


def test_with_out_the_same_limit_streams_to_disk(monkeypatch, tmp_path, saved):
    in_memory = jd.sweep_estimate(P, GRID, pilot_points=0, **KW)
    streamed = jd.sweep_estimate(P, GRID, pilot_points=0, out=tmp_path / "x.npz", **KW)
    assert streamed.memory_bytes == in_memory.memory_bytes - in_memory.record_bytes
    limit = (streamed.memory_bytes + in_memory.memory_bytes) // 2  # the records do not fit, one chunk does
    monkeypatch.setenv(MEMORY_LIMIT_ENV, str(limit))
    with pytest.raises(ValueError, match="out='map.npz'"):
        jd.sweep(P, GRID, **KW)
    res = jd.sweep(P, GRID, out=tmp_path / "small.npz", **KW)
    _same_records(res, saved[1])
    est = res.meta["estimate"]
    assert est["limit_bytes"] == limit and est["out"] == str(tmp_path / "small.npz")
    assert est["rate"] > 0 and "after the first" in est["rate_text"]  # 2 chunks: the second timed
    assert _mapped(res.metrics["mse"]) and not res.metrics["mse"].flags.writeable
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.npz"]  # no record files or chunks left


def test_results_open_memory_mapped(saved, tmp_path):
    out, res = saved
    lazy, eager = jd.SweepResult.load(out), jd.SweepResult.load(out, mmap=False)
    for k, a in lazy.record.to_flat().items():
        if k not in FLAG_NAMES:  # the flags are cast to bool on loading (1 B per point)
            assert _mapped(a), k
        assert not _mapped(eager.record.to_flat()[k]), k
    _same_records(lazy, eager)
    _same_records(lazy, res)
    # Files written by np.savez itself (as before the streaming writer) map the same way;
    # compressed members are read into memory.
    with np.load(out) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(tmp_path / "plain.npz", **arrays)
    np.savez_compressed(tmp_path / "packed.npz", **arrays)
    plain, packed = jd.SweepResult.load(tmp_path / "plain.npz"), jd.SweepResult.load(tmp_path / "packed.npz")
    assert _mapped(plain.peaks["z"]) and not _mapped(packed.peaks["z"])
    _same_records(plain, eager)
    _same_records(packed, eager)


def test_schedule_is_refused_saying_where_it_goes(no_compute):
    s = jd.Schedule(rpm=[60.0, 80.0], wob=[50e3, 50e3], t_switch=[1.0])
    with pytest.raises(ValueError) as e:
        jd.sweep(P, GRID, schedule=s, **KW)
    msg = str(e.value)
    assert "\n" not in msg and "Unknown" not in msg
    for part in ("`schedule`", "constant inputs", "jd.simulate(p, schedule=...)", "jd.optimise_schedule"):
        assert part in msg, (part, msg)


def test_memory_limit_comes_from_the_environment(monkeypatch, no_compute):
    assert parse_bytes("200MB") == 2e8 and parse_bytes("1.5GiB") == 1.5 * 2**30 and parse_bytes("4096") == 4096
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "200MB")
    assert memory_limit() == (2e8, f"{MEMORY_LIMIT_ENV}=200MB")
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(ValueError, match=f"`{MEMORY_LIMIT_ENV}` must be a size .*'lots'"):
        jd.sweep(P, GRID, **KW)
    monkeypatch.delenv(MEMORY_LIMIT_ENV)
    with open("/proc/meminfo") as fh:
        available = next(float(line.split()[1]) * 1024 for line in fh if line.startswith("MemAvailable:"))
    assert memory_limit()[0] == pytest.approx(MEMORY_FRACTION * available, rel=0.2)  # the machine's load moves it


def test_rate_clock_measures_after_the_first_chunk_and_warns_once():
    est = SweepEstimate(dims=("rpm",), shape=(1000,), points_to_compute=1000, n_peaks=32, bytes_per_point=100,
                        working_bytes=0, limit_bytes=1e9, limit_text="test")
    clock = RateClock(est, long_s=0.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clock.tick(10)  # the first chunk: compiled, not timed
        assert clock.estimate.rate is None and not caught
        clock.tick(10)
        clock.tick(10)
    assert len(caught) == 1, [str(w.message) for w in caught]
    text = str(caught[0].message)
    assert "rpm[1000] = 1,000 points" in text and "points/s" in text and "after the first" in text
    rate = clock.estimate.rate
    assert rate > 0 and clock.estimate.seconds == pytest.approx(1000 / rate)
    quiet = RateClock(est)  # a short sweep says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(3):
            quiet.tick(10)


def test_sweep_estimate_times_a_pilot(saved):
    est = jd.sweep_estimate(P, GRID, pilot_points=2, **KW)
    assert est.rate > 0 and est.seconds == pytest.approx(4 / est.rate) and est.compile_s >= 0
    assert "pilot of 2 points" in est.rate_text and "points/s" in est.text()
    assert est.bytes_per_point == saved[1].meta["estimate"]["bytes_per_point"]
    with pytest.raises(ValueError, match="`pilot_points` must be an integer >= 0"):
        jd.sweep_estimate(P, GRID, pilot_points=-1)
