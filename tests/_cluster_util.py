"""The sweep of the cluster tests (tests/test_cluster.py), shared with the client processes
they start: `python tests/_cluster_util.py sweep ADDRESS OUT [--wait]` runs it through a
Dask client of the scheduler at ADDRESS into OUT (`--wait`: connect, print "ready", wait
for a line on stdin, then start: two clients started together)."""

import sys

import numpy as np

import jaxdrill as jd

P = jd.presets["bounce_whirl"]
GRID = {"rpm": np.linspace(30.0, 60.0, 3), "wob": np.linspace(30e3, 60e3, 2)}  # 6 points
# A 1200 s horizon: a chunk of one point takes about half a second once compiled, so that a
# test can kill a worker while it solves one. The cluster's default chunk size for 6 points
# and 2 workers is 1 (ceil(6 / (4 x 2))): 6 tasks; the local reference uses CHUNK_SIZE.
KW = dict(t1=1200.0, save_dt=1.0, progress=False)
CHUNK_SIZE = 1
N_POINTS = 6


def main(argv):
    from distributed import Client

    cmd, address, out = argv[:3]
    assert cmd == "sweep", argv
    with Client(address) as client:
        if "--wait" in argv:
            print("ready", flush=True)
            sys.stdin.readline()
        res = jd.sweep(P, GRID, client=client, out=out, **KW)
        print("done", res.meta["timing"]["computed_points"], res.meta.get("resumed_chunks"), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
