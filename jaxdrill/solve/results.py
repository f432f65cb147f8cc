"""What a solve returns: result codes (`RESULTS`) and the `Trajectory` of a run."""

from __future__ import annotations

import dataclasses
import enum
import errno
import json
import pathlib
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..files import json_default, read_npz
from ..model.coefficients import derive
from ..model.params import DrillString
from ..model.layout import PIPE_BLOCKS, StateLayout
from ..model.vector_field import STATE_NAMES
from .export import trajectory_dataset, write_netcdf

__all__ = ["RESULTS", "RESULT_MESSAGES", "SimulationError", "Trajectory", "TIME_FIELDS"]


class RESULTS(enum.IntEnum):
    """Outcome of one solve. Stored as plain integers (so they vmap, and sweeps save them
    in `.npz` files); `RESULTS(code).message` says what happened."""

    NOT_COMPUTED = -1  # a point left to another part of a multi-process sweep
    SUCCESS = 0
    MAX_STEPS = 1
    NONFINITE = 2
    SOLVER_FAILED = 3
    INVALID_PARAMS = 4

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    RESULTS.NOT_COMPUTED: "not computed (left to another part of the sweep)",
    RESULTS.SUCCESS: "success",
    RESULTS.MAX_STEPS: "the solver hit `max_steps` before t1 (raise max_steps, loosen rtol/atol, or shorten t1)",
    RESULTS.NONFINITE: "the state became non-finite (NaN or inf)",
    RESULTS.SOLVER_FAILED: "the solver failed (step size collapsed or another diffrax error)",
    RESULTS.INVALID_PARAMS: "invalid parameter values (see DrillString's checks); the point was not solved",
}
# code -> message, for the codes a solve can return (0-4).
RESULT_MESSAGES = {int(k): v for k, v in _MESSAGES.items() if k >= 0}
"""Result code (0-4, `RESULTS`) -> what it means, for the codes a solve can return."""


def describe(codes) -> str:
    """The messages of the distinct result codes in `codes`, joined by '; '."""
    uniq = np.unique(np.asarray(codes))
    return "; ".join(_MESSAGES.get(int(k), f"unknown code {int(k)}") for k in uniq)


class SimulationError(RuntimeError):
    """Raised by `simulate(..., throw=True)` when the solve does not succeed."""


# Fields of a `Trajectory` indexed by save time (first axis after any batch axes).
TIME_FIELDS = ("t", "ys", "F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop", "motor_torque")


class Trajectory(eqx.Module):
    """A simulated run at its save times `t` (s).

    States (`ys`, (..., n_save, n_state), its entries as `layout`, the model's
    `StateLayout`, says): `x, y` (m), `x_dot, y_dot` (m/s), `z` (m), `z_dot` (m/s), `phi`
    (rad), `phi_dot` (rad/s), `phi_rt` (rad); with a top drive (docs/model.md section 9)
    also `omega_td` (rad/s) and `e_i` (rad), and with Z-Torque `torque_lp`, `torque_slow`
    (N m); with a distributed pipe (section 10) its interior nodes, top first, as
    (..., N−1, n_save) arrays: `pipe_phi` (rad), `pipe_phi_dot` (rad/s), `pipe_u` (m),
    `pipe_u_dot` (m/s). Derived: `r` (m), `theta` (rad), `r_dot` (m/s),
    `theta_dot` (rad/s). Forces: `F_ob` (N), `T_ob` (N m), `F_cr`, `F_ct` (N); `p_b` (m),
    the bit's penetration; `motor_torque` (N m), the torque the table delivers (the
    saturated PI torque of a top drive; at a prescribed speed the pipe spring's).
    Operating inputs at `t`: `omega` (rad/s; the set-point with a top drive), `wob` (N),
    `rop` (m/s). `result` is the integer result code (`RESULTS`); `stats` holds the
    solver's step counts. Surface quantities, given the run's `DrillString` `p`:
    `surface_torque(p)` (N m), `top_force(p)` and `surface_wob(p)` (N).
    """

    t: Any
    ys: Any
    F_ob: Any
    T_ob: Any
    F_cr: Any
    F_ct: Any
    p_b: Any
    omega: Any
    wob: Any
    rop: Any
    result: Any
    stats: dict
    motor_torque: Any = None
    contact: str = eqx.field(static=True, default="exact")
    layout: StateLayout = eqx.field(static=True, default=StateLayout())

    def __check_init__(self):
        width = np.shape(self.ys)[-1]
        if width != self.layout.size:
            raise ValueError(f"Trajectory: `ys` has {width} states, its layout {self.layout} has {self.layout.size}.")

    def state(self, name: str):
        """The saved state called `name` (a `layout.names` entry), (..., n_save)."""
        return self.ys[..., self.layout.index(name)]

    def _col(self, i):
        return self.ys[..., i]

    x = property(lambda s: s._col(s.layout.x))
    y = property(lambda s: s._col(s.layout.y))
    x_dot = property(lambda s: s._col(s.layout.x_dot))
    y_dot = property(lambda s: s._col(s.layout.y_dot))
    z = property(lambda s: s._col(s.layout.z))
    z_dot = property(lambda s: s._col(s.layout.z_dot))
    phi = property(lambda s: s._col(s.layout.phi))
    phi_dot = property(lambda s: s._col(s.layout.phi_dot))
    phi_rt = property(lambda s: s._col(s.layout.phi_rt))

    @property
    def has_top_drive(self) -> bool:
        """Whether the run had a top drive rather than a prescribed speed."""
        return self.layout.has_top_drive

    def _drive(self, name: str, absent):
        return self._col(self.layout.index(name)) if name in self.layout.drive_names else absent

    @property
    def omega_td(self):
        """Top-drive speed ω_td (rad/s); at a prescribed speed, the table's Ω(t)."""
        return self._drive("omega_td", self.omega)

    @property
    def e_i(self):
        """The speed controller's error integral e_I (rad); NaN at a prescribed speed."""
        return self._drive("e_i", jnp.full_like(self.t, jnp.nan))

    @property
    def torque_lp(self):
        """Z-Torque's low-passed pipe torque T_f (N m); NaN for other drives."""
        return self._drive("torque_lp", jnp.full_like(self.t, jnp.nan))

    @property
    def torque_slow(self):
        """Z-Torque's slow part S of the torque (N m); NaN for other drives."""
        return self._drive("torque_slow", jnp.full_like(self.t, jnp.nan))

    # -- the distributed pipe's nodes (docs/model.md section 10) --------------------------

    def pipe_block(self, name: str):
        """The pipe block `name` (`PIPE_BLOCKS`: pipe_phi, pipe_phi_dot, pipe_u, pipe_u_dot)
        at the interior nodes, top first, as (..., N−1, n_save) (N−1 = 0 rows for the
        lumped pipe)."""
        return jnp.moveaxis(self.ys[..., self.layout.block(name)], -1, -2)

    pipe_phi = property(lambda s: s.pipe_block("pipe_phi"), doc="Interior nodes' angles (rad), (..., N−1, n_save).")
    pipe_phi_dot = property(lambda s: s.pipe_block("pipe_phi_dot"),
                            doc="Interior nodes' rotation speeds (rad/s), (..., N−1, n_save), top first.")
    pipe_u = property(lambda s: s.pipe_block("pipe_u"),
                      doc="Interior nodes' axial displacements (m, down positive), (..., N−1, n_save).")
    pipe_u_dot = property(lambda s: s.pipe_block("pipe_u_dot"), doc="Interior nodes' axial velocities (m/s).")

    def node_depths(self, p) -> np.ndarray:
        """Depths (m) of the pipe's interior nodes below the table, top first, (N−1,):
        i l_dp/N for the run's `DrillString` `p`."""
        n = self.layout.pipe_segments
        return np.arange(1, self.layout.pipe_nodes + 1) * float(np.asarray(p.l_dp)) / max(n, 1)

    @property
    def r(self):
        return jnp.hypot(self.x, self.y)

    @property
    def theta(self):
        """Whirl angle θ = atan2(y, x) (rad), unwrapped along time."""
        return jnp.unwrap(jnp.arctan2(self.y, self.x), axis=-1)

    @property
    def r_dot(self):
        r = self.r
        return jnp.where(r > 0, (self.x * self.x_dot + self.y * self.y_dot) / jnp.where(r > 0, r, 1.0), 0.0)

    @property
    def theta_dot(self):
        r2 = self.x**2 + self.y**2
        return jnp.where(r2 > 0, (self.x * self.y_dot - self.y * self.x_dot) / jnp.where(r2 > 0, r2, 1.0), 0.0)

    # -- surface quantities (docs/model.md section 8) ----------------------------------

    def surface_torque(self, p) -> Any:
        """Surface torque (N m) at the save times, what the driller reads: at a prescribed
        speed T_s = k_t (φ_rt − φ), the torque of the drill-pipe spring of eq. 4 (k_t of
        eq. 18), which the rotary table delivers (the pipe's inertia is lumped into J at
        the bit, so the spring carries the same torque at both ends; φ_rt is a state, so
        this holds under schedules too); with a top drive the motor torque T_m (section 9),
        which differs from the spring's by J_td ω̇_td; with a distributed pipe (section 10)
        the top segment's torque k_t,e (φ_rt − φ_1) at a prescribed speed. `p`: the
        `DrillString` the run was simulated with."""
        if isinstance(p, DrillString) and (p.top_drive is not None or p.pipe_segments):
            return self.motor_torque
        return _per_lane(_coeffs(p).k_t) * (self.phi_rt - self.phi)

    def top_force(self, p) -> Any:
        """Axial force at the top of the drill pipe F_top = k_a z (N, tension positive), at
        the save times: the force of the pipe spring of eq. 3 (k_a of eq. 17) on its top
        support, i.e. the hook load less its constant part (the pipe's own buoyed weight,
        which the model does not include). Off the rock the pipe carries the whole W_ob
        statically (F_top = W_ob); on the rock, W_ob − F_ob. The damping c_a ż of eq. 3 is
        taken to act on the bit (the model does not place the damper; at the defaults
        c_a ż stays below about 0.1 kN while k_a z swings by about 4 kN). `p`: the run's
        `DrillString`. docs/model.md section 8. With a distributed pipe (section 10) the
        top segment's force k_a,e u_1 (u_1 the first node's displacement, z for N = 1)."""
        c = _coeffs(p)
        if c.pipe is None:
            return _per_lane(c.k_a) * self.z
        top = self.z if self.layout.pipe_nodes == 0 else self.pipe_u[..., 0, :]
        return _per_lane(c.pipe.k_a_seg) * top

    def surface_wob(self, p) -> Any:
        """Weight on bit as read at the surface, W_ob(t) − k_a z = W_ob − `top_force` (N):
        the applied weight less what the hook holds. By eq. 3 it equals
        F_ob + m_a z̈ + c_a ż, so it matches the bit force F_ob only in steady drilling.
        `p`: the run's `DrillString`."""
        return self.wob - self.top_force(p)

    @property
    def y_final(self):
        """The last saved state (n_state,) in `layout`'s order, e.g. to continue a run."""
        return self.ys[..., -1, :]

    @property
    def success(self) -> bool:
        return bool(np.all(np.asarray(self.result) == RESULTS.SUCCESS))

    @property
    def message(self) -> str:
        return describe(self.result)

    def take(self, index) -> "Trajectory":
        """The trajectory at the save times `index` (integer indices, a slice or a boolean
        mask over `t`), e.g. a classification window; result, stats and contact kept."""
        if not isinstance(index, slice):
            index = np.asarray(index)
            if index.dtype == bool:
                index = np.flatnonzero(index)
        return dataclasses.replace(self, **{k: getattr(self, k)[index] for k in TIME_FIELDS
                                            if getattr(self, k) is not None})

    def to_dict(self) -> dict[str, np.ndarray]:
        """Every named array as numpy (for saving with `np.savez`): the BHA's, table's and
        drive's states by name, the pipe's blocks as (N−1, n_save) arrays (where it has
        interior nodes), derived kinematics, forces, inputs, result."""
        lay = self.layout
        names = ["t", *STATE_NAMES, *lay.drive_names, *(PIPE_BLOCKS if lay.pipe_nodes else ()),
                 "r", "theta", "r_dot", "theta_dot", "F_ob", "T_ob", "F_cr", "F_ct", "p_b",
                 "omega", "wob", "rop", *(("motor_torque",) if self.motor_torque is not None else ()), "result"]
        return {n: np.asarray(getattr(self, n)) for n in names}

    # -- export and files ------------------------------------------------------------

    def to_xarray(self, p=None, meta: dict | None = None):
        """This (unbatched) run as an `xarray.Dataset`: dimension and coordinate `time` (s),
        one variable per named array (states, derived r/θ, forces, inputs; with `p`, also
        `surface_torque`, `top_force`, `surface_wob`) with `units` and `long_name`
        attributes; attributes: result code and message, contact law, step
        counts, the parameters of `p` (a `DrillString`, JSON-encoded) and `meta`. Needs
        `pip install 'jaxdrill[xarray]'`. `ds.to_dataframe()` gives a pandas table
        indexed by time (then `.to_csv(path)`)."""
        return trajectory_dataset(self, p, meta)

    def to_netcdf(self, path, p=None, meta: dict | None = None, **kwargs):
        """Write `to_xarray(p, meta)` to the netCDF file `path` (h5netcdf engine); read it
        back with `xarray.open_dataset(path)`. Returns the path."""
        return write_netcdf(self.to_xarray(p, meta), path, **kwargs)

    def save(self, path, meta: dict | None = None):
        """Write the named arrays of `to_dict` and JSON metadata (key `metadata`: `meta` plus
        the contact law and step counts) to the `.npz` file `path`, the format of
        `jaxdrill simulate --save`. A failure raises `OSError` naming the path."""
        path = pathlib.Path(path)
        head = {"kind": "jaxdrill.Trajectory", "contact": self.contact, "layout": self.layout.to_dict(),
                "states": list(self.layout.names),
                "stats": {k: np.asarray(v).tolist() for k, v in self.stats.items()}}
        doc = json.dumps(dict(head, **(meta or {})), ensure_ascii=False, default=json_default)
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "is a directory; name a .npz file", str(path))
        try:
            np.savez(path, metadata=np.array(doc), **self.to_dict())
        except OSError as e:
            raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from None
        return path

    @classmethod
    def load(cls, path) -> Trajectory:
        """Read a file written by `save` (or `jaxdrill simulate --save`). A missing file
        raises `FileNotFoundError`; a truncated or corrupt file, or one of another kind,
        `ValueError` naming the path and saying what it is."""
        path = pathlib.Path(path)
        arrays = read_npz(path, "jaxdrill trajectory file")  # missing, not an .npz, truncated: one line
        if "__meta__" in arrays:
            raise ValueError(f"{path} is a sweep file (`jaxdrill sweep --out`, `SweepResult.save`), not a trajectory; "
                             "read it with `jaxdrill.SweepResult.load`.")
        names = ["t", *STATE_NAMES, *TIME_FIELDS[2:-1], "result"]  # motor_torque: absent from older files
        missing = [n for n in names if n not in arrays]
        if missing:
            raise ValueError(f"{path} is not a jaxdrill trajectory file (missing {', '.join(missing)}).")
        try:
            meta = json.loads(str(arrays["metadata"])) if "metadata" in arrays else {}
        except ValueError:
            raise ValueError(f"{path} is not a readable jaxdrill trajectory file: its metadata is not JSON.") from None
        if meta.get("kind") != "jaxdrill.Trajectory" or "contact" not in meta or "stats" not in meta:
            raise ValueError(f"{path} is not a jaxdrill trajectory file of this version (its metadata lacks the kind, "
                             "contact law or step counts that `Trajectory.save` writes).")
        stats = {k: np.asarray(v) for k, v in meta["stats"].items()}
        lay = _file_layout(meta, arrays, path)
        cols = [arrays[n][..., None] for n in (*STATE_NAMES, *lay.drive_names)]
        cols += [np.moveaxis(arrays[b], -2, -1) for b in (PIPE_BLOCKS if lay.pipe_nodes else ())]
        return cls(ys=np.concatenate(cols, axis=-1), stats=stats, contact=meta["contact"], layout=lay,
                   motor_torque=arrays.get("motor_torque"), **{n: arrays[n] for n in ("t", *TIME_FIELDS[2:-1], "result")})


def _file_layout(meta: dict, arrays, path) -> StateLayout:
    """The state layout a trajectory file was written with: its metadata's `layout` (and
    `states`), or, in files written before layouts were stored, the drive states it holds."""
    if "layout" in meta:
        try:
            lay = StateLayout.from_dict(meta["layout"])
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: its state layout {meta['layout']!r} is not readable ({e}).") from None
        if "states" in meta and tuple(meta["states"]) != lay.names:
            raise ValueError(f"{path}: its state names disagree with its layout {lay}.")
    else:
        drive = "ztorque" if "torque_lp" in arrays else ("pi" if "omega_td" in arrays else None)
        lay = StateLayout(drive=drive)
    missing = [n for n in (*lay.drive_names, *(PIPE_BLOCKS if lay.pipe_nodes else ())) if n not in arrays]
    if missing:
        raise ValueError(f"{path} is not a complete jaxdrill trajectory file (missing {', '.join(missing)}).")
    return lay


def _coeffs(p):
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be the jaxdrill.DrillString of the run, got {type(p).__name__}.")
    return derive(p)


def _per_lane(k):
    """A coefficient of a (possibly batched) DrillString, broadcast over the time axis."""
    return jnp.expand_dims(jnp.asarray(k), -1)

