"""A `SweepResult` as an `xarray.Dataset` and a netCDF file (`SweepResult.to_xarray`,
`.to_netcdf`): one dimension per grid axis, units as attributes.

xarray and a netCDF engine are an optional extra (`pip install 'jaxdrill[xarray]'`),
imported only when an export is asked for. From a Dataset, pandas and CSV are one call
away:

```python
ds = res.to_xarray()                     # res = jd.sweep(...)
df = ds[["whirl_ratio", "mse"]].to_dataframe()   # one row per grid point, (rpm, wob) index
df.to_csv("map.csv")
```
"""

from __future__ import annotations

import numpy as np

from ..analysis.regime import FLAG_NAMES, METRIC_INFO, REGIME_NAMES
from ..model.params import FIELD_INFO
from ..solve.export import TRAJECTORY_UNITS, netcdf_attrs, require_xarray

__all__ = ["sweep_dataset"]


def sweep_dataset(res):
    """The Dataset of a `SweepResult`: one dimension and coordinate per grid axis (units
    and description from `FIELD_INFO`); variables: the four flags, every metric
    (units from `METRIC_INFO`), `regime_code` (CF `flag_values`/`flag_meanings` from
    `REGIME_NAMES`), `result`, `num_steps`, `y_final` (dimension `state`), the peaks
    `peaks_<variable>` (dimension `peak`) and `peak_counts_<variable>`, the troughs
    `troughs_<variable>` (dimension `trough`) and `trough_counts_<variable>`; the result's
    `meta` as attributes."""
    xr = require_xarray()

    dims = tuple(res.dims)
    coords = {}
    for d, v in res.coords.items():
        info = FIELD_INFO.get(d)
        attrs = {"units": info.unit, "long_name": info.description} if info else {}
        coords[d] = (d, np.asarray(v), attrs)
    names = res.layout.names
    for k, v in res.points.items():  # a point list: its fields as coordinates along "point"
        info = FIELD_INFO.get(k)
        coords[k] = ("point", v, {"units": info.unit, "long_name": info.description} if info else {})
    coords["state"] = ("state", np.array(names, dtype=str), {"long_name": "state variable of y_final"})
    data = {}
    for k in FLAG_NAMES:
        data[k] = xr.Variable(dims, np.asarray(res.flags[k], bool), {"long_name": k.replace("_", " ") + " flag"})
    for k, x in res.metrics.items():
        unit, desc = METRIC_INFO.get(k, ("", k))
        data[k] = xr.Variable(dims, np.asarray(x), {"units": unit, "long_name": desc})
    codes = sorted(REGIME_NAMES)
    data["regime_code"] = xr.Variable(dims, np.asarray(res.regime_code, np.int64), {
        "long_name": "regime: 1 bit-bounce + 2 stick-slip + 4 whirl; -1 failed or not computed",
        "flag_values": np.array(codes, np.int64),
        "flag_meanings": " ".join(REGIME_NAMES[c].replace(" + ", "_and_").replace("-", "_").replace(" ", "_")
                                  for c in codes)})
    data["result"] = xr.Variable(dims, np.asarray(res.result, np.int64),
                                 {"long_name": "solver result code (0 success; jaxdrill.solve.RESULTS)"})
    data["num_steps"] = xr.Variable(dims, np.asarray(res.num_steps, np.int64), {"long_name": "solver steps"})
    data["y_final"] = xr.Variable(dims + ("state",), np.asarray(res.y_final),
                                  {"long_name": "final state (SI: m, m/s, rad, rad/s)"})
    for k, x in res.peaks.items():
        unit = TRAJECTORY_UNITS.get(k, ("", ""))[0]
        data[f"peaks_{k}"] = xr.Variable(dims + ("peak",), np.asarray(x),
                                         {"units": unit, "long_name": f"local maxima of {k} in the window (NaN-padded)"})
    for k, x in res.peak_counts.items():
        data[f"peak_counts_{k}"] = xr.Variable(dims, np.asarray(x, np.int64), {"long_name": f"number of maxima of {k}"})
    for k, x in res.troughs.items():
        unit = TRAJECTORY_UNITS.get(k, ("", ""))[0]
        data[f"troughs_{k}"] = xr.Variable(dims + ("trough",), np.asarray(x),
                                           {"units": unit, "long_name": f"local minima of {k} in the window (NaN-padded)"})
    for k, x in res.trough_counts.items():
        data[f"trough_counts_{k}"] = xr.Variable(dims, np.asarray(x, np.int64),
                                                 {"long_name": f"number of minima of {k}"})
    attrs = dict(res.meta, jaxdrill_kind="SweepResult", dims=list(dims))
    return xr.Dataset(data, coords=coords, attrs=netcdf_attrs(attrs))
