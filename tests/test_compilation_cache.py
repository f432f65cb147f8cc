"""The test run's persistent compilation cache (set up in tests/conftest.py) really stores
and reads programs: most of the suite's time is compilation, so a cache that silently
fails (JAX's size cap without `filelock` reads and writes nothing) costs minutes."""

import os
import uuid

import jax
import jax.numpy as jnp
import pytest


@pytest.fixture()
def every_compile_cached():
    old = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    yield
    jax.config.update("jax_persistent_cache_min_compile_time_secs", old)


def _entries(folder):
    """The cached programs of the test's function (JAX names an entry after it)."""
    return {f for f in os.listdir(folder) if f.startswith("jit__salted") and f.endswith("-cache")}


def test_a_compiled_program_is_written_and_read_back(every_compile_cached):
    folder = os.environ["JAX_COMPILATION_CACHE_DIR"]
    assert jax.config.jax_compilation_cache_dir == folder
    salt = float(uuid.uuid4().int % 10**9)  # a program no earlier run compiled
    x = jnp.ones(3)

    def _salted(x):
        return jnp.sin(x) * salt

    before = _entries(folder) if os.path.isdir(folder) else set()
    jax.jit(_salted)(x).block_until_ready()
    new = _entries(folder) - before
    assert len(new) == 1, f"no cache entry written in {folder}"
    jax.clear_caches()  # the in-memory executables: the next call must come from the file
    hits = []

    def listen(event, **kwargs):
        hits.append(event)

    jax.monitoring.register_event_listener(listen)
    try:
        jax.jit(_salted)(x).block_until_ready()
    finally:
        jax.monitoring.unregister_event_listener(listen)
    assert "/jax/compilation_cache/cache_hits" in hits


_PROBE = """
import json, numpy as np, jaxdrill as jd
p = jd.presets["normal"]
tr = jd.simulate(p, t1=1.0, ts=np.linspace(0.0, 1.0, 5))
bad = jd.simulate(p, t1=1.0, ts=np.linspace(0.0, 1.0, 5), max_steps=10)
print(json.dumps({"z": np.asarray(tr.z).tolist(), "result": int(tr.result), "bad": int(bad.result)}))
"""


def test_eqx_on_error_does_not_change_outcomes():
    # conftest.py sets EQX_ON_ERROR=nan so that programs with equinox's runtime checks are
    # cached (JAX caches none with host callbacks). jaxdrill's solves run with throw=False and
    # report result codes, so a user's program (the variable unset) gets the same numbers and
    # codes: checked here against a fresh interpreter without it.
    import json
    import subprocess
    import sys
    import warnings

    import numpy as np

    import jaxdrill as jd

    assert os.environ.get("EQX_ON_ERROR") == "nan"
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", _PROBE], env=env, capture_output=True, text=True,
                         check=True, timeout=300)
    user = json.loads(out.stdout.strip().splitlines()[-1])
    p = jd.presets["normal"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = jd.simulate(p, t1=1.0, ts=np.linspace(0.0, 1.0, 5))
        bad = jd.simulate(p, t1=1.0, ts=np.linspace(0.0, 1.0, 5), max_steps=10)
    assert user["z"] == np.asarray(tr.z).tolist()
    assert user["result"] == int(tr.result) == 0 and user["bad"] == int(bad.result) == int(jd.solve.RESULTS.MAX_STEPS)
