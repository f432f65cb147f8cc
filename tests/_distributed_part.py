"""One process of the two-process `jax.distributed` test (tests/test_distributed.py):
`python tests/_distributed_part.py PORT K OUT` joins the coordinator at 127.0.0.1:PORT as
process K of 2 on the CPU, computes its part of the sweep of `GRID` and saves it to OUT."""

import sys

import jax
import numpy as np

GRID = {"rpm": np.array([30.0, 60.0]), "wob": np.array([30e3, 60e3])}
KW = dict(t1=3.0, chunk_size=1, progress=False)  # 4 chunks: each process computes 2 whole chunks


def main(port: str, k: int, out: str) -> None:
    # Before anything creates a JAX array (importing jaxdrill does): the process group first.
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=k)
    import jaxdrill as jd

    assert jax.process_count() == 2 and jax.process_index() == k
    assert len(jax.devices()) == 2 * len(jax.local_devices())  # the other process's devices are seen, not used
    res = jd.sweep(jd.presets["bounce_whirl"], GRID, part=(jax.process_index(), jax.process_count()),
                   devices=jax.local_devices(), out=out, **KW)
    print("part", k, int(np.sum(res.computed)), flush=True)
    jax.distributed.shutdown()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
