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
