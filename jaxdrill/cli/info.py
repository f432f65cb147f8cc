"""`jaxdrill params` and `jaxdrill presets`: what the model's fields are (units, defaults,
valid ranges, accepted unit suffixes) and what the named operating points hold."""

from __future__ import annotations

import argparse
import json

import jaxdrill as jd

from ..model.params import PARAMETER_INFO
from ..model.units import format_units
from .common import markdown_table, register

# The key values of a preset: (field, column head, scale from the model's unit).
PRESET_COLUMNS = (("rpm", "rpm", 1.0), ("wob", "W_ob (kN)", 1e-3), ("l_dp", "l_dp (m)", 1.0),
                  ("l_bha", "l_bha (m)", 1.0), ("d_well", "d_well (mm)", 1e3), ("d_co_out", "d_co_out (mm)", 1e3))


def _json_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def parameter_records() -> dict:
    """field -> unit, default, valid range, rule, dimension, accepted suffixes, description."""
    return {name: {"unit": i.unit, "default": i.default, "valid": i.valid, "rule": i.rule,
                   "dimension": i.dimension, "suffixes": format_units(name), "description": i.description}
            for name, i in PARAMETER_INFO.items()}


def run_params(args: argparse.Namespace) -> int:
    records = parameter_records()
    if args.json:
        print(json.dumps(records, indent=2, ensure_ascii=False))
        return 0
    head = ("field", "unit", "default", "valid", "suffixes (--set, --grid)", "description")
    rows = [[n, r["unit"], f"{r['default']:g}", r["valid"], r["suffixes"], r["description"]] for n, r in records.items()]
    print(markdown_table(head, rows))
    print("\nAlso `lateral_stiffness`: 'paper' (eq. 19 as printed, default) or 'consistent'; `start`: the start "
          "state, 'steady' (default), 'wall' or 'rest' (docs/model.md section 5). A bare number is in "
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


register("params", help="list the DrillString fields: units, defaults, valid ranges, unit suffixes",
         add_arguments=_json_arg, run=run_params,
         description="Print every DrillString field with its unit, the paper's default, the valid range, the "
         "unit suffixes --set and --grid accept for it, and its meaning (jd.PARAMETER_INFO).")
register("presets", help="list the named operating points and their key values",
         add_arguments=_json_arg, run=run_presets,
         description="Print each preset's rotary speed, weight on bit, lengths and diameters and the fields in "
         "which it differs from the defaults (jd.presets).")
