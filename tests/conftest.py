"""Shared test set-up: float64, the reference oracle on sys.path, and cached reference runs.

Compilation dominates the cost of these tests (a few seconds per static configuration of
the solve on a 2-core machine), so the tight "reference" runs below all share one static
configuration per stiffness form: Dopri8, rtol 1e-12, atol 1e-14, an explicit y0 and
`N_SAVE` save times. Tests in several files reuse the same compiled solve that way.
"""

import importlib.util
import os
import sys

# One compilation cache for the whole run, shared by every process it starts (pytest-xdist
# workers, CLI subprocesses, notebook kernels, Dask workers), so a program compiled once is
# read back elsewhere instead of compiled again, and kept for the next run on this machine
# (compilation is most of this suite's cost: measured 15 min for the default run with an
# empty cache, 5.4 min with a full one, 2 cores). It lies beside the native kernel's cache
# (`jaxdrill.sweeps.native.build.cache_dir()`: $JAXDRILL_CACHE, else
# $XDG_CACHE_HOME/jaxdrill, else ~/.cache/jaxdrill), capped at 2 GiB (JAX drops the least
# recently used entries); `JAX_COMPILATION_CACHE_DIR` chooses another folder. Set in the
# environment before JAX (and equinox) are imported, so that subprocesses inherit it.
# JAX writes no cache entry for a computation with host callbacks, which is what equinox's
# runtime checks (`eqx.error_if`, used inside diffrax) compile to unless EQX_ON_ERROR=nan,
# under which a failed check gives NaN instead of raising: jaxdrill itself raises no such
# errors (its solves run with throw=False and report result codes), so the tests' outcomes
# do not depend on it (tests/test_compilation_cache.py::test_eqx_on_error_does_not_change_outcomes
# compares a run without it, in a fresh interpreter, with one under it).
_CACHE = os.environ.get("JAXDRILL_CACHE") or os.path.join(
    os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "jaxdrill")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(_CACHE, "xla-tests"))
if importlib.util.find_spec("filelock"):  # JAX's size cap needs it (else no entry is read or written)
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(2 * 2**30))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax

# Before anything builds an array: the model needs float64 (penetrations ~1e-3 m on
# states of order 1). jaxdrill also sets this on import; the tests do not rely on that.
jax.config.update("jax_enable_x64", True)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxdrill as jd  # noqa: E402
import reference_model as rm  # noqa: E402

# docs/model.md section 5: pin eps and tau, so that a later change of defaults does not move
# the checks.
PIN = {"eps": 100.0, "tau": 10.0}

# Tight solves: jaxdrill with Dopri8 (8th order) at rtol 1e-12, atol 1e-14; the reference
# with scipy's DOP853 at rtol 1e-12, atol 1e-14 (docs/model.md section 5's settings).
TIGHT = {"solver": "dopri8", "rtol": 1e-12, "atol": 1e-14}
REF_TIGHT = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-14}

T1 = 5.0
N_SAVE = 501  # 0.01 s spacing over 5 s
CHECK_TIMES = (0.5, 1.0, 2.0, 5.0)  # docs/model.md section 5's table times


def save_grid(t1=T1, n=N_SAVE):
    """`n` uniform save times on [0, t1], with docs/model.md's check times present exactly."""
    ts = np.linspace(0.0, t1, n)
    for tc in CHECK_TIMES:
        i = np.argmin(np.abs(ts - tc))
        if abs(ts[i] - tc) < 1e-9:
            ts[i] = tc
    return ts


WALL_Y0_LATERAL = (0.078, 0.0, 0.0, 0.2)  # x0, y0, xdot0, ydot0 (docs/model.md section 5)

# name -> (preset, overrides, lateral initial state or None for the default state)
CASES = {
    "normal": ("normal", {}, None),
    "bounce_whirl": ("bounce_whirl", {}, None),
    "n_b_1": ("normal", {"n_b": 1.0}, None),
    "wall_contact": ("normal", {"lateral_stiffness": "consistent"}, WALL_Y0_LATERAL),
}


def case_params(name):
    """(jaxdrill DrillString, reference-model dict, y0 as numpy) for a named case.

    y0 comes from the reference model's own docs/model.md section 5 initial state, so the
    jaxdrill run and the reference start from the same numbers (jaxdrill's default state
    is checked against it separately)."""
    preset, over, lateral = CASES[name]
    # The cases start from the steady state of docs/model.md section 5 (given as y0; the
    # DrillString says so too, so that cases stack under vmap whatever their preset's start).
    p = jd.presets[preset].replace(**PIN, **over, start="steady")
    q = rm.preset(preset, **PIN, **over)
    y0 = rm.initial_state(q)
    if lateral is not None:
        y0[:4] = lateral
    return p, q, y0


class _RunCache:
    def __init__(self):
        self.jd = {}
        self.ref = {}

    def jaxdrill(self, name):
        if name not in self.jd:
            p, _, y0 = case_params(name)
            tr = jd.simulate(p, t1=T1, ts=save_grid(), y0=y0, **TIGHT)
            assert tr.success, tr.message
            self.jd[name] = tr
        return self.jd[name]

    def reference(self, name):
        if name not in self.ref:
            _, q, y0 = case_params(name)
            self.ref[name] = rm.solve(q, save_grid(), y0=y0, **REF_TIGHT)
        return self.ref[name]


@pytest.fixture(scope="session")
def runs():
    """Session cache of the tight 5 s runs of `CASES`: `runs.jaxdrill(name)` (a
    Trajectory) and `runs.reference(name)` (the scipy DOP853 solution dict)."""
    return _RunCache()


# Scheduling for pytest-xdist (`--dist loadgroup --no-loadscope-reorder`, pyproject.toml):
# a test file is one unit of work on one worker (its module fixtures are computed once),
# except the notebooks, one unit each. Units go to whichever worker is free, in the order
# below: the longest first (measured with an empty compilation cache, 2 cores, 2026-12-21),
# the many short files last, so that the two workers finish together. The order changes no
# outcome, only how long the run takes.
_LONGEST_FIRST = ("test_sweep.py", "test_optimise.py", "test_engines.py", "test_adjoint.py", "test_native_engine.py",
                  "test_notebooks.py", "test_sensitivity.py", "test_cluster.py", "test_cli_sweep.py",
                  "test_simulate.py", "test_basin.py", "test_smooth.py", "test_cli.py")


def pytest_collection_modifyitems(config, items):
    def rank(item):
        name = item.path.name
        return _LONGEST_FIRST.index(name) if name in _LONGEST_FIRST else len(_LONGEST_FIRST)

    items.sort(key=rank)  # stable: the order within a file is kept
    for item in items:
        if not item.get_closest_marker("xdist_group"):
            unit = item.nodeid if item.path.name == "test_notebooks.py" else item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(unit))
