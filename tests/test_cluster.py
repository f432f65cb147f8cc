"""Sweeps on a Dask cluster (`jd.sweep(..., client=...)`): a `LocalCluster` of 2 worker
processes with 1 thread each, reused by every test of this module (each worker pays the
JAX import and one compilation once).

The reference is a local sweep of the same grid in this process, with the same chunks:
the engine is deterministic, so the cluster's records must equal it to the last bit.
Faults are real: a worker process is killed with SIGKILL by its pid while it solves a
chunk; a client process is killed while its sweep runs; two clients (processes) write the
same sweep into the same `out` at once.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import jaxdrill as jd  # noqa: E402
from jaxdrill.sweeps import SweepInterrupted  # noqa: E402
from jaxdrill.sweeps import cluster as cluster_mod  # noqa: E402
from jaxdrill.sweeps.cluster import default_cluster_chunk  # noqa: E402

from _cluster_util import CHUNK_SIZE, GRID, KW, N_POINTS, P  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def reference(client):
    """The local sweep, on as many devices as a worker has (the chunks' sharding matters)."""
    ndev = {n for _, n in client.run(_device_count).values()}
    assert len(ndev) == 1
    (n,) = ndev
    assert n <= len(jax.local_devices())
    return jd.sweep(P, GRID, devices=jax.local_devices()[:n], chunk_size=CHUNK_SIZE, **KW)


def _device_count():
    return os.getpid(), len(jax.local_devices())


def _executing(dask_worker):
    """On a worker: its pid and the keys of the tasks it is running now."""
    return os.getpid(), [str(ts.key) for ts in dask_worker.state.executing]


def _chunks_computed():
    return cluster_mod.CHUNKS_COMPUTED["count"]


def assert_identical(a, b):
    fa, fb = a.record.to_flat(), b.record.to_flat()
    assert sorted(fa) == sorted(fb)
    for k in fa:
        assert np.array_equal(np.asarray(fa[k]), np.asarray(fb[k]), equal_nan=True), k
    for x, y in zip(a.axes, b.axes):
        np.testing.assert_array_equal(x, y)


def parts_dir(out):
    return out.with_name(out.name + ".parts")


def chunk_files(out):
    d = parts_dir(out)
    return sorted(p.name for p in d.glob("chunk_*.npz")) if d.exists() else []


def _client_process(address, out, *extra):
    return subprocess.Popen([sys.executable, os.path.join(HERE, "_cluster_util.py"), "sweep", address, str(out),
                             *extra], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, JAX_PLATFORMS="cpu"))


def test_cluster_sweep_equals_local_sweep(client, reference, tmp_path):
    assert default_cluster_chunk(N_POINTS, 2, 1024) == CHUNK_SIZE  # ceil(points / (4 x workers))
    assert default_cluster_chunk(1000, 2, 1024) == 125
    assert default_cluster_chunk(10**6, 2, 1024) == 1024  # at most the engine's default
    before = client.run(_chunks_computed)
    res = jd.sweep(P, GRID, client=client, **KW)  # default chunk size; gathered to the client
    assert_identical(res, reference)
    assert res.meta["fingerprint"] == reference.meta["fingerprint"]  # the same sweep, the same chunks
    assert res.meta["timing"]["computed_points"] == N_POINTS and res.meta["timing"]["workers"] == 2
    after = client.run(_chunks_computed)
    assert sum(after.values()) - sum(before.values()) == N_POINTS  # 6 chunks of 1 point, each computed once
    assert all(after[w] > before.get(w, 0) for w in after), (before, after)  # every worker got work
    # with `out`: the file holds the same records, the chunk folder is gone
    out = tmp_path / "map.npz"
    res2 = jd.sweep(P, GRID, client=client, out=out, **KW)
    assert_identical(jd.SweepResult.load(out), reference)
    assert_identical(res2, reference)
    assert not parts_dir(out).exists()


def test_cluster_sweep_with_point_starts_equals_local_sweep(client, reference):
    # Each point's own start (`y0`): the named start, with a lateral kick on one point.
    y0 = np.broadcast_to(np.asarray(jd.initial_state(P)), GRID["rpm"].shape + GRID["wob"].shape + (9,)).copy()
    y0[1, 0, 3] += 0.05
    local = jd.sweep(P, GRID, y0=y0, devices=jax.local_devices()[:reference.meta["timing"]["devices"]],
                     chunk_size=CHUNK_SIZE, **KW)
    res = jd.sweep(P, GRID, y0=y0, client=client, **KW)
    assert_identical(res, local)


def test_cli_scheduler_option(client, reference, tmp_path, capsys):
    from jaxdrill.cli import main

    out = tmp_path / "cli.npz"
    argv = ["sweep", "--preset", "bounce_whirl", "--grid", "rpm=30:60:3", "--grid", "wob=30e3:60e3:2",
            "--t1", str(KW["t1"]), "--save-dt", str(KW["save_dt"]), "--quiet", "--json",
            "--scheduler", client.scheduler.address, "--out", str(out)]
    assert main(argv) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["scheduler"] == client.scheduler.address and rec["timing"]["workers"] == 2
    assert_identical(jd.SweepResult.load(out), reference)


@pytest.mark.slow
def test_cluster_continue_mode_equals_local_sweep(client):
    # Walks along rpm: each block of walks is one task, its chunks in order.
    kw = dict(t1=20.0, mode="continue", axis="rpm", chunk_size=1, progress=False)  # 2 walks: 2 tasks of 4 chunks
    grid = {"rpm": np.linspace(30.0, 60.0, 4), "wob": np.linspace(30e3, 60e3, 2)}
    local = jd.sweep(P, grid, devices=jax.local_devices()[:1], **kw)
    res = jd.sweep(P, grid, client=client, **kw)
    assert_identical(res, local)


def test_interrupted_client_rerun_recomputes_no_finished_chunk(client, reference, tmp_path):
    out = tmp_path / "resume.npz"
    proc = _client_process(client.scheduler.address, out)
    try:
        deadline = time.monotonic() + 120
        while not chunk_files(out):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no chunk finished within 120 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)  # the client dies with its sweep unfinished
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    finished = chunk_files(out)
    assert finished and not out.exists()
    res = jd.sweep(P, GRID, client=client, out=out, **KW)
    assert_identical(res, reference)
    # No finished chunk computed again: the rerun read at least those on disk when it started
    # (the dead client's last running task may have added one since), computed only the rest.
    resumed = res.meta["resumed_chunks"]
    assert resumed >= len(finished)
    assert res.meta["timing"]["computed_points"] == N_POINTS - resumed
    assert not parts_dir(out).exists()


def test_max_chunks_stops_and_rerun_resumes(client, reference, tmp_path):
    out = tmp_path / "stop.npz"
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, client=client, out=out, max_chunks=1, **KW)
    n_done = len(chunk_files(out))
    assert 1 <= n_done < N_POINTS
    res = jd.sweep(P, GRID, client=client, out=out, **KW)
    assert res.meta["resumed_chunks"] >= n_done
    assert res.meta["timing"]["computed_points"] == N_POINTS - res.meta["resumed_chunks"]
    assert_identical(res, reference)


def test_two_clients_writing_one_sweep_leave_a_valid_store(client, reference, tmp_path):
    out = tmp_path / "both.npz"
    proc = _client_process(client.scheduler.address, out, "--wait")
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        proc.stdin.write("go\n")
        proc.stdin.flush()
        res = jd.sweep(P, GRID, client=client, out=out, **KW)  # the same sweep, at the same time
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "done" in stdout
    assert_identical(res, reference)
    assert_identical(jd.SweepResult.load(out), reference)
    # What may be left: a folder of whole, valid chunks of this sweep (and its manifest),
    # never a temporary or foreign file.
    if parts_dir(out).exists():
        for f in parts_dir(out).iterdir():
            assert f.name == "manifest.json" or f.name.startswith("chunk_"), f.name
    again = jd.sweep(P, GRID, client=client, out=out, **KW)
    assert again.meta.get("reused") is True


def test_worker_killed_mid_chunk_gives_the_complete_equal_result(client, reference, tmp_path):
    out = tmp_path / "kill.npz"
    with ThreadPoolExecutor(1) as pool:
        fut = pool.submit(jd.sweep, P, GRID, client=client, out=out, **KW)
        deadline = time.monotonic() + 120
        victim = None
        while victim is None:
            assert time.monotonic() < deadline, "no worker started a chunk within 120 s"
            assert not fut.done(), fut.result()
            for pid, keys in client.run(_executing).values():
                keys = [k for k in keys if k.startswith("jaxdrill-sweep-")]
                if keys:
                    victim = pid, keys[0]
                    break
            else:
                time.sleep(0.02)
        pid, key = victim
        ci = int(key.split("-")[-2])  # the task's first chunk (its key names it)
        finished_before_kill = (parts_dir(out) / f"chunk_{ci:06d}.npz").exists()
        os.kill(pid, signal.SIGKILL)
        res = fut.result(timeout=300)
    assert not finished_before_kill  # the worker died in the middle of that chunk
    print(f"killed worker pid {pid} (SIGKILL) while it ran chunk {ci} (task {key}); "
          f"the sweep finished with {res.meta['timing']['computed_points']} points computed")
    for _ in range(100):  # the process is gone (its nanny reaps it and starts a new one)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"worker process {pid} still alive")
    assert_identical(res, reference)
    assert res.meta["timing"]["computed_points"] == N_POINTS  # every chunk made it into the result
    assert_identical(jd.SweepResult.load(out), reference)
    assert not parts_dir(out).exists()


def test_client_argument_errors(client):
    with pytest.raises(ValueError, match="`devices` applies to a local sweep"):
        jd.sweep(P, GRID, client=client, devices=jax.local_devices(), **KW)
    with pytest.raises(TypeError, match="dask.distributed.Client"):
        jd.sweep(P, GRID, client="tcp://127.0.0.1:1", **KW)


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    with pytest.raises(ImportError, match=r"pip install 'jaxdrill\[dask\]'"):
        jd.sweep(P, GRID, client=object(), **KW)
