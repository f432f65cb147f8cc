"""`SweepResult.to_xarray`/`.to_netcdf` and `Trajectory.to_xarray`/`.to_netcdf`: values,
coordinates, units and metadata survive a netCDF round trip through `xarray.open_dataset`.

The results are built from known arrays (no solve), so every value read back is compared
with the one put in."""

import json
import sys

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.analysis.regime import FLAG_NAMES, METRIC_INFO, PEAK_VARIABLES, Regime
from jaxdrill.solve.results import Trajectory

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")
pytest.importorskip("h5py")

RPM = np.array([20.0, 40.0, 60.0])
WOB = np.array([30e3, 60e3])


def _sweep_result():
    rng = np.random.default_rng(0)
    shape = (3, 2)
    rec = Regime(
        **{k: rng.random(shape) > 0.5 for k in FLAG_NAMES},
        metrics={k: rng.standard_normal(shape) for k in METRIC_INFO},
        peaks={v: rng.standard_normal(shape + (4,)) for v in PEAK_VARIABLES},
        peak_counts={v: rng.integers(0, 5, shape) for v in PEAK_VARIABLES},
        result=np.array([[0, 0], [1, 0], [0, 0]]),
        num_steps=rng.integers(100, 1000, shape),
        y_final=rng.standard_normal(shape + (9,)),
        troughs={v: rng.standard_normal(shape + (4,)) for v in PEAK_VARIABLES},
        trough_counts={v: rng.integers(0, 5, shape) for v in PEAK_VARIABLES},
    )
    meta = {"params": jd.presets["bounce_whirl"].to_dict(), "mode": "reset", "config": {"t1": 6.0, "engine": "refill"},
            "reverse": False, "axis": None, "lane_efficiency": 0.75}
    return jd.SweepResult(dims=("rpm", "wob"), axes=(RPM, WOB), record=rec, meta=meta)


def test_sweep_round_trip(tmp_path):
    res = _sweep_result()
    path = res.to_netcdf(tmp_path / "map.nc")
    with xr.open_dataset(path) as ds:
        ds.load()
    assert ds["mse"].dims == ("rpm", "wob")
    np.testing.assert_array_equal(ds["rpm"].values, RPM)
    np.testing.assert_array_equal(ds["wob"].values, WOB)
    assert ds["rpm"].attrs["units"] == "rev/min" and ds["wob"].attrs["units"] == "N"
    assert ds["wob"].attrs["long_name"] == "weight on bit"
    for k in METRIC_INFO:
        np.testing.assert_array_equal(ds[k].values, res.metrics[k], err_msg=k)
        assert ds[k].attrs["units"] == METRIC_INFO[k][0]
    assert ds["mse"].attrs["units"] == "Pa" and ds["max_r"].attrs["units"] == "m"
    for k in FLAG_NAMES:
        assert ds[k].dtype == bool
        np.testing.assert_array_equal(ds[k].values, res.flags[k])
    np.testing.assert_array_equal(ds["result"].values, [[0, 0], [1, 0], [0, 0]])
    np.testing.assert_array_equal(ds["regime_code"].values, res.regime_code)
    assert ds["regime_code"].values[1, 0] == -1  # the failed point
    np.testing.assert_array_equal(ds["y_final"].values, res.y_final)
    assert list(ds["state"].values) == ["x", "y", "x_dot", "y_dot", "z", "z_dot", "phi", "phi_dot", "phi_rt"]
    np.testing.assert_array_equal(ds["peaks_phi_dot"].values, res.peaks["phi_dot"])
    assert ds["peaks_phi_dot"].dims == ("rpm", "wob", "peak")
    for v in PEAK_VARIABLES:
        np.testing.assert_array_equal(ds[f"troughs_{v}"].values, res.troughs[v], err_msg=v)
        np.testing.assert_array_equal(ds[f"trough_counts_{v}"].values, res.trough_counts[v], err_msg=v)
    assert ds["troughs_z"].dims == ("rpm", "wob", "trough") and ds["troughs_z"].attrs["units"] == "m"
    # Metadata: scalars as they are, the rest JSON.
    assert ds.attrs["mode"] == "reset" and ds.attrs["lane_efficiency"] == 0.75
    assert json.loads(ds.attrs["params"])["l_dp"] == 5000.0
    assert json.loads(ds.attrs["config"]) == {"t1": 6.0, "engine": "refill"}
    assert json.loads(ds.attrs["reverse"]) is False and json.loads(ds.attrs["axis"]) is None
    assert json.loads(ds.attrs["dims"]) == ["rpm", "wob"] and ds.attrs["jaxdrill_kind"] == "SweepResult"


def test_sweep_to_dataframe():
    df = _sweep_result().to_xarray()[["mse", "whirl"]].to_dataframe()
    assert list(df.index.names) == ["rpm", "wob"] and len(df) == 6
    assert df.loc[(40.0, 60e3), "mse"] == _sweep_result().metrics["mse"][1, 1]


def _trajectory(n=7):
    t = np.linspace(0.0, 0.06, n)
    ys = np.arange(n * 9, dtype=float).reshape(n, 9) / 3.0
    forces = {k: np.cos(t * (i + 1)) for i, k in enumerate(("F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop"))}
    return Trajectory(t=t, ys=ys, result=np.asarray(0), stats={"num_steps": np.asarray(12)}, contact="smooth", **forces)


def test_trajectory_round_trip(tmp_path):
    n = 7
    t = np.linspace(0.0, 0.06, n)
    ys = np.arange(n * 9, dtype=float).reshape(n, 9) / 3.0
    tr = _trajectory(n)
    path = tr.to_netcdf(tmp_path / "run.nc", p=jd.presets["normal"], meta={"preset": "normal", "t1": 0.06})
    with xr.open_dataset(path) as ds:
        ds.load()
    np.testing.assert_array_equal(ds["time"].values, t)
    assert ds["time"].attrs["units"] == "s" and ds["z"].dims == ("time",)
    np.testing.assert_array_equal(ds["z"].values, ys[:, 4])
    np.testing.assert_array_equal(ds["phi_dot"].values, ys[:, 7])
    np.testing.assert_array_equal(ds["T_ob"].values, np.asarray(tr.T_ob))
    np.testing.assert_allclose(ds["r"].values, np.hypot(ys[:, 0], ys[:, 1]))
    assert ds["T_ob"].attrs["units"] == "N m" and ds["phi_dot"].attrs["units"] == "rad/s"
    assert ds.attrs["result"] == 0 and ds.attrs["contact"] == "smooth" and ds.attrs["stats_num_steps"] == 12
    assert ds.attrs["preset"] == "normal" and ds.attrs["t1"] == 0.06
    assert json.loads(ds.attrs["params"])["wob"] == 44763.0
    # With the parameters, the surface quantities (docs/model.md section 8; k_t, k_a from
    # section 4's table for the defaults).
    np.testing.assert_allclose(ds["surface_torque"].values, 1769.6991 * (ys[:, 8] - ys[:, 6]), rtol=1e-6)
    np.testing.assert_allclose(ds["top_force"].values, 815040.07 * ys[:, 4], rtol=1e-6)
    np.testing.assert_allclose(ds["surface_wob"].values, np.asarray(tr.wob) - 815040.07 * ys[:, 4], rtol=1e-6)
    assert ds["surface_torque"].attrs["units"] == "N m" and ds["top_force"].attrs["units"] == "N"
    assert "surface_torque" not in tr.to_xarray()  # they need the DrillString


def test_batched_trajectory_is_refused():
    t = np.zeros((2, 3))
    tr = Trajectory(t=t, ys=np.zeros((2, 3, 9)), result=np.zeros(2, int), stats={}, contact="exact",
                    **{k: t for k in ("F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop")})
    with pytest.raises(ValueError, match="index the batch first"):
        tr.to_xarray()


def test_missing_xarray_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)  # `import xarray` now raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'jaxdrill\[xarray\]'"):
        _sweep_result().to_xarray()


def test_netcdf_into_a_missing_folder_is_one_line(tmp_path):
    """Checked before xarray and h5py are reached (their error runs to 60 lines): one line
    naming the folder; nothing is created."""
    target = tmp_path / "missing" / "map.nc"
    for write in (lambda: _sweep_result().to_netcdf(target),
                  lambda: _trajectory().to_netcdf(target, p=jd.presets["normal"])):
        with pytest.raises(FileNotFoundError) as e:
            write()
        msg = str(e.value)
        assert "\n" not in msg and f"folder {target.parent} does not exist" in msg, msg
        assert not target.parent.exists()


def test_netcdf_without_an_engine_says_how_to_install(monkeypatch, tmp_path):
    for name in ("h5netcdf", "h5py", "netCDF4"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError, match=r"h5netcdf and h5py \(or netCDF4\), none installed: pip install"):
        _sweep_result().to_netcdf(tmp_path / "map.nc")


def test_netcdf_write_failure_is_one_line(tmp_path, monkeypatch):
    def fail(self, path, **kwargs):
        raise OSError(5, "Unable to synchronously create file (unable to lock file)\nmany more lines")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", fail)
    with pytest.raises(OSError) as e:
        _sweep_result().to_netcdf(tmp_path / "map.nc")
    assert str(e.value).endswith(f"cannot write {tmp_path / 'map.nc'}: Unable to synchronously create file "
                                 "(unable to lock file)"), str(e.value)
