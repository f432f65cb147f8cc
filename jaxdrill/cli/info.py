"""`jaxdrill params`, `jaxdrill presets` and `jaxdrill info`: what the model's fields are
(units, defaults, valid ranges, accepted unit suffixes), what the named operating points
hold, and what this installation runs on (versions, devices, the native kernel, the sweep
engines)."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform

import jax

import jaxdrill as jd

from ..model.params import FIELD_INFO
from ..model.units import format_units
from ..sweeps.engines import ENGINES
from ..sweeps.native import build as native_build
from .common import markdown_table, register

# The key values of a preset: (field, column head, scale from the model's unit).
PRESET_COLUMNS = (("rpm", "rpm", 1.0), ("wob", "W_ob (kN)", 1e-3), ("l_dp", "l_dp (m)", 1.0),
                  ("l_bha", "l_bha (m)", 1.0), ("d_well", "d_well (mm)", 1e3), ("d_co_out", "d_co_out (mm)", 1e3))


def _json_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def parameter_records() -> dict:
    """field -> unit, default, valid range, plausible range and its source, rule, dimension,
    accepted suffixes, description."""
    return {name: {"unit": i.unit, "default": i.default, "valid": i.valid, "plausible": list(i.plausible),
                   "source": i.source, "rule": i.rule, "dimension": i.dimension, "suffixes": format_units(name),
                   "description": i.description}
            for name, i in FIELD_INFO.items()}


def run_params(args: argparse.Namespace) -> int:
    records = parameter_records()
    if args.json:
        print(json.dumps(records, indent=2, ensure_ascii=False))
        return 0
    head = ("field", "unit", "default", "valid (else an error)", "plausible (else a warning)",
            "suffixes (--set, --grid)", "description")
    rows = [[n, r["unit"], f"{r['default']:g}", r["valid"], "{:g} .. {:g}".format(*r["plausible"]), r["suffixes"],
             r["description"]] for n, r in records.items()]
    print(markdown_table(head, rows))
    print("\nWhere the plausible ranges come from (jaxdrill.model.ranges):")
    for n, r in records.items():
        print(f"  {n:9s} {r['source']}")
    print("\nk_p, k_i, j_td, t_max (and z, tau_hp, tau_lp of ztorque) belong to the top drive (--top-drive stiff|soft_speed|ztorque; docs/model.md section 9).")
    print("\nAlso `lateral_stiffness`: 'paper' (eq. 19 as printed, default) or 'consistent'; `start`: the start "
          "state, 'steady' (default), 'wall' or 'rest' (docs/model.md section 5); `pipe_segments`: 0 (default, the "
          "paper's lumped pipe) or N >= 1 segments of a distributed pipe carrying torsional and axial waves "
          "(docs/model.md section 10; c_a_pipe its axial damping). A bare number is in "
          "the field's unit; e.g. --set wob=66.72kN, --set wob=15klbf, --set l_dp=5000ft, --set d_well=15in, "
          "--grid rpm=10:80:64.")
    return 0


def preset_records() -> dict:
    """preset -> its key values (model units) and the fields that differ from the defaults."""
    default = jd.DrillString().to_dict()
    out = {}
    for name, p in jd.presets.items():
        d = p.to_dict()
        out[name] = {**{f: d[f] for f, _, _ in PRESET_COLUMNS}, "start": p.start,
                     "changed": {k: v for k, v in d.items() if v != default[k]}, "parameters": d}
    return out


def run_presets(args: argparse.Namespace) -> int:
    records = preset_records()
    if args.json:
        print(json.dumps(records, indent=2, ensure_ascii=False))
        return 0
    head = ("preset", "start") + tuple(h for _, h, _ in PRESET_COLUMNS) + ("differs from the defaults in",)
    rows = [[name, r["start"]] + [f"{r[f] * scale:g}" for f, _, scale in PRESET_COLUMNS]
            + [", ".join(r["changed"]) or "(the defaults: Tables 1-2)"] for name, r in records.items()]
    print(markdown_table(head, rows))
    print("\nUse one with --preset NAME, changed with --set FIELD=VALUE; `jaxdrill params` lists every field.")
    return 0


VERSIONED = ("jax", "jaxlib", "diffrax", "equinox", "optax", "numpy")


def environment_record() -> dict:
    """What `jaxdrill info` prints: versions, JAX devices, $XLA_FLAGS, the native kernel, the
    sweep engines in order of preference and what each runs."""
    versions = {"jaxdrill": jd.__version__}
    for name in VERSIONED:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    versions["python"] = platform.python_version()
    devices = [{"id": d.id, "platform": d.platform, "kind": d.device_kind} for d in jax.devices()]
    engines = [dict(name=e.name, **e.capabilities._asdict()) for e in ENGINES]
    return {"versions": versions, "devices": devices, "xla_flags": os.environ.get("XLA_FLAGS"),
            "native": native_build.status(), "engines": engines}


def run_info(args: argparse.Namespace) -> int:
    record = environment_record()
    if args.json:
        print(json.dumps(record, indent=2, ensure_ascii=False))
        return 0
    v, nat = record["versions"], record["native"]
    print(f"jaxdrill {v['jaxdrill']}: " + ", ".join(f"{k} {v[k] or 'not installed'}" for k in (*VERSIONED, "python")))
    devs = record["devices"]
    print(f"JAX devices ({len(devs)}): " + ", ".join(f"{d['platform']}:{d['id']} ({d['kind']})" for d in devs))
    print(f"$XLA_FLAGS: {record['xla_flags'] or '(not set)'}")
    if nat["available"]:
        print(f"native kernel: available, {nat['lanes']} lanes ({nat['kernel']})\n  library {nat['library']}")
    else:
        print(f"native kernel: not available: {nat['reason']}\n  sweeps with engine=None run on the refill engine")
    if nat["compiler"] != nat["reason"]:
        print(f"  compiler: {nat['compiler']}")
    print(f"  kernel cache: {nat['cache']} (set by $JAXDRILL_CACHE, else $XDG_CACHE_HOME/jaxdrill)")
    print("sweep engines (--engine auto takes the first that can run the sweep):")
    for e in ENGINES:
        print(f"  {e.name}: {e.capabilities.text()}")
    return 0


register("params", help="list the DrillString fields: units, defaults, valid ranges, unit suffixes",
         add_arguments=_json_arg, run=run_params,
         description="Print every DrillString field with its unit, the paper's default, the valid range, the "
         "unit suffixes --set and --grid accept for it, and its meaning (jd.PARAMETER_INFO; the top drive's fields: jd.model.TOP_DRIVE_INFO).")
register("presets", help="list the named operating points and their key values",
         add_arguments=_json_arg, run=run_presets,
         description="Print each preset's rotary speed, weight on bit, lengths and diameters and the fields in "
         "which it differs from the defaults (jd.presets).")
register("info", help="print the versions, the JAX devices and the native sweep kernel's status",
         add_arguments=lambda parser: parser.add_argument("--json", action="store_true",
                                                          help="print one JSON object instead of the text"),
         run=run_info,
         description="Print the versions of jaxdrill and its dependencies, the JAX devices, $XLA_FLAGS and "
         "whether the native sweep kernel runs here (else why not: no compiler, not Linux, a failed build), "
         "with its compiler and cache directory, and the sweep engines in the order --engine auto tries them, "
         "with what each runs. Builds the kernel if it is not cached yet (once: seconds for one native vector).")
