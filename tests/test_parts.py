"""Parts of one sweep (`sweep(part=(k, n))`, `jaxdrill sweep --part K/N`, `jaxdrill merge`)
for any grid size, the refusals of `merge`, and the chunk store's atomic writes under
concurrent writers.

A 4-point grid has one chunk at the default chunk size, fewer chunks than parts: the parts
split at point granularity (part k holds every n-th point from the k-th, the documented
rule) and their merge must equal the one-process sweep of the same grid (the reference,
computed here). Its chunks hold other points than the parts' chunks, and the classifier's
reductions over a batch may round differently in the last bit, so float metrics are
compared to 1e-12 and everything else exactly.
"""

import json
import threading

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.cli import main
from jaxdrill.sweeps.parts import check_part, parse_part
from jaxdrill.sweeps.plan import plan_chunks
from jaxdrill.sweeps.store import ChunkStore

P = jd.presets["bounce_whirl"]
GRID = {"rpm": np.array([30.0, 60.0]), "wob": np.array([30e3, 60e3])}
KW = dict(t1=3.0, progress=False)
CLI_GRID = ["--preset", "bounce_whirl", "--grid", "rpm=30,60", "--grid", "wob=30e3,60e3", "--t1", "3", "--quiet"]


@pytest.fixture(scope="module")
def full():
    return jd.sweep(P, GRID, **KW)


@pytest.fixture(scope="module")
def parts3():
    return [jd.sweep(P, GRID, part=(k, 3), **KW) for k in range(3)]


def assert_same_records(a, b):
    fa, fb = a.record.to_flat(), b.record.to_flat()
    assert sorted(fa) == sorted(fb)
    for k, x in fa.items():
        x, y = np.asarray(x), np.asarray(fb[k])
        if x.dtype.kind == "f" and k.startswith("metrics."):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, err_msg=k)
        else:
            assert np.array_equal(x, y, equal_nan=True), k


@pytest.mark.parametrize("n", [2, 3])
def test_parts_of_a_small_grid_merge_to_the_full_sweep(n, full, parts3):
    parts = parts3 if n == 3 else [jd.sweep(P, GRID, part=(k, 2), **KW) for k in range(2)]
    for k, r in enumerate(parts):
        expected = np.zeros(4, bool)
        expected[k::n] = True  # every n-th point of the flat grid, from the k-th
        np.testing.assert_array_equal(r.computed.ravel(), expected)
        assert r.meta["part"] == [k, n]
        assert r.meta["fingerprint"] == full.meta["fingerprint"]  # one sweep, in every part
    merged = jd.SweepResult.merge(parts[::-1])  # any order
    assert_same_records(merged, full)
    assert "part" not in merged.meta
    assert merged.meta["timing"]["computed_points"] == 4


def test_part_plans_cover_every_point_once():
    grid = {"rpm": np.arange(5.0), "wob": np.arange(3.0)}  # 15 points
    for cs, n in [(4, 2), (4, 3), (4, 7), (100, 4), (1, 15)]:
        seen = np.concatenate([np.ravel(c["idx"]) for k in range(n)
                               for c in plan_chunks(grid, "reset", None, False, cs, part=(k, n))])
        np.testing.assert_array_equal(np.sort(seen), np.arange(15))
    # enough chunks: parts are whole chunks of the whole sweep (round robin)
    whole = plan_chunks(grid, "reset", None, False, 4)
    p1 = plan_chunks(grid, "reset", None, False, 4, part=(1, 2))
    assert [c["key"] for c in p1] == [whole[1]["key"], whole[3]["key"]]
    # continue mode: a walk along rpm (one wob column, flat index % 3) stays in one part
    for n in (2, 3):
        owner = {}
        for k in range(n):
            for c in plan_chunks(grid, "continue", "rpm", False, 2, part=(k, n)):
                for i in np.ravel(c["idx"]):
                    assert owner.setdefault(int(i) % 3, k) == k
                    owner[("point", int(i))] = k
        assert sorted(k for k in owner if isinstance(k, tuple)) == [("point", i) for i in range(15)]
    with pytest.raises(ValueError, match=r"only 3 walks along 'rpm'"):
        plan_chunks(grid, "continue", "rpm", False, 100, part=(0, 4))


def test_part_errors():
    with pytest.raises(ValueError, match=r"only 4 points, fewer than 5 parts"):
        jd.sweep(P, GRID, part=(0, 5), **KW)
    for bad in [(2, 2), (-1, 2), (0, 0), (0.5, 2), (1,), "0/2", (True, 2)]:
        with pytest.raises(ValueError, match="`part` must be"):
            check_part(bad)
    assert parse_part("3/4") == (3, 4)
    for bad in ["4/4", "1", "a/b", "1/2/3"]:
        with pytest.raises(ValueError, match="--part must be K/N"):
            parse_part(bad)


def test_merge_refuses_missing_foreign_and_duplicate_parts(parts3):
    names = ["a.npz", "b.npz", "c.npz"]
    with pytest.raises(ValueError, match=r"part 1/3 of this sweep is missing \(given: a.npz = 0/3, c.npz = 2/3\)"):
        jd.SweepResult.merge([parts3[0], parts3[2]], names=[names[0], names[2]])
    with pytest.raises(ValueError, match="a.npz and b.npz are both part 0/3"):
        jd.SweepResult.merge([parts3[0], parts3[0], parts3[1]], names=names)
    foreign = jd.SweepResult(dims=parts3[1].dims, axes=parts3[1].axes, record=parts3[1].record,
                             meta=dict(parts3[1].meta, fingerprint="0123456789abcdef0123"))
    with pytest.raises(ValueError, match="b.npz is a part of a different sweep than a.npz"):
        jd.SweepResult.merge([parts3[0], foreign, parts3[2]], names=names)
    relabelled = jd.SweepResult(dims=parts3[1].dims, axes=parts3[1].axes, record=parts3[1].record,
                                meta=dict(parts3[1].meta, part=[1, 2]))
    with pytest.raises(ValueError, match="split the sweep different ways"):
        jd.SweepResult.merge([parts3[0], relabelled, parts3[2]], names=names)


def test_cli_part_and_merge(tmp_path, full, capsys):
    files = []
    for k in range(3):  # a job array of 3 tasks, one after the other
        f = tmp_path / f"map.part{k}.npz"
        assert main(["sweep", *CLI_GRID, "--part", f"{k}/3", "--out", str(f)]) == 0
        files.append(str(f))
    assert "part 2/3: 1 of 4 points" in capsys.readouterr().out
    out = tmp_path / "map.npz"
    assert main(["merge", *files[::-1], "--out", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["out"] == str(out) and rec["shape"] == [2, 2] and rec["failed_points"] == 0
    merged = jd.SweepResult.load(out)
    assert_same_records(merged, full)
    # refusals name the files
    assert main(["merge", files[0], files[2], "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert "part 1/3 of this sweep is missing" in err and files[0] in err and files[2] in err
    other = tmp_path / "other.part1.npz"
    other_grid = [a.replace("rpm=30,60", "rpm=30,61") for a in CLI_GRID]  # another sweep, the same shapes
    assert main(["sweep", *other_grid, "--part", "1/3", "--out", str(other)]) == 0
    capsys.readouterr()
    assert main(["merge", files[0], str(other), files[2], "--out", str(tmp_path / "y.npz")]) == 2
    assert f"{other} is a part of a different sweep than {files[0]}" in capsys.readouterr().err
    assert main(["merge", *files, "--out", str(out)]) == 2  # exists
    assert "pass --overwrite" in capsys.readouterr().err
    assert main(["merge", *files, "--out", str(out), "--overwrite"]) == 0


def test_cli_part_errors(capsys):
    assert main(["sweep", *CLI_GRID, "--part", "3/3"]) == 2
    assert "--part must be K/N, integers with 0 <= K < N" in capsys.readouterr().err
    assert main(["sweep", *CLI_GRID, "--part", "0/5"]) == 2
    assert "--part (0, 5): this sweep has only 4 points, fewer than 5 parts" in capsys.readouterr().err


def test_concurrent_writers_of_one_chunk_leave_a_whole_file(tmp_path):
    """Threads of one process share a pid (the temporary name of `atomic_savez`): each
    writer's file is its own, and a reader never sees a partial or foreign chunk."""
    out = tmp_path / "race.npz"
    ChunkStore(out, "fp-race", overwrite=False)
    rng = np.random.default_rng(0)
    arrays = {"a": rng.normal(size=(256, 64)), "num_steps": np.arange(256)}
    errors, seen = [], []

    def write():
        try:
            for _ in range(15):
                ChunkStore.attach(out, "fp-race").save_chunk(3, arrays)
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    writers = [threading.Thread(target=write) for _ in range(4)]

    def read():
        # Read for as long as any writer runs (a fixed number of reads may all come before
        # the first rename on a slow machine), then once more after the last one finished.
        try:
            store = ChunkStore.attach(out, "fp-race")
            while True:
                done = not any(t.is_alive() for t in writers)
                got = store.load_chunk(3)
                if got is not None:
                    seen.append(all(np.array_equal(got[k], v) for k, v in arrays.items()))
                if done:
                    return
        except Exception as e:  # noqa: BLE001 - a torn file read is a failure, reported below
            errors.append(e)

    threads = [*writers, threading.Thread(target=read)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    assert seen and all(seen)
    names = sorted(p.name for p in (tmp_path / "race.npz.parts").iterdir())
    assert names == ["chunk_000003.npz", "manifest.json"]  # no temporary file left


def test_worker_view_never_accepts_a_bad_chunk_file(tmp_path):
    out = tmp_path / "bad.npz"
    store = ChunkStore(out, "fp-bad", overwrite=False)
    store.save_chunk(0, {"x": np.arange(3.0)})
    path = store.dir / "chunk_000000.npz"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated (as a torn write on a foreign tool would leave)
    with pytest.raises(ValueError, match="Remove the folder"):  # the client refuses it (as a local sweep does)
        ChunkStore(out, "fp-bad", overwrite=False).load_chunk(0)
    assert ChunkStore.attach(out, "fp-bad").load_chunk(0) is None  # a worker recomputes it
    assert not path.exists()
    ChunkStore.attach(out, "fp-other").save_chunk(0, {"x": np.arange(3.0)})  # another sweep's chunk 0
    assert ChunkStore.attach(out, "fp-bad").load_chunk(0) is None

