"""Which engine runs a sweep, and the native kernel's build, without a real compile: each
engine's `check` and what it refuses, the table `ENGINES` deciding `engine=None`, each case
of `choose_engine` forced (kernel available, no compiler, a failing compiler, the user's
own choices, a lane count the kernel has no kernel for), the fallback of `jd.sweep` end to
end with its one warning and its recorded reason, the lanes warning and the sweep's header,
the build cache and the memory of a failed build with a stub compiler (a shell script that
answers `--version` and "compiles" by writing its `-o` file), the lane-count checks, and
kernel.cc's tableau layout and result enums against the Python side.

Runs everywhere: nothing here needs g++. The build state is per process (`build._STATE`,
`engines._WARNED`); each test that changes the environment starts from empty ones
(monkeypatch restores the real ones afterwards, so the real kernel keeps working for the
other tests) and builds into a temporary `JAXDRILL_CACHE`.
"""

import os
import pathlib
import re
import stat
import subprocess
import sys
from types import SimpleNamespace
import warnings

import diffrax
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill import DrillString
from jaxdrill.solve import EXACT, RESULTS, SolveSettings
from jaxdrill.sweeps import Execution, engines
from jaxdrill.sweeps.engines import ENGINES, NativeEngine, RefillEngine, VmapEngine, choose_engine, engine_named
from jaxdrill.sweeps.native import build, engine, models

P = jd.presets["bounce_whirl"].replace(start="steady")
GRID = {"rpm": np.array([60.0, 80.0])}
KW = dict(t1=1.0, t_transient=0.5, progress=False)


_STUB = """#!/bin/sh
case " $* " in
  *" --version "*) echo "stub c++ VERSION"; exit 0;;
  *" -dM "*) WIDTH exit 0;;
  *"-print-file-name=libmvec.so"*) echo "/usr/lib/stub/libmvec.so"; exit 0;;
esac
echo "$*" >> "LOG"
COMPILE
"""
_WRITE_OUTPUT = """out=""; prev=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
printf "stub library" > "$out"
"""
_REFUSE = """echo "kernel.cc:12:3: error: stub compiler refuses" >&2
echo "kernel.cc:40:1: error: a later error" >&2
exit 1
"""


def _stub(tmp_path, version="1.0", fail=False, avx512=False):
    """A stand-in C++ compiler: prints `version` for --version, answers the vector-width
    query (`-dM -E`; AVX-512 or not) and the libmvec query (found), logs every other call's arguments to a file and
    writes a file to its `-o` argument, or (`fail`) prints two error lines and exits 1.
    Returns (its path, its log)."""
    path = tmp_path / f"stub-cxx-{version}{'-fail' if fail else ''}"
    log = tmp_path / f"{path.name}.log"
    script = (_STUB.replace("VERSION", version).replace("LOG", str(log))
              .replace("WIDTH", 'echo "#define __AVX512F__ 1";' if avx512 else "")
              .replace("COMPILE", _REFUSE if fail else _WRITE_OUTPUT))
    path.write_text(script)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path, log


def _runs(log) -> list[str]:
    """The compile commands a stub compiler ran (one line each)."""
    return log.read_text().splitlines() if log.exists() else []


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """Empty per-process build and warning state, a temporary kernel cache."""
    monkeypatch.setattr(build, "_STATE", {})
    monkeypatch.setattr(engines, "_WARNED", set())
    monkeypatch.setenv("JAXDRILL_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


# --------------------------------------------------------------------------------------
# kernel.cc's enums against the Python side (no compiler needed)
# --------------------------------------------------------------------------------------

SOURCE = pathlib.Path(engine.__file__).with_name("kernel.cc").read_text()


def _kernel_offset(part: str) -> int:
    """Where kernel.cc reads the tableau's `part` ("b_err", "c"): the offset of its
    `pb.<part>[j] = tab[<offset> + j];`, evaluated."""
    m = re.search(rf"pb\.{part}\[j\] = tab\[([0-9 +]+) \+ j\];", SOURCE)
    assert m, f"kernel.cc no longer reads the tableau's {part} as pb.{part}[j] = tab[offset + j]"
    return sum(int(t) for t in m.group(1).split("+"))


def test_kernel_reads_the_tableau_where_python_writes_it():
    # No model physics in kernel.cc: its sizes come from the generated header.
    assert "enum Col" not in SOURCE and "#include JD_MODEL" in SOURCE
    assert "constexpr int NS = JD_N_STATE;" in SOURCE and "constexpr int N_COLS = JD_N_IN;" in SOURCE
    # The tableau the FFI call passes (`engine.tableau()`) is read part by part: its size is
    # the one the kernel accepts, and at each offset the kernel reads from stands diffrax's
    # Tsit5 part it means (a, row stride 6; b_error; c). A reordered or resized tableau
    # on either side fails here, not as a wrong step sequence.
    tab, t5 = engine.tableau(), diffrax.Tsit5.tableau
    n_tab = re.search(r"constexpr int N_TAB = ([0-9 +]+);", SOURCE).group(1)
    assert sum(int(t) for t in n_tab.split("+")) == tab.size
    assert "pb.a[i][j] = tab[i * 6 + j];" in SOURCE
    for i, row in enumerate(t5.a_lower):
        np.testing.assert_array_equal(tab[6 * i: 6 * i + len(row)], np.asarray(row, np.float64), err_msg=f"a row {i}")
    for part, want in (("b_err", t5.b_error), ("c", t5.c)):
        off = _kernel_offset(part)
        np.testing.assert_array_equal(tab[off: off + len(want)], np.asarray(want, np.float64), err_msg=part)


def test_kernel_result_codes_match_the_python_side():
    codes = dict(re.findall(r"([A-Z_]+) = ([0-9]+)", re.search(r"enum Code \{(.*?)\};", SOURCE, re.DOTALL).group(1)))
    assert {k: int(v) for k, v in codes.items()} == {k: int(RESULTS[k]) for k in codes}
    assert set(codes) == {"SUCCESS", "MAX_STEPS", "NONFINITE", "SOLVER_FAILED", "INVALID_PARAMS"}


# --------------------------------------------------------------------------------------
# The build cache: one library per key, reused; a failed build remembered
# --------------------------------------------------------------------------------------


def test_processes_building_at_once_run_the_compiler_once(fresh, tmp_path, monkeypatch):
    # Test workers or a cluster's workers that start together: the first builds, the others
    # wait on the key's lock and load its library (a slow stub compiler makes them overlap).
    cxx, log = _stub(tmp_path, "slow")
    cxx.write_text(cxx.read_text().replace('printf "stub library"', 'sleep 1; printf "stub library"'))
    monkeypatch.setenv("CXX", str(cxx))
    code = ("import sys; from jaxdrill.sweeps.native import build; "
            "sys.stdout.write(str(build.library_path(8)))")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(3)]
    paths = {p.communicate(timeout=120)[0] for p in procs}
    assert all(p.returncode == 0 for p in procs)
    assert len(paths) == 1 and pathlib.Path(paths.pop()).read_text() == "stub library"
    assert len(_runs(log)) == 1, _runs(log)  # one compile for three processes
    lib = build.library_path(8)
    # no lock or temporary left: the library and the generated model's C++ beside it
    assert sorted(p.name for p in fresh.iterdir()) == sorted([lib.name, lib.with_suffix(".model.h").name])


def test_build_cache_is_keyed_and_reused(fresh, tmp_path, monkeypatch):
    cxx, log = _stub(tmp_path, "1.0")
    monkeypatch.setenv("CXX", str(cxx))
    lib = build.library_path(8)  # into $JAXDRILL_CACHE
    assert lib.parent == fresh and lib.read_text() == "stub library"
    assert len(_runs(log)) == 1 and "-DJD_LANES=8" in _runs(log)[0].split()
    mtime = lib.stat().st_mtime_ns
    assert build.library_path(8) == lib and len(_runs(log)) == 1  # cached: the compiler is not run
    assert lib.stat().st_mtime_ns == mtime
    # no temporary file left behind: the library and the generated model's C++ beside it
    assert sorted(p.name for p in fresh.iterdir()) == sorted([lib.name, lib.with_suffix(".model.h").name])
    # Each lane count is its own library, compiled with its own -DJD_LANES.
    lib16 = build.library_path(16)
    assert lib16 != lib and len(_runs(log)) == 2 and "-DJD_LANES=16" in _runs(log)[1].split()
    # Another compiler version is another key (the same lane count compiles again) ...
    cxx2, log2 = _stub(tmp_path, "2.0")
    monkeypatch.setenv("CXX", str(cxx2))
    assert build.library_path(8) not in (lib, lib16) and len(_runs(log2)) == 1
    # ... and so is a changed source.
    monkeypatch.setenv("CXX", str(cxx))
    changed = tmp_path / "kernel.cc"
    changed.write_text(build.SOURCE.read_text() + "\n// changed\n")
    monkeypatch.setattr(build, "SOURCE", changed)
    assert build.library_path(8) not in (lib, lib16) and len(_runs(log)) == 3
    # ... and so is another generated model (another field): its own library.
    other = models.generated_model(DrillString(lateral_stiffness="consistent"), SolveSettings(contact="smooth"))
    assert other.key != models.default_model().key
    lib_other = build.library_path(8, other)
    assert lib_other not in (lib, lib16) and len(_runs(log)) == 4
    assert f'-DJD_MODEL="{lib_other.with_suffix(".model.h")}"' in _runs(log)[3].split()


def test_failed_build_is_remembered_until_the_key_changes(fresh, tmp_path, monkeypatch):
    cxx, log = _stub(tmp_path, "1.0", fail=True)
    monkeypatch.setenv("CXX", str(cxx))
    with pytest.raises(RuntimeError, match="kernel.cc:12:3: error: stub compiler refuses") as first:
        build.library_path(8)
    assert "a later error" not in str(first.value)  # the first error line, the rest in the file
    (failed,) = fresh.glob("*.failed")
    assert str(failed) in str(first.value) and "a later error" in failed.read_text()
    assert not list(fresh.glob("*.so")) and not list(fresh.glob("*.tmp*"))
    assert len(_runs(log)) == 1
    # The same key again: the remembered failure, without running the compiler.
    with pytest.raises(RuntimeError, match="stub compiler refuses.*remembered from an earlier build"):
        build.library_path(8)
    assert len(_runs(log)) == 1
    # A later process reads the file too (its own, empty build state).
    env = dict(os.environ, CXX=str(cxx), JAXDRILL_CACHE=str(fresh), JAX_PLATFORMS="cpu")
    code = "from jaxdrill.sweeps.native import build; print(build.available(8))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert "(False" in out.stdout and "remembered from an earlier build" in out.stdout, out.stdout + out.stderr
    assert len(_runs(log)) == 1
    # Another lane count, or another compiler, is another key: that one is tried.
    with pytest.raises(RuntimeError, match="stub compiler refuses"):
        build.library_path(16)
    assert len(_runs(log)) == 2
    cxx2, log2 = _stub(tmp_path, "2.0", fail=True)
    monkeypatch.setenv("CXX", str(cxx2))
    with pytest.raises(RuntimeError, match="stub compiler refuses"):
        build.library_path(8)
    assert len(_runs(log2)) == 1
    # Deleting the file retries.
    monkeypatch.setenv("CXX", str(cxx))
    failed.unlink()
    with pytest.raises(RuntimeError, match="stub compiler refuses"):
        build.library_path(8)
    assert len(_runs(log)) == 3


# --------------------------------------------------------------------------------------
# Lane counts
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("lanes", [0, 3, 12, 64, 8.0, True, "8"])
def test_native_lanes_must_be_a_kernel_lane_count(lanes):
    with pytest.raises(ValueError, match=r"`lanes`"):
        Execution(engine="native", lanes=lanes)
    with pytest.raises(ValueError, match=r"`lanes` of the native engine must be 4, 8, 16 or 32"):
        build.check_lanes(lanes)


def test_lanes_resolve_to_the_compilers_vector_width(fresh, tmp_path, monkeypatch):
    Execution(lanes=12)  # another engine may run 12 lanes: checked where the engine is known
    cxx, _ = _stub(tmp_path, "1.0", avx512=True)
    monkeypatch.setenv("CXX", str(cxx))
    assert build.kernel_lanes() == 8 and build.kernel_lanes(16) == 16
    with pytest.raises(ValueError, match=r"multiple of this CPU's vector width \(8 doubles\), got 4"):
        build.kernel_lanes(4)
    monkeypatch.setattr(build, "_STATE", {})
    cxx, _ = _stub(tmp_path, "2.0", avx512=False)
    monkeypatch.setenv("CXX", str(cxx))
    assert build.kernel_lanes() == 4 and build.kernel_lanes(4) == 4
    m = SimpleNamespace(key="0123abcd")
    assert build.target_name("jaxdrill_tsit5", 16, m) != build.target_name("jaxdrill_tsit5", 8, m)


# --------------------------------------------------------------------------------------
# The engines: each one's check, the table's order, choose_engine with each case forced
# --------------------------------------------------------------------------------------


def _kernel_stub(monkeypatch):
    monkeypatch.setattr(build, "available", lambda lanes=None: (True, "native kernel (stub)"))


REFUSED = [  # (engine, (settings, platform, lanes, mode)) -> the error's words
    (NativeEngine(), (EXACT, "cpu", None, "continue"), "engine='native' runs reset-mode sweeps only (mode='continue' "
     "runs on the vmap engine); pass engine='vmap'"),
    (NativeEngine(), (EXACT, "gpu", None, "reset"), "runs on the CPU only; the devices are 'gpu'"),
    (NativeEngine(), (EXACT.replace(solver="dopri5"), "cpu", None, "reset"), "implements Tsit5 only; got solver Dopri5"),
    (NativeEngine(), (EXACT, "cpu", 12, "reset"), "`lanes` of the native engine must be 4, 8, 16 or 32 doubles (or None: "
     "one native vector of this CPU), got 12"),
    (RefillEngine(), (EXACT, "cpu", None, "continue"), "engine='refill' runs reset-mode sweeps only"),
    (RefillEngine(), (EXACT.replace(solver=diffrax.Kvaerno5()), "cpu", None, "reset"),
     "engine='refill' runs explicit Runge-Kutta solvers with an error estimate (Tsit5, Dopri5, Dopri8, Bosh3, Heun); "
     "got Kvaerno5"),
]


@pytest.mark.parametrize("eng, args, words", REFUSED, ids=lambda v: getattr(v, "name", None))
def test_each_engine_refuses_what_it_cannot_run_and_says_why(eng, args, words, fresh, tmp_path, monkeypatch):
    # No compiler: each request is refused for what it asks, before the kernel is looked for.
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(ValueError) as e:
        eng.check(*args)
    assert words in str(e.value), str(e.value)
    # A named engine raises its own error; engine=None records it as the reason it was passed over.
    with pytest.raises(ValueError, match=re.escape(words)):
        choose_engine(eng.name, args[3], args[0], args[1], args[2])


def test_the_lane_count_and_the_environment_are_told_apart(fresh, tmp_path, monkeypatch):
    # Which check fails decides the warning: a lane count (NativeLanesUnsupported), the
    # environment (NativeUnavailable), or the request (a plain ValueError, silent).
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(engine.NativeLanesUnsupported, match="got 12"):
        NativeEngine().check(EXACT, "cpu", 12, "reset")  # no compiler needed to refuse 12
    with pytest.raises(engine.NativeUnavailable, match="no C\\+\\+ compiler"):
        NativeEngine().check(EXACT, "cpu", 8, "reset")
    for other in (("gpu", 12), ("cpu", None)):
        with pytest.raises(ValueError) as e:
            NativeEngine().check(EXACT.replace(solver="dopri5") if other[0] == "cpu" else EXACT, *other, "reset")
        assert type(e.value) is ValueError, e.value


def test_the_vmap_engine_runs_every_request_and_the_names_are_the_tables():
    for args in ((EXACT.replace(solver=diffrax.Kvaerno5()), "gpu", 12, "continue"), (EXACT, "cpu", None, "reset")):
        VmapEngine().check(*args)  # no error
    assert [e.name for e in ENGINES] == ["native", "refill", "vmap"]
    assert all(engine_named(e.name) is e for e in ENGINES)
    with pytest.raises(ValueError, match=r"`engine` must be one of 'native', 'refill', 'vmap' or None \(automatic\), "
                       r"got 'numba'"):
        engine_named("numba")
    with pytest.raises(ValueError, match="`engine` must be one of"):
        Execution(engine="numba")
    for e in ENGINES:  # what `jaxdrill info` prints
        assert e.capabilities.text().startswith(" and ".join(e.capabilities.modes) + " mode; solvers: ")


def test_the_tables_order_decides_the_automatic_choice(monkeypatch):
    _kernel_stub(monkeypatch)
    assert choose_engine(None, "reset", EXACT) == (NativeEngine(), None)
    # The same request with the table reordered: its first engine that can run it.
    monkeypatch.setattr(engines, "ENGINES", (RefillEngine(), NativeEngine(), VmapEngine()))
    assert choose_engine(None, "reset", EXACT) == (RefillEngine(), None)
    monkeypatch.setattr(engines, "ENGINES", (VmapEngine(), NativeEngine(), RefillEngine()))
    assert choose_engine(None, "reset", EXACT) == (VmapEngine(), None)
    # ... and the reason names what was passed over before the one chosen, in table order.
    monkeypatch.setattr(engines, "ENGINES", (RefillEngine(), NativeEngine(), VmapEngine()))
    choice = choose_engine(None, "reset", EXACT.replace(solver=diffrax.Kvaerno5()))
    assert choice.name == "vmap" and choice.reason.index("engine='refill'") < choice.reason.index("engine='native'")


def test_automatic_choice_is_native_where_the_kernel_runs(monkeypatch):
    _kernel_stub(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert choose_engine(None, "reset", EXACT) == (NativeEngine(), None)
        assert choose_engine(None, "reset", EXACT, lanes=16) == (NativeEngine(), None)
    assert choose_engine("vmap", "reset", EXACT) == (VmapEngine(), None)


USER_CHOICES = [  # (mode, settings, platform, lanes) -> engine, words of the reason
    (("reset", EXACT.replace(solver="dopri5"), "cpu", None), "refill", "implements Tsit5 only; got solver Dopri5"),
    (("reset", EXACT, "gpu", None), "refill", "runs on the CPU only; the devices are 'gpu'"),
    (("reset", EXACT, "gpu", 12), "refill", "runs on the CPU only; the devices are 'gpu'"),  # not for its lanes
    (("continue", EXACT, "cpu", None), "vmap", "mode='continue' runs on the vmap engine only"),
    (("continue", EXACT, "cpu", 12), "vmap", "mode='continue' runs on the vmap engine only"),
    (("reset", EXACT.replace(solver=diffrax.Kvaerno5()), "cpu", None), "vmap", "Kvaerno5"),
]


@pytest.mark.parametrize("args, name, words", USER_CHOICES)
def test_the_users_own_choice_is_recorded_without_a_warning(args, name, words, fresh, tmp_path, monkeypatch):
    # No compiler either: the user's choice rules the kernel out first, so nothing warns.
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        choice = choose_engine(None, *args)
    assert choice.name == name and words in choice.reason, choice


@pytest.mark.parametrize("lanes, avx512, words", [
    (12, False, "`lanes` of the native engine must be 4, 8, 16 or 32 doubles"),
    (64, False, "`lanes` of the native engine must be 4, 8, 16 or 32 doubles"),
    (4, True, "a multiple of this CPU's vector width (8 doubles), got 4"),
])
def test_a_lane_count_without_a_kernel_warns_and_names_it(lanes, avx512, words, fresh, tmp_path, monkeypatch):
    cxx, log = _stub(tmp_path, "1.0", avx512=avx512)
    monkeypatch.setenv("CXX", str(cxx))
    with pytest.warns(UserWarning, match=re.escape(f"lanes={lanes} passes the native kernel over (")) as caught:
        choice = choose_engine(None, "reset", EXACT, lanes=lanes)
    assert choice.name == "refill" and words in choice.reason
    (w,) = [w for w in caught if issubclass(w.category, UserWarning)]
    text = str(w.message)
    assert words in text and "runs on the refill engine" in text and "lanes=None runs it on the native kernel" in text, text
    assert "engine='refill' chooses the refill engine without this warning" in text
    assert w.filename == __file__  # the user's line
    assert _runs(log) == []  # nothing was compiled
    with warnings.catch_warnings():  # the engine named: its lanes, no warning
        warnings.simplefilter("error")
        assert choose_engine("refill", "reset", EXACT, lanes=lanes) == (RefillEngine(), None)


# --------------------------------------------------------------------------------------
# The fallback end to end: no compiler, a failing compiler
# --------------------------------------------------------------------------------------


def _native_warnings(caught):
    return [w for w in caught if issubclass(w.category, RuntimeWarning) and "engine='native'" in str(w.message)]


@pytest.mark.parametrize("case", ["missing", "failing"])
def test_sweep_falls_back_to_refill_warns_once_and_records_why(case, fresh, tmp_path, monkeypatch):
    if case == "missing":
        cxx, log = tmp_path / "no-such-compiler", None
        words = f"no C++ compiler ($CXX='{cxx}' is not an executable file)"
    else:
        cxx, log = _stub(tmp_path, "1.0", fail=True)
        words = "failed: kernel.cc:12:3: error: stub compiler refuses"
    monkeypatch.setenv("CXX", str(cxx))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        a = jd.sweep(P, GRID, **KW)
        b = jd.sweep(P, GRID, **KW)
    (w,) = _native_warnings(caught)  # once per process
    assert w.filename == __file__  # it points at the user's call of jd.sweep
    text = str(w.message)
    assert text.startswith("engine='native' is not available here: ") and words in text, text
    assert "Sweeps run on the refill engine instead" in text and "jaxdrill info" in text
    for res in (a, b):
        assert res.meta["config"]["engine"] == "refill"
        assert words in res.meta["config"]["engine_reason"]
        np.testing.assert_array_equal(res.result, RESULTS.SUCCESS)
    with pytest.raises(ValueError, match=re.escape("engine='native' is not available here: ") + ".*"
                       + re.escape(words)):
        jd.sweep(P, GRID, engine="native", **KW)
    if log is not None:
        assert len(_runs(log)) == 1  # the failed build, tried once in this process


def test_sweep_with_lanes_without_a_kernel_warns_and_says_so_in_its_header(capsys):
    # The real kernel (or none): lanes=3 has no kernel anywhere, so engine=None runs refill.
    with pytest.warns(UserWarning, match=r"lanes=3 passes the native kernel over .*got 3\)") as caught:
        res = jd.sweep(P, GRID, lanes=3, **dict(KW, progress=None))
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
    c = res.meta["config"]
    assert c["engine"] == "refill" and c["lanes"] == 3 and c["engine_reason"].endswith("got 3"), c
    (header,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("jaxdrill sweep: ")]
    assert header.startswith("jaxdrill sweep: rpm[2] = 2 points, reset mode, engine refill (why not a faster one: "
                             "`lanes` of the native engine must be 4, 8, 16 or 32 doubles"), header
    np.testing.assert_array_equal(res.result, RESULTS.SUCCESS)


def test_compiler_falls_back_to_clang_then_the_ziglang_wheel(fresh, tmp_path, monkeypatch):
    import types

    monkeypatch.delenv("CXX", raising=False)
    real_which = build.shutil.which
    have = {"g++": None, "clang++": "/usr/bin/clang++"}
    monkeypatch.setattr(build.shutil, "which", lambda n: have[n] if n in have else real_which(n))
    assert build.compiler() == "/usr/bin/clang++"
    have["clang++"] = None
    monkeypatch.setitem(sys.modules, "ziglang", None)  # not installed
    with pytest.raises(RuntimeError, match=r"neither g\+\+ nor clang\+\+.*jaxdrill\[zig\]"):
        build.compiler()
    wheel = tmp_path / "ziglang"
    wheel.mkdir()
    (wheel / "zig").write_text("#!/bin/sh\necho zig \"$@\"\n")
    (wheel / "zig").chmod(0o755)
    monkeypatch.setitem(sys.modules, "ziglang", types.SimpleNamespace(__file__=str(wheel / "__init__.py")))
    cxx = build.compiler()  # a wrapper in the cache that runs `zig c++`
    assert pathlib.Path(cxx).parent == fresh
    out = subprocess.run([cxx, "--version"], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "zig c++ --version"
