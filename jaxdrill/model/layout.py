"""The state's layout: which entry of the state vector is which (docs/model.md sections 1,
9 and 10).

The solver integrates one flat vector `y`; only `StateLayout` knows what its entries are.
Every consumer (the vector field, the start states, kicks, records, the classifier, the
optimisers, trajectory and sweep files, the xarray export, the native engine) asks a
layout for an index or a block, never writes a literal index or uses a width as a type.

In order: the BHA and the table (`BHA_STATES`: x, y, ẋ, ẏ of the collars' centre; z, ż,
φ, φ̇ of the bit; φ_rt of the table), then the top drive's ω_td, e_I (section 9) and
Z-Torque's filtered torques T_f, S, then the distributed pipe's interior nodes
(section 10) as four blocks of N−1 entries each, top node first: angles `pipe_phi`
(rad), rates `pipe_phi_dot` (rad/s), axial displacements `pipe_u` (m) and velocities
`pipe_u_dot` (m/s). The lumped model of the paper is the first 9 entries alone, so its
layout (and every result of it) is unchanged by the blocks that follow.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, Mapping

import jax.numpy as jnp

__all__ = ["StateLayout", "BHA_STATES", "TOP_DRIVE_STATES", "ZTORQUE_STATES", "PIPE_BLOCKS", "DRIVES",
           "state_layout", "STATE_UNITS"]

BHA_STATES = ("x", "y", "x_dot", "y_dot", "z", "z_dot", "phi", "phi_dot", "phi_rt")
TOP_DRIVE_STATES = ("omega_td", "e_i")  # the two states a top drive adds, after φ_rt
ZTORQUE_STATES = ("torque_lp", "torque_slow")  # the Z-Torque filters' states, after e_i
PIPE_BLOCKS = ("pipe_phi", "pipe_phi_dot", "pipe_u", "pipe_u_dot")  # N−1 entries each, top first
DRIVES = (None, "pi", "ztorque")  # prescribed table speed, a PI top drive, Z-Torque

# name (or pipe block) -> unit, for files and exports.
STATE_UNITS = {"x": "m", "y": "m", "x_dot": "m/s", "y_dot": "m/s", "z": "m", "z_dot": "m/s", "phi": "rad",
               "phi_dot": "rad/s", "phi_rt": "rad", "omega_td": "rad/s", "e_i": "rad", "torque_lp": "N m",
               "torque_slow": "N m", "pipe_phi": "rad", "pipe_phi_dot": "rad/s", "pipe_u": "m", "pipe_u_dot": "m/s"}


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """The layout of one model's state: `drive` (None: the paper's prescribed table speed;
    "pi": a top drive under a PI speed loop; "ztorque": Z-Torque) and `pipe_segments` (0:
    the paper's lumped pipe; N ≥ 1: N segments, N−1 interior nodes). Hashable and static:
    a layout is part of a model's structure, never traced.

    Fixed entries are class attributes (`StateLayout.phi_dot` is 7 for every model); the
    drive's entries (`omega_td`, `e_i`, `torque_lp`, `torque_slow`) are properties that
    raise `ValueError` where the model has no such state; the pipe's blocks are slices
    (`pipe_phi`, ...; empty without interior nodes). `names` lists every entry, `size` is
    the state size, `index(name)` finds one entry.
    """

    drive: str | None = None
    pipe_segments: int = 0

    x: ClassVar[int] = 0
    y: ClassVar[int] = 1
    x_dot: ClassVar[int] = 2
    y_dot: ClassVar[int] = 3
    z: ClassVar[int] = 4
    z_dot: ClassVar[int] = 5
    phi: ClassVar[int] = 6
    phi_dot: ClassVar[int] = 7
    phi_rt: ClassVar[int] = 8
    lateral: ClassVar[slice] = slice(0, 4)  # x, y, ẋ, ẏ

    def __post_init__(self):
        if self.drive not in DRIVES:
            raise ValueError(f"StateLayout `drive` must be one of {DRIVES}, got {self.drive!r}.")
        n = self.pipe_segments
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"StateLayout `pipe_segments` must be an int >= 0, got {n!r}.")

    # -- the drive's entries ------------------------------------------------------------

    @property
    def drive_names(self) -> tuple[str, ...]:
        """The names of the states the table's drive adds after φ_rt (none at a prescribed speed)."""
        if self.drive is None:
            return ()
        return TOP_DRIVE_STATES + (ZTORQUE_STATES if self.drive == "ztorque" else ())

    @property
    def has_top_drive(self) -> bool:
        return self.drive is not None

    def _drive_entry(self, name: str) -> int:
        names = self.drive_names
        if name not in names:
            what = "no top drive (prescribed table speed)" if self.drive is None else f"drive {self.drive!r}"
            raise ValueError(f"this model has {what}: no state {name!r}.")
        return len(BHA_STATES) + names.index(name)

    omega_td = property(lambda s: s._drive_entry("omega_td"), doc="ω_td, the top-drive speed (rad/s).")
    e_i = property(lambda s: s._drive_entry("e_i"), doc="e_I, the speed error's integral (rad).")
    torque_lp = property(lambda s: s._drive_entry("torque_lp"), doc="Z-Torque's low-passed pipe torque (N m).")
    torque_slow = property(lambda s: s._drive_entry("torque_slow"), doc="Z-Torque's slow torque part (N m).")

    # -- the pipe's blocks --------------------------------------------------------------

    @property
    def pipe_nodes(self) -> int:
        """The pipe's interior nodes, N − 1 (0 for the lumped pipe and for N = 1)."""
        return max(self.pipe_segments - 1, 0)

    @property
    def _pipe_start(self) -> int:
        return len(BHA_STATES) + len(self.drive_names)

    def block(self, name: str) -> slice:
        """The slice of the pipe block `name` (a `PIPE_BLOCKS` entry), top node first."""
        if name not in PIPE_BLOCKS:
            raise ValueError(f"{name!r} is not a pipe block; blocks: {PIPE_BLOCKS}.")
        a = self._pipe_start + PIPE_BLOCKS.index(name) * self.pipe_nodes
        return slice(a, a + self.pipe_nodes)

    pipe_phi = property(lambda s: s.block("pipe_phi"), doc="Interior nodes' angles φ_i (rad), top first.")
    pipe_phi_dot = property(lambda s: s.block("pipe_phi_dot"), doc="Interior nodes' rates φ̇_i (rad/s).")
    pipe_u = property(lambda s: s.block("pipe_u"), doc="Interior nodes' axial displacements u_i (m).")
    pipe_u_dot = property(lambda s: s.block("pipe_u_dot"), doc="Interior nodes' axial velocities u̇_i (m/s).")

    # -- the whole state ----------------------------------------------------------------

    @property
    def size(self) -> int:
        """The number of states."""
        return self._pipe_start + len(PIPE_BLOCKS) * self.pipe_nodes

    @property
    def names(self) -> tuple[str, ...]:
        """Every entry's name, in order; a pipe node's entries are `pipe_phi_1` ... (node 1
        at the top)."""
        pipe = tuple(f"{b}_{i}" for b in PIPE_BLOCKS for i in range(1, self.pipe_nodes + 1))
        return BHA_STATES + self.drive_names + pipe

    def index(self, name: str) -> int:
        """The entry of the state called `name` (a `names` entry)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"no state {name!r} in this model; its states: {', '.join(self.names)}.") from None

    def pack(self, parts: Mapping, like=None):
        """The state vector from its named parts: every `BHA_STATES` and drive name, and each
        pipe block (an array of N−1 rows) where there are interior nodes. Entries broadcast
        to a common shape (one run, or lanes along further axes: the state is axis 0).
        `like` (optional) gives that shape where every part is a scalar."""
        need = BHA_STATES + self.drive_names + (PIPE_BLOCKS if self.pipe_nodes else ())
        missing = [n for n in need if n not in parts]
        extra = sorted(set(parts) - set(need))
        if missing or extra:
            raise ValueError(f"StateLayout.pack: missing {missing}, unexpected {extra} (layout {self}).")
        rows = [jnp.asarray(parts[n]) for n in BHA_STATES + self.drive_names]
        shape = jnp.broadcast_shapes(*(r.shape for r in rows), *(() if like is None else (jnp.shape(like),)))
        fixed = jnp.stack([jnp.broadcast_to(r, shape) for r in rows])
        if not self.pipe_nodes:
            return fixed
        blocks = [jnp.broadcast_to(jnp.asarray(parts[b]), (self.pipe_nodes,) + shape) for b in PIPE_BLOCKS]
        return jnp.concatenate([fixed, *blocks], axis=0)

    def to_dict(self) -> dict:
        """`{"drive": ..., "pipe_segments": ...}`, what files store beside `names`."""
        return {"drive": self.drive, "pipe_segments": self.pipe_segments}

    @classmethod
    def from_dict(cls, d: Mapping) -> "StateLayout":
        return cls(drive=d.get("drive"), pipe_segments=int(d.get("pipe_segments", 0)))

    @classmethod
    def from_names(cls, names, spec: Mapping | None = None) -> "StateLayout":
        """The layout whose `names` are `names` (as a file stores them). `spec` (the file's
        `to_dict`, where it has one) tells N = 0 from N = 1, which have the same names; a
        `ValueError` if the two disagree or the names fit no layout."""
        names = tuple(names)
        if spec is not None:
            lay = cls.from_dict(spec)
        else:
            drive = "ztorque" if "torque_lp" in names else ("pi" if "omega_td" in names else None)
            nodes = sum(1 for n in names if n.startswith("pipe_phi_") and not n.startswith("pipe_phi_dot_"))
            lay = cls(drive=drive, pipe_segments=nodes + 1 if nodes else 0)
        if lay.names != names:
            raise ValueError(f"state names {names[:12]}{'...' if len(names) > 12 else ''} do not match the layout "
                             f"{lay} ({lay.size} states).")
        return lay


def state_layout(p) -> StateLayout:
    """The layout of the state of the model of `p` (a `DrillString`): its table drive
    (`p.top_drive`'s law, or None) and its pipe (`p.pipe_segments`)."""
    td = p.top_drive
    return StateLayout(drive=None if td is None else td.law, pipe_segments=p.pipe_segments)
