"""Planning a sweep: the grid's values checked once, the points of the Cartesian product
as batched `DrillString`s, and their division into chunks (reset: runs of flat indices;
continue: segments of walks along one axis)."""

from __future__ import annotations

import hashlib
import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ..model.layout import StateLayout
from ..model.params import FIELD_INFO, DrillString, PlausibilityWarning, warn_implausible
from ..model.top_drive import TOP_DRIVE_INFO
from ..files import json_default

__all__ = ["INDEX_AXES", "check_grid", "check_point_starts", "batched_params", "plan_chunks", "fingerprint", "default_lanes", "default_chunk_size",
           "pad_lanes", "point_grid", "first_point", "grid_values"]


# Grid axes that index points without setting a DrillString field: several starts per
# operating point (`basin_stability`), and the points of a point list (`sweep(points=...)`,
# whose values ride in `p` as (n_points,) fields).
INDEX_AXES = ("sample", "point")


def point_grid(p: DrillString, grid, points):
    """`(p, grid)` of a sweep: `grid` as given, or for a point list `points` (field -> equal
    -length 1-D values: any design, Monte Carlo, Latin hypercube, a list of cases) `p` with
    those fields as (n,) arrays (validated as a `DrillString`) and the grid {"point": 0..n−1}."""
    if points is None:
        if grid is None:
            raise ValueError("`sweep` needs a `grid` (field -> values, their Cartesian product) or `points` "
                             "(field -> equal-length values, one point each).")
        return p, grid
    if grid is not None:
        raise ValueError("Give `grid` or `points`, not both.")
    if not isinstance(points, dict) or not points:
        raise ValueError(f"`points` must be a non-empty dict field -> 1-D values, got {points!r}.")
    arrays = {}
    for name, vals in points.items():
        if name not in FIELD_INFO:
            raise ValueError(f"`points` key {name!r} is not a DrillString field; known: {sorted(p.field_names())}.")
        if name in TOP_DRIVE_INFO and p.top_drive is None:
            raise ValueError(f"`points` key {name!r} is a field of the top drive, but `p` has none.")
        a = np.asarray(vals, dtype=np.float64)
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"`points[{name!r}]` must be a non-empty 1-D array, got shape {a.shape}.")
        arrays[name] = a
    sizes = {n: a.size for n, a in arrays.items()}
    if len(set(sizes.values())) > 1:
        raise ValueError(f"`points` arrays must have equal lengths (one value per point), got {sizes}.")
    try:
        q = p.replace(**arrays)
    except ValueError as e:
        raise ValueError(f"`points` contains an invalid point: {e}") from None
    return q, {"point": np.arange(next(iter(sizes.values())), dtype=np.float64)}


def first_point(p: DrillString) -> DrillString:
    """`p` with every (n,) field (a point list's) at its first value: one scalar point."""
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a).reshape(-1)[0] if jnp.ndim(a) == 1 else a, p)


def check_grid(p: DrillString, grid) -> dict[str, np.ndarray]:
    """`grid` as field -> float64 1-D arrays, every value validated (the clear error comes
    before anything is computed)."""
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"`grid` must be a non-empty dict field -> 1-D values, got {grid!r}.")
    batched = [n for n in p.field_names() if np.ndim(p.get(n)) != 0]
    if batched and "point" not in grid:
        raise ValueError(f"`p` has array fields {batched}: give them as `points={{...}}` (a point list) or as grid axes.")
    out = {}
    for name, vals in grid.items():
        if name in INDEX_AXES:
            v = np.asarray(vals, dtype=np.float64)
            if v.ndim != 1 or v.size == 0 or np.any(v != np.round(v)) or np.any(v < 0):
                raise ValueError(f"`grid[{name!r}]` (an index axis) must be non-negative integers, got {vals!r}.")
            out[name] = v
            continue
        if name in TOP_DRIVE_INFO and p.top_drive is None:
            raise ValueError(f"`grid` key {name!r} is a field of the top drive, but `p` has none (top_drive=None, "
                             "the prescribed speed): sweep p.replace(top_drive=jd.TopDrive(...)).")
        if name in p.structure:  # lateral_stiffness, start, pipe_segments: each value is another model
            raise ValueError(f"`grid` key {name!r} is a structural field of the model (each value is a model of its "
                             f"own, compiled anew), not a sweep axis: run one sweep per value, "
                             f"e.g. jd.sweep(p.replace({name}=...), grid).")
        if name not in FIELD_INFO:
            raise ValueError(f"`grid` key {name!r} is not a DrillString field; known: {sorted(p.field_names())}.")
        try:
            v = np.asarray(vals, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"`grid[{name!r}]` must be numbers in {FIELD_INFO[name].unit}, got {vals!r}.") from None
        if v.ndim != 1 or v.size == 0:
            raise ValueError(f"`grid[{name!r}]` must be a non-empty 1-D array, got shape {v.shape}.")
        values, counts = np.unique(v, return_counts=True)
        repeated = values[counts > 1]
        if repeated.size:
            raise ValueError(f"`grid[{name!r}]` repeats {repeated.tolist()} {FIELD_INFO[name].unit}: the points would be "
                             "computed twice and `select` could not tell them apart; give each value once.")
        out[name] = v
        _check_axis(p, name, np.unique(v))
    warn_implausible(p, out, context="; the sweep flags those points in its record (metric `implausible`)")
    return out


def _check_axis(p: DrillString, name: str, values: np.ndarray) -> None:
    """Every value of one axis against the base point: all at once (one batched
    `DrillString`: a 4000-value axis in milliseconds), value by value only to name the
    first invalid one."""
    def check(x):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # ROP <= 0: reported by the record
            warnings.simplefilter("ignore", PlausibilityWarning)  # once for the whole grid (check_grid)
            p.replace(**{name: x})

    try:
        check(values)
    except ValueError:
        for x in values:
            try:
                check(float(x))
            except ValueError as e:
                raise ValueError(f"`grid[{name!r}]` contains an invalid value: {e}") from None
        raise


def check_point_starts(y0, shape, mode, layout: StateLayout):
    """`y0` (grid shape + (n_state,), `layout` the state's) as a flat (n_points, n_state)
    float64 array, or None."""
    if y0 is None:
        return None
    if mode != "reset":
        raise ValueError("`y0` per point applies to mode='reset' (a walk starts from the previous point); "
                         "use `start=` for mode='continue'.")
    a = np.asarray(y0, dtype=np.float64)
    n_state = layout.size
    want = tuple(shape) + (n_state,)
    if a.shape != want:
        raise ValueError(f"`y0` must have the grid's shape + ({n_state},) = {want} (the state of `p`'s model, "
                         f"`jd.state_layout(p).names`), got {a.shape}.")
    bad = ~np.all(np.isfinite(a), axis=-1)
    if np.any(bad):
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"`y0` must be finite; the start of grid point {first} is {a[first].tolist()}.")
    return a.reshape(-1, n_state)


def grid_values(grid: dict[str, np.ndarray], idx) -> dict[str, np.ndarray]:
    """Every axis's value at the points `idx` of the flattened Cartesian product of `grid`
    (C order over its axes): name -> (len(idx),) array (index axes give their indices)."""
    sub = np.unravel_index(np.asarray(idx), tuple(len(v) for v in grid.values()))
    return {n: np.asarray(v)[s] for (n, v), s in zip(grid.items(), sub)}


def batched_params(p: DrillString, grid: dict[str, np.ndarray], idx: np.ndarray) -> DrillString:
    """DrillString whose every numeric leaf has shape (len(idx),): the points `idx` of the
    flattened Cartesian product (C order over the grid's axes)."""
    at = grid_values(grid, idx)
    pt = at["point"].astype(int) if "point" in at else None  # a point list's rows
    fields = {} if pt is None else {n: np.asarray(p.get(n), dtype=np.float64)[pt] for n in p.field_names()
                                    if np.ndim(p.get(n)) == 1}
    # index axes ("sample", "point") label points, they set no field
    fields.update({n: v for n, v in at.items() if n not in INDEX_AXES})
    if not fields:  # only index axes: every lane the same drill string
        fields = {"rpm": np.full(len(idx), float(p.rpm))}
    # values were checked in `check_grid`; an invalid lane fails by result code
    return p.stacked(fields, check=False)


def plan_chunks(grid, mode, axis, reverse, chunk_size, order_idx=None, part=None) -> list[dict]:
    """List of chunks: each has `idx` (flat point indices; (seg, lanes) in continue mode),
    `prev` (flat indices whose final states start it, or None), `block` (the unit of
    work of one process in a multi-process sweep: a chunk in reset mode, a group of
    walks in continue mode) and a `key` for the fingerprint.
    `order_idx`: the reset-mode order of the points (default the grid's).

    `part=(k, n)`: only the chunks of part k of n. Where the sweep has at least n blocks,
    a part is the blocks with `block % n == k` (the very chunks of the whole sweep, so the
    merged parts equal it to the last bit); with fewer blocks than parts the split is at
    point granularity: part k takes every n-th point (every n-th walk in continue mode,
    since a walk cannot be split) starting at the k-th, chunked the same way."""
    shape = tuple(len(v) for v in grid.values())
    n = int(np.prod(shape))
    if mode == "reset":
        units = np.arange(n) if order_idx is None else np.asarray(order_idx)
    else:
        ax = list(grid).index(axis)
        units = np.moveaxis(np.arange(n).reshape(shape), ax, 0).reshape(shape[ax], -1)  # (n_axis, n_walks)
        if reverse:
            units = units[::-1]
    chunks = _chunks_of(units, mode, chunk_size)
    if part is None:
        return chunks
    k, n_part = part
    if len({c["block"] for c in chunks}) >= n_part:
        return [c for c in chunks if c["block"] % n_part == k]
    n_units = units.shape[-1]
    if n_units < n_part:
        what = "points" if mode == "reset" else f"walks along {axis!r} (a walk cannot be split)"
        raise ValueError(f"`part`=({k}, {n_part}): this sweep has only {n_units} {what}, fewer than {n_part} parts; "
                         "use fewer parts.")
    return _chunks_of(units[..., k::n_part], mode, chunk_size)


def _chunks_of(units, mode, chunk_size) -> list[dict]:
    """Chunks of `units`: reset mode a 1-D array of flat point indices in their order,
    continue mode the (n_axis, n_walks) indices of walks along the axis."""
    chunks = []
    if mode == "reset":
        for s in range(0, len(units), chunk_size):
            part = units[s:s + chunk_size]
            chunks.append(dict(idx=part, prev=None, key=[int(part[0]), int(len(part))], block=len(chunks)))
        return chunks
    n_axis, n_other = units.shape
    lanes = min(n_other, chunk_size)
    seg = max(1, chunk_size // lanes)
    for b in range(0, n_other, lanes):
        prev = None
        for s in range(0, n_axis, seg):
            part = units[s:s + seg, b:b + lanes]
            chunks.append(dict(idx=part, prev=prev, key=[int(part[0, 0]), list(part.shape)], block=b // lanes))
            prev = part[-1]
    return chunks


def fingerprint(obj) -> str:
    """A short hash of a JSON-able description of a sweep (its identity on disk)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=json_default).encode()).hexdigest()[:20]


def default_lanes(points_per_chunk: int, ndev: int, platform: str = "cpu") -> int:
    """Refill lanes per device: about half a device's share of a chunk, as a power of two
    in [8, 64] on the CPU ([256, 32768] on an accelerator, which needs thousands of lanes
    to fill; not yet measured there). With as many lanes as points nothing is left to
    refill and lanes idle once their point finishes (lane efficiency ~0.4-0.5 measured);
    fewer lanes refill but each step is dearer per lane. Measured on a 64-point grid over
    2 CPU devices (32 points each): 64 lanes 44.9 sims/s, 32: 46.2, 16: 53.3, 8: 45.2,
    4: 35.8."""
    lo, hi = (8, 64) if platform == "cpu" else (256, 32768)
    share = max(1, points_per_chunk // max(1, ndev))
    return int(min(hi, max(lo, 2 ** int(np.floor(np.log2(max(1, share // 2)))))))


def default_chunk_size(engine: str, platform: str = "cpu") -> int:
    """Points per compiled call: on the CPU 1024 for the refill and native engines (memory
    holds only the lanes' windows, or one group's) and 128 for vmap (every point's window);
    on an accelerator 64x that."""
    size = 1024 if engine in ("refill", "native") else 128
    return size if platform == "cpu" else 64 * size


def pad_lanes(tree, n: int, ndev: int, axis: int = 0):
    """Pad `axis` of every leaf to a multiple of the device count by repeating the last
    entry (the padding is computed and dropped)."""
    m = (-n) % ndev
    if m == 0:
        return tree

    def pad(a):
        last = jax.lax.slice_in_dim(a, a.shape[axis] - 1, a.shape[axis], axis=axis)
        return jnp.concatenate([a, jnp.repeat(last, m, axis=axis)], axis=axis)

    return jax.tree_util.tree_map(pad, tree)
