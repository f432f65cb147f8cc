"""`jax.distributed` across two processes of this machine (CPU): each joins one process
group (`jax.distributed.initialize(coordinator_address="127.0.0.1:PORT", num_processes=2,
process_id=k)`), computes `part=(jax.process_index(), jax.process_count())` of one sweep on
its own devices into its own file; the merged parts must equal the single-process sweep of
the same grid and chunks (computed here) to the last bit."""

import os
import socket
import subprocess
import sys

import jax
import numpy as np

import jaxdrill as jd

from _distributed_part import GRID, KW

HERE = os.path.dirname(os.path.abspath(__file__))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_jax_distributed_processes_merge_to_the_single_process_sweep(tmp_path):
    port = _free_port()
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)  # one CPU device per process
    files = [tmp_path / f"part{k}.npz" for k in range(2)]
    procs = [subprocess.Popen([sys.executable, os.path.join(HERE, "_distributed_part.py"), str(port), str(k),
                               str(files[k])], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for k in range(2)]
    try:
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    assert [o.split()[:3] for o, _ in outs] == [["part", "0", "2"], ["part", "1", "2"]]
    parts = [jd.SweepResult.load(f) for f in files]
    merged = jd.SweepResult.merge(parts, names=[str(f) for f in files])
    single = jd.sweep(jd.presets["bounce_whirl"], GRID, devices=jax.local_devices()[:1], **KW)  # 1 device, as each process
    fa, fb = merged.record.to_flat(), single.record.to_flat()
    assert sorted(fa) == sorted(fb)
    for k in fa:
        assert np.array_equal(np.asarray(fa[k]), np.asarray(fb[k]), equal_nan=True), k
    assert merged.meta["fingerprint"] == single.meta["fingerprint"]

