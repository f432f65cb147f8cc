"""Runs as `xarray.Dataset`s and netCDF files (`Trajectory.to_xarray`, `.to_netcdf`), with
units as attributes, and the netCDF helpers that sweeps' export (`jaxdrill.sweeps.export`)
shares.

xarray and a netCDF engine (h5netcdf) are an optional extra, `pip install 'jaxdrill[xarray]'`,
imported only when an export is asked for. Attributes follow netCDF's rules: strings and
numbers are kept, everything else (dicts, lists, booleans, None) is JSON-encoded, so
`json.loads(ds.attrs["params"])` gives the base parameters back.

From a Dataset, pandas and CSV are one call away:

```python
ds = tr.to_xarray(p)                     # tr = jd.simulate(p, ...)
df = ds[["z", "phi_dot"]].to_dataframe()  # one row per save time
df.to_csv("run.csv")
```
"""

from __future__ import annotations

import errno
import json
import math
import pathlib

import numpy as np

from ..files import check_folder, json_default

__all__ = [
    "SURFACE_UNITS",
    "TRAJECTORY_UNITS",
    "netcdf_attrs",
    "require_xarray",
    "trajectory_dataset",
    "write_netcdf",
]

INSTALL_HINT = "pip install 'jaxdrill[xarray]'"

# variable -> (unit, description) of a Trajectory's named arrays.
TRAJECTORY_UNITS = {
    "x": ("m", "lateral displacement x of the collars' centre"),
    "y": ("m", "lateral displacement y of the collars' centre"),
    "x_dot": ("m/s", "lateral velocity dx/dt"),
    "y_dot": ("m/s", "lateral velocity dy/dt"),
    "z": ("m", "bit axial displacement (positive downward)"),
    "z_dot": ("m/s", "bit axial velocity"),
    "phi": ("rad", "bit rotation"),
    "phi_dot": ("rad/s", "bit rotary speed"),
    "phi_rt": ("rad", "rotary-table angle"),
    "r": ("m", "radial displacement of the collars"),
    "theta": ("rad", "whirl angle (unwrapped)"),
    "r_dot": ("m/s", "radial velocity"),
    "theta_dot": ("rad/s", "whirl speed"),
    "F_ob": ("N", "bit-rock axial force"),
    "T_ob": ("N m", "bit torque"),
    "F_cr": ("N", "wall contact force, radial"),
    "F_ct": ("N", "wall contact force, tangential"),
    "p_b": ("m", "bit penetration z - s_o sin(n_b phi)"),
    "omega": ("rad/s", "rotary-table speed"),
    "wob": ("N", "weight on bit"),
    "rop": ("m/s", "rate of penetration (eq. 9)"),
}
# ... and of a run with a top drive (docs/model.md section 9).
TOP_DRIVE_UNITS = {
    "omega_td": ("rad/s", "top-drive speed"),
    "e_i": ("rad", "integral of the speed controller's error"),
    "motor_torque": ("N m", "top-drive motor torque"),
}
ZTORQUE_UNITS = {
    "torque_lp": ("N m", "Z-Torque: low-passed pipe torque"),
    "torque_slow": ("N m", "Z-Torque: slow part of the pipe torque"),
}
# ... and the distributed pipe's interior nodes (docs/model.md section 10): (depth, time).
PIPE_UNITS = {
    "pipe_phi": ("rad", "drill-pipe node rotation"),
    "pipe_phi_dot": ("rad/s", "drill-pipe node rotary speed"),
    "pipe_u": ("m", "drill-pipe node axial displacement (positive downward)"),
    "pipe_u_dot": ("m/s", "drill-pipe node axial velocity"),
}

# method -> (unit, description) of the surface quantities (need the run's DrillString).
SURFACE_UNITS = {
    "surface_torque": ("N m", "surface torque: k_t (phi_rt - phi), the top segment's with a distributed pipe, "
                              "or the motor torque with a top drive"),
    "top_force": ("N", "axial force at the top of the drill pipe k_a z, or the top segment's (hook load less the "
                       "pipe's weight)"),
    "surface_wob": ("N", "weight on bit read at the surface W_ob - k_a z"),
}


def require_xarray():
    """The `xarray` module, or an `ImportError` saying how to install it."""
    try:
        import xarray
    except ImportError:
        raise ImportError(f"exporting to xarray/netCDF needs xarray: {INSTALL_HINT}") from None
    return xarray


def _attr(v):
    if isinstance(v, str):
        return v
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
        return v if math.isfinite(float(v)) else json.dumps(None if math.isnan(float(v)) else str(v))
    return json.dumps(v, default=json_default)


def netcdf_attrs(meta: dict) -> dict:
    """`meta` as netCDF attributes: strings and finite numbers as they are, everything else
    JSON-encoded."""
    return {str(k): _attr(v) for k, v in meta.items()}


def trajectory_dataset(traj, params=None, meta: dict | None = None):
    """The Dataset of one (unbatched) `Trajectory`: dimension and coordinate `time` (s),
    one variable per named array with `units` and `long_name` (with `params`, also the
    surface quantities of `SURFACE_UNITS`); attributes: the result code and message, the
    contact law, the step counts, `params` (JSON, if given) and `meta`."""
    xr = require_xarray()
    t = np.asarray(traj.t)
    if t.ndim != 1:
        raise ValueError(f"to_xarray needs one trajectory (1-D `t`), got `t` of shape {t.shape}; index the batch first.")
    data = {}
    for name, (unit, desc) in TRAJECTORY_UNITS.items():
        data[name] = xr.Variable(("time",), np.asarray(getattr(traj, name)), {"units": unit, "long_name": desc})
    lay = traj.layout
    if lay.has_top_drive:
        units = TOP_DRIVE_UNITS | (ZTORQUE_UNITS if lay.drive == "ztorque" else {})
        for name, (unit, desc) in units.items():
            data[name] = xr.Variable(("time",), np.asarray(getattr(traj, name)), {"units": unit, "long_name": desc})
    coords = {"time": ("time", t, {"units": "s", "long_name": "time"})}
    if lay.pipe_nodes:
        for name, (unit, desc) in PIPE_UNITS.items():
            data[name] = xr.Variable(("depth", "time"), np.asarray(getattr(traj, name)), {"units": unit, "long_name": desc})
        depth = np.arange(1, lay.pipe_nodes + 1) / lay.pipe_segments  # × l_dp where the parameters are known
        if params is not None:
            depth = traj.node_depths(params)
        coords["depth"] = ("depth", depth, {"units": "m" if params is not None else "1 (of l_dp)",
                                            "long_name": "depth of the drill-pipe node below the table"})
    if params is not None:
        for name, (unit, desc) in SURFACE_UNITS.items():
            data[name] = xr.Variable(("time",), np.asarray(getattr(traj, name)(params)),
                                     {"units": unit, "long_name": desc})
    attrs = {"jaxdrill_kind": "Trajectory", "result": int(np.asarray(traj.result)), "message": traj.message,
             "contact": traj.contact}
    attrs.update({f"stats_{k}": int(np.asarray(v)) for k, v in traj.stats.items() if np.ndim(v) == 0})
    if params is not None:
        attrs["params"] = params.to_dict()
    attrs.update(meta or {})
    return xr.Dataset(data, coords=coords, attrs=netcdf_attrs(attrs))


def write_netcdf(ds, path, **kwargs):
    """`ds.to_netcdf(path)` with the h5netcdf engine where it is installed (else netCDF4).
    Checked first, each a one-line error naming the path: no netCDF engine installed
    (`ImportError` saying what to install), `path` a directory (`IsADirectoryError`), its
    folder missing (`FileNotFoundError` naming the folder; it is never created); a failed
    write raises `OSError` naming the path and the first line of the cause. Returns the path."""
    path = pathlib.Path(path)
    if "engine" not in kwargs:
        kwargs["engine"] = _netcdf_engine()
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory; name a .nc file", str(path))
    check_folder(path)
    try:
        ds.to_netcdf(path, **kwargs)
    except OSError as e:  # h5py's and netCDF4's messages run to many lines
        cause = (e.strerror or str(e) or type(e).__name__).strip().splitlines()[0]
        raise OSError(e.errno, f"cannot write {path}: {cause}") from None
    return path


def _netcdf_engine() -> str:
    """"h5netcdf" where h5netcdf and h5py import, else "netcdf4"; `ImportError` saying what
    to install where neither does."""
    try:
        import h5netcdf  # noqa: F401
        import h5py  # noqa: F401  (h5netcdf's HDF5 backend)

        return "h5netcdf"
    except ImportError:
        pass
    try:
        import netCDF4  # noqa: F401
    except ImportError:
        raise ImportError(f"writing netCDF needs h5netcdf and h5py (or netCDF4), none installed: {INSTALL_HINT}") from None
    return "netcdf4"
