"""Units and discoverability: `jd.PARAMETER_INFO`, unit suffixes of `--set`/`--grid`
(`jaxdrill.model.units`), `jaxdrill params` and `jaxdrill presets`.

The expected conversions are written from the definitions (1 lbf = 0.45359237 kg x
9.80665 m/s^2, 1 ft = 12 in = 12 x 25.4 mm, pi rad/s = 30 rev/min), not from the module's
table."""

import argparse
import json
import math

import pytest

import jaxdrill as jd
from jaxdrill.cli import main
from jaxdrill.cli.common import parameters_from_args
from jaxdrill.cli.sweep import _parse_grid
from jaxdrill.model.units import UNITS, parse_quantity, units_of

LBF = 0.45359237 * 9.80665  # N


@pytest.mark.parametrize("name, text, expected", [
    ("wob", "66.72kN", 66720.0),
    ("wob", "15klbf", 15e3 * LBF),
    ("wob", "1000 lbf", 1000 * LBF),
    ("wob", "44763", 44763.0),
    ("wob", "4.4763e4N", 44763.0),
    ("wob", " 66.72 kN ", 66720.0),
    ("l_dp", "5000ft", 5000 * 12 * 0.0254),
    ("l_dp", "0.5m", 0.5),
    ("l_dp", "2km", 2000.0),
    ("d_well", "9in", 9 * 0.0254),
    ("d_well", "381mm", 0.381),
    ("rpm", "45rpm", 45.0),
    ("rpm", "45RPM", 45.0),
    ("rpm", f"{math.pi!r}rad/s", 30.0),
    ("rpm", "0.5rev/s", 30.0),
    ("E", "210GPa", 210e9),
    ("rho_fl", "1.5g/cm^3", 1500.0),
    ("c2", "-0.684m/h", -0.684 / 3600),
    ("k_c", "25kN/mm", 2.5e7),
    ("c1", "1.35e-8", 1.35e-8),
    ("mu_e", "0.35", 0.35),
])
def test_parse_quantity_values(name, text, expected):
    assert parse_quantity(name, text) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", sorted(jd.PARAMETER_INFO))
def test_round_trip_through_every_suffix(name):
    # A value written in each accepted unit reads back as the same model value.
    v = 1.2345 * jd.PARAMETER_INFO[name].default or 1.0
    for unit, factor in units_of(name).items():
        if unit != "-":
            assert parse_quantity(name, f"{v / factor!r}{unit}") == pytest.approx(v, rel=1e-12), unit
    assert parse_quantity(name, repr(v)) == v


@pytest.mark.parametrize("name, text, words", [
    ("wob", "5000ft", ["wob", "5000ft", "'ft' is a unit of length", "in N", "kN", "lbf"]),
    ("l_dp", "66kN", ["l_dp", "66kN", "unit of force", "in m", "ft"]),
    ("rpm", "45Hz", ["rpm", "45Hz", "unknown unit 'Hz'", "rev/min", "rad/s"]),
    ("wob", "abc", ["wob", "abc", "needs a finite number", "N"]),
    ("wob", "nan", ["wob", "nan", "finite number"]),
    ("wob", "inf kN", ["wob", "inf kN", "finite number"]),
    ("wob", "1e400", ["wob", "1e400", "finite"]),
    ("c1", "1kN", ["c1", "1kN", "none (a plain number)"]),
    ("wobb", "1", ["'wobb' is not a numeric DrillString field"]),
])
def test_parse_quantity_errors_name_field_value_and_unit(name, text, words):
    with pytest.raises(ValueError) as e:
        parse_quantity(name, text)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_every_dimension_has_its_model_unit():
    for name, info in jd.PARAMETER_INFO.items():
        table = UNITS[info.dimension]
        if table and info.unit not in ("-",):
            assert table.get(info.unit) == 1.0 or info.unit == "rev/min" and table["rpm"] == 1.0, name


def test_parameter_info_is_public_and_complete():
    p = jd.DrillString()
    assert set(jd.PARAMETER_INFO) == set(p.to_dict()) - {"lateral_stiffness", "start", "pipe_segments", "top_drive", "k_w"}
    td = jd.TopDrive()  # the top drive's fields: their own table, in FIELD_INFO with the string's
    assert set(jd.model.TOP_DRIVE_INFO) == set(td.to_dict()) - {"law"}
    assert set(jd.model.FIELD_INFO) == set(jd.PARAMETER_INFO) | set(jd.model.TOP_DRIVE_INFO) | {"k_w"}
    for name, info in jd.model.TOP_DRIVE_INFO.items():
        assert info.default == float(getattr(td, name)) and info.unit and info.description, name
    assert jd.model.units.parse_quantity("t_max", "40kNm") == 40e3
    assert jd.model.units.parse_quantity("k_p", "2kN m s/rad") == 2e3
    for name, info in jd.PARAMETER_INFO.items():
        assert info.name == name and info.default == float(getattr(p, name)), name
        assert info.unit and info.description and info.valid
        with pytest.raises(TypeError):  # named fields only: no positions of the old tuples
            info[0]
    assert jd.PARAMETER_INFO["wob"].unit == "N" and jd.PARAMETER_INFO["rpm"].unit == "rev/min"
    assert jd.PARAMETER_INFO["d_co_out"].valid == "> 0, > d_co_in, < d_well"


def test_replace_with_a_non_number_names_the_field():
    with pytest.raises(ValueError, match=r"`wob` \(weight on bit\) needs a number in N, got 'abc'"):
        jd.presets["normal"].replace(wob="abc")
    with pytest.raises(ValueError, match="`l_dp`"):
        jd.DrillString(l_dp=[1.0, "x"])


def _args(*sets, preset="normal"):
    return argparse.Namespace(preset=preset, set=list(sets))


def test_set_with_suffixes():
    p, changes = parameters_from_args(_args("wob=15klbf", "l_dp=5000ft", "rpm=45rpm", "d_well=15in"))
    assert float(p.wob) == pytest.approx(15e3 * LBF) and changes["wob"] == pytest.approx(15e3 * LBF)
    assert float(p.l_dp) == pytest.approx(1524.0) and float(p.rpm) == 45.0
    assert float(p.d_well) == pytest.approx(0.381)


def test_grid_with_suffixes():
    grid = _parse_grid(["wob=10kN:100kN:3", "l_dp=3000ft,5000ft"])
    assert grid["wob"].tolist() == pytest.approx([10e3, 55e3, 100e3])
    assert grid["l_dp"].tolist() == pytest.approx([914.4, 1524.0])


@pytest.mark.parametrize("args, words", [
    (["--set", "wob=5000ft"], ["--set wob=5000ft", "'ft' is a unit of length", "in N"]),
    (["--set", "l_dp=1km2"], ["--set l_dp=1km2", "unknown unit 'km2'", "in m"]),
    (["--set", "rpm=40", "--set", "rpm=45"], ["--set rpm=45", "already set by --set rpm=40", "once"]),
    (["--set", "wob=abc"], ["wob='abc'", "needs a finite number", "in N"]),
])
def test_set_errors_are_one_line(args, words, capsys):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxdrill: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)


def test_params_command(capsys):
    assert main(["params", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert set(rec) == set(jd.model.FIELD_INFO)  # the string's fields and the top drive's
    assert rec["t_max"]["unit"] == "N m" and "kNm" in rec["t_max"]["suffixes"]
    assert rec["wob"]["unit"] == "N" and rec["wob"]["default"] == 44763.0
    assert "klbf" in rec["wob"]["suffixes"] and "ft" in rec["l_dp"]["suffixes"]
    assert rec["d_well"]["valid"] == "> 0, > d_co_out, > d_dp_out"
    assert rec["rpm"]["plausible"] == [1.0, 300.0] and "rpm" in rec["rpm"]["source"]
    assert main(["params"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| wob "))
    assert "| N " in row and "44763" in row and "weight on bit" in row and "0 .. 400000" in row
    assert any(line.split()[:1] == ["k_c"] and "paper 2.5e7" in line for line in out.splitlines())


def test_presets_command(capsys):
    assert main(["presets", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert set(rec) == set(jd.presets)
    assert rec["mitigation"]["rpm"] == 45.0 and rec["mitigation"]["wob"] == 66720.0
    assert rec["mitigation"]["l_dp"] == 5000.0
    assert set(rec["bounce_whirl"]["changed"]) == {"l_dp", "rpm", "start"} and rec["normal"]["changed"] == {}
    assert rec["bounce_whirl"]["start"] == "wall" and rec["normal"]["start"] == "steady"
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| mitigation "))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:5] == ["mitigation", "steady", "45", "66.72", "5000"]
