"""`SweepResult`: the per-point records of a whole grid, as one pytree.

Its fields are listed once, here: the grid's axis names (`dims`) and values (`axes`), one
`Regime` record whose every leaf has the grid's shape in front (flags, metrics, peaks and
troughs, result codes, step counts, final states), and the metadata. Merging the parts of a
multi-process sweep, selecting a sub-grid and assembling chunks are tree maps over the
record; saving and loading go through the record's one codec (`Regime.to_flat`).
"""

from __future__ import annotations

import pathlib

import equinox as eqx
import jax
import numpy as np

from ..analysis.regime import FLAG_NAMES, REGIME_NAMES, WALL_PENETRATION_LIMIT, Regime
from ..model.layout import StateLayout
from ..model.params import implausible_fields
from ..files import atomic_savez, load_npz
from ..solve.export import write_netcdf
from ..solve.results import RESULT_MESSAGES, RESULTS
from .export import sweep_dataset
from .parts import check_parts

__all__ = ["SweepResult", "FORMAT_VERSION"]

FORMAT_VERSION = 4  # of the record's arrays in a file (3: troughs; 4: penetrations, `implausible`); only this one is read


def _caution_lines(m: dict) -> list[str]:
    """The penalty contacts' depths and the implausible points, for `SweepResult.summary`."""
    frac = np.asarray(m["wall_penetration_fraction"])
    lines = []
    if np.any(np.isfinite(frac)):
        over = int(np.sum(np.nan_to_num(frac) > WALL_PENETRATION_LIMIT))
        lines.append(f"  collars into the wall up to {1e3 * np.nanmax(m['max_wall_penetration']):.2f} mm "
                     f"({100 * np.nanmax(frac):.1f}% of the clearance; over {100 * WALL_PENETRATION_LIMIT:.0f}% "
                     f"at {over} points), bit into the rock up to {1e3 * np.nanmax(m['max_rock_penetration']):.2f} mm")
    bad = np.nan_to_num(np.asarray(m["implausible"])) > 0
    if np.any(bad):
        names = sorted({n for v in np.unique(np.asarray(m["implausible"])[bad]) for n in implausible_fields(v)})
        lines.append(f"  outside the plausible range ({', '.join(names)}): {int(np.sum(bad))} points")
    return lines


class SweepResult(eqx.Module):
    """Summaries of every point of a sweep, as numpy arrays of the grid's shape.

    - `dims`: the swept field names, in the grid's order; `coords`: dict field -> 1-D
      values (the axes).
    - `record`: the per-point `Regime` (flags, metrics, peaks, peak counts, result code,
      solver steps, final state), every leaf with the grid's shape in front. Shortcuts:
      `flags` (dict of the four flags), `metrics` (every metric of `jaxdrill.classify`;
      NaN where a point failed), `peaks` (variable -> local maxima in the window, grid +
      (n_peaks,), NaN-padded), `peak_counts`, `troughs` and `trough_counts` (the local
      minima, likewise; NaN and 0 in files saved before they existed), `result`
      (0 = success; `RESULTS`),
      `num_steps`, `y_final` (grid + (n_state,), its entries as `layout` says).
    - `meta`: base parameters, configuration, mode, package version, timing, lane
      efficiency.
    """

    dims: tuple = eqx.field(static=True)
    axes: tuple
    record: Regime
    meta: dict = eqx.field(static=True)

    # -- views -----------------------------------------------------------------------

    @property
    def coords(self) -> dict:
        return dict(zip(self.dims, self.axes))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes)

    @property
    def points(self) -> dict:
        """A point-list sweep's fields (`sweep(points=...)`): name -> (n_points,) values in
        model units, in point order; {} for a grid sweep."""
        if "point" not in self.dims:
            return {}
        params = dict(self.meta.get("params", {}))
        params.update(params.pop("top_drive", None) or {})  # the drive's fields by their own names
        return {k: np.asarray(v, np.float64) for k, v in params.items() if isinstance(v, list)}

    @property
    def layout(self) -> StateLayout:
        """The `StateLayout` of the swept model (of `y_final`'s last axis): stored in the
        metadata, or, in files written before it was, the drive of the base parameters."""
        if "layout" in self.meta:
            return StateLayout.from_dict(self.meta["layout"])
        td = self.meta.get("params", {}).get("top_drive")
        return StateLayout(drive=None if td is None else td.get("law", "pi"))

    @property
    def flags(self) -> dict:
        return {k: getattr(self.record, k) for k in FLAG_NAMES}

    metrics = property(lambda s: s.record.metrics)
    peaks = property(lambda s: s.record.peaks)
    peak_counts = property(lambda s: s.record.peak_counts)
    troughs = property(lambda s: s.record.troughs)
    trough_counts = property(lambda s: s.record.trough_counts)
    result = property(lambda s: s.record.result)
    num_steps = property(lambda s: s.record.num_steps)
    y_final = property(lambda s: s.record.y_final)

    @property
    def failed(self) -> np.ndarray:
        """Points that were computed and did not succeed."""
        return (self.result != RESULTS.SUCCESS) & (self.result != RESULTS.NOT_COMPUTED)

    @property
    def computed(self) -> np.ndarray:
        return self.result != RESULTS.NOT_COMPUTED

    # -- operations (tree maps over the record) --------------------------------------

    @classmethod
    def merge(cls, parts: list["SweepResult"], names: list[str] | None = None) -> "SweepResult":
        """Join the parts of one sweep computed by several processes (`sweep(part=...)`).

        `names` (default `parts[0]`, `parts[1]`, ...; file paths on the command line) label
        the parts in the errors: a part of another sweep, parts split different ways, a
        part given twice or missing raise `ValueError` naming them, and so does a grid with
        points in none of the parts."""
        parts = list(parts)
        names = [f"parts[{i}]" for i in range(len(parts))] if names is None else [str(n) for n in names]
        check_parts([r.meta for r in parts], names)
        rec = parts[0].record
        for r in parts[1:]:
            m = r.computed

            def pick(a, b, m=m):
                return np.where(m.reshape(m.shape + (1,) * (a.ndim - m.ndim)), b, a)

            rec = jax.tree_util.tree_map(pick, rec, r.record)
        meta = dict(parts[0].meta)
        meta.pop("part", None)
        timings = [r.meta.get("timing") or {} for r in parts]
        if all(timings):  # the parts ran side by side: points add up, the wall time is the longest
            pts = sum(t.get("computed_points", 0) for t in timings)
            wall = max(t.get("wall_s", 0.0) for t in timings)
            meta["timing"] = dict(timings[0], computed_points=pts, wall_s=wall,
                                  sims_per_s=pts / wall if pts and wall else float("nan"))
            meta["parts_timing"] = timings
        out = SweepResult(dims=parts[0].dims, axes=parts[0].axes, record=rec, meta=meta)
        missing = int(np.sum(~out.computed))
        if missing:
            raise ValueError(f"`merge`: {missing} points are in none of the parts.")
        return out

    def select(self, **fixed) -> "SweepResult":
        """The sub-sweep with some axes fixed, e.g. `res.select(wob=3)` (index 3 of the
        wob axis) or `res.select(wob=22.24e3)` (the wob value nearest 22.24 kN, SI).

        An `int` selects by index, a `float` by nearest value (SI units). The fixed axes are
        dropped; their values go into `meta["params"]` (so titles and reference lines use
        them) and are listed in `meta["selected"]`. Use it to draw a bifurcation diagram
        from a 2-D sweep.
        """
        index, chosen = [], {}
        for d, c in zip(self.dims, self.axes):
            if d not in fixed:
                index.append(slice(None))
                continue
            v, c = fixed.pop(d), np.asarray(c, float)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"`{d}` must be an index (int) or a value (float), got {v!r}.")
            if isinstance(v, (int, np.integer)):
                if not -len(c) <= v < len(c):
                    raise ValueError(f"`{d}` index {v} out of range for an axis of {len(c)} values.")
                i = int(v) % len(c)
            else:
                i = int(np.argmin(np.abs(c - float(v))))
            index.append(i)
            chosen[d] = float(c[i])
        if fixed:
            raise ValueError(f"{sorted(fixed)} not swept; the sweep's axes are {list(self.dims)}.")
        ix = tuple(index)
        meta = dict(self.meta)
        meta["params"] = dict(meta.get("params", {}), **chosen)
        meta["selected"] = dict(meta.get("selected", {}), **chosen)
        keep = [k for k, d in enumerate(self.dims) if d not in chosen]
        return SweepResult(dims=tuple(self.dims[k] for k in keep), axes=tuple(self.axes[k] for k in keep),
                           record=jax.tree_util.tree_map(lambda a: a[ix], self.record), meta=meta)

    @property
    def regime_code(self) -> np.ndarray:
        """Categorical regime per point (see `jd.REGIME_NAMES`): 1·bounce + 2·stick + 4·whirl,
        -1 for failed or not computed points; an attribute, like `flags` and `metrics`."""
        f = self.flags
        code = f["bit_bounce"].astype(int) + 2 * f["stick_slip"].astype(int) + 4 * f["whirl"].astype(int)
        return np.where(self.failed | ~self.computed, -1, code)

    def point(self, index) -> dict:
        """Coordinates, flags and metrics of one point, by grid index tuple."""
        index = tuple(np.atleast_1d(index))
        out = {d: float(self.coords[d][i]) for d, i in zip(self.dims, index)}
        out.update({k: bool(v[index]) for k, v in self.flags.items()})
        out.update({k: float(v[index]) for k, v in self.metrics.items()})
        out["result"] = int(self.result[index])
        return out

    def start_text(self) -> str:
        """Where the points start, named once: "the wall start" (a named start of
        docs/model.md section 5; in continue mode the first point's), "given start states
        (y0)" (`y0=`), or "" where the metadata does not say."""
        cfg = self.meta.get("config", {})
        if cfg.get("y0_sha") or cfg.get("start") == "y0":
            return "given start states (y0)"
        start = cfg.get("start") or self.meta.get("params", {}).get("start")
        return f"the {start} start" if isinstance(start, str) and start else ""

    def summary(self) -> str:
        """A text table: the grid, each regime's count and share (`REGIME_NAMES`), failed
        points with their result codes, cautions (penetration, implausible fields) and the
        timing."""
        n = int(np.prod(self.shape))
        codes = self.regime_code
        lines = [
            f"sweep over {' x '.join(f'{d}[{len(v)}]' for d, v in self.coords.items())} = {n} points"
            f" ({self.meta.get('mode', 'reset')} mode, t1={self.meta['config']['t1']} s,"
            f" window t >= {self.meta['config']['t_transient']} s)"
        ]
        for k in sorted(REGIME_NAMES):
            c = int(np.sum(self.failed)) if k == -1 else int(np.sum(codes == k))
            if c:
                lines.append(f"  {REGIME_NAMES[k]:32s} {c:6d} ({100 * c / n:5.1f}%)")
        if not np.all(self.computed):  # a part of a multi-process sweep
            c = int(np.sum(~self.computed))
            lines.append(f"  {'not computed (other parts)':32s} {c:6d} ({100 * c / n:5.1f}%)")
        if np.any(self.failed):
            for code in np.unique(self.result[self.failed]):
                lines.append(f"  failed with code {int(code)}: {RESULT_MESSAGES.get(int(code), '?')}"
                             f" ({int(np.sum(self.result == code))} points)")
        lines += _caution_lines(self.metrics)
        t = self.meta.get("timing", {})
        if t:
            lines.append(
                f"  {t.get('computed_points', 0)} points computed in {t.get('wall_s', 0):.1f} s, compilation included"
                f" ({t.get('sims_per_s', float('nan')):.1f} points/s; the progress bar's rate is the recent one, without"
                f" it), lane efficiency "
                f"{self.meta.get('lane_efficiency', float('nan')):.2f}"
            )
        return "\n".join(lines)

    # -- persistence -----------------------------------------------------------------

    def save(self, path) -> pathlib.Path:
        """Write to `path` (.npz with a JSON metadata entry), atomically."""
        return _write(path, self.dims, self.axes, self.meta, self.record.to_flat())

    @classmethod
    def write_files(cls, path, grid: dict, files: dict, meta: dict) -> "SweepResult":
        """Write the result of `grid` whose record arrays are the `.npy` files `files` (the
        codec's names -> paths, each of the grid's shape; `records.FileRecords`) to `path`,
        as `save` writes one, without reading them into memory; returns it opened lazily
        (`load`)."""
        _write(path, tuple(grid), tuple(grid.values()), meta, {}, files)
        return cls.load(path)

    def to_xarray(self):
        """This result as an `xarray.Dataset`: one dimension and coordinate per grid axis
        (with `units` and `long_name` from `PARAMETER_INFO`), the flags, metrics (units
        from `METRIC_INFO`), `regime_code`, result codes, step counts, final states and
        peaks and troughs as variables, `meta` as attributes (JSON-encoded where not a string or
        number). Needs `pip install 'jaxdrill[xarray]'`. For pandas or CSV:

        ```python
        df = res.to_xarray()[["stick_slip_severity", "mse"]].to_dataframe()  # (rpm, wob) index
        df.to_csv("map.csv")
        ```
        """
        return sweep_dataset(self)

    def to_netcdf(self, path, **kwargs):
        """Write `to_xarray()` to the netCDF file `path` (h5netcdf engine); read it back with
        `xarray.open_dataset(path)`. Returns the path."""
        return write_netcdf(self.to_xarray(), path, **kwargs)

    @classmethod
    def load(cls, path, mmap: bool = True) -> "SweepResult":
        """Read a file written by `save`. With `mmap` (default) the record arrays are
        read-only memory maps into the file: opening it reads only its metadata (and the
        flags), whatever the grid's size, and a point's values are read from disk when
        used; `mmap=False` reads every array into memory. A missing file raises
        `FileNotFoundError`; any other file that is not a sweep result of this format
        `ValueError` saying what it is."""
        arrays, meta = load_npz(path, mmap=mmap)
        version = meta.get("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(f"{path} holds sweep records of format {version}; this jaxdrill reads format "
                             f"{FORMAT_VERSION} only (rerun the sweep).")
        try:
            dims = tuple(meta["dims"])
            axes = tuple(arrays.pop(f"coord__{d}") for d in dims)
            record = Regime.from_flat(arrays)
        except KeyError as e:
            raise ValueError(f"{path} is not a complete jaxdrill sweep file (missing {e}).") from None
        return cls(dims=dims, axes=axes, record=record, meta=meta)

    @classmethod
    def from_flat(cls, grid: dict, flat: dict, meta: dict) -> "SweepResult":
        """Assemble a result from flat per-point arrays in C order over `grid` (the
        codec's names, as the sweep's chunks hold them)."""
        shape = tuple(len(v) for v in grid.values())
        record = Regime.from_flat(flat)
        record = jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(shape + np.shape(a)[1:]), record)
        record = eqx.tree_at(lambda r: (r.result, r.num_steps), record,
                             (record.result.astype(np.int64, copy=False), record.num_steps.astype(np.int64, copy=False)))
        return cls(dims=tuple(grid), axes=tuple(np.asarray(v) for v in grid.values()), record=record, meta=meta)


def _write(path, dims: tuple, axes: tuple, meta: dict, arrays: dict, files: dict | None = None) -> pathlib.Path:
    """The one writer of a sweep file: the record `arrays` (and `.npy` `files`), the axes
    as `coord__<dim>` and the metadata with the dims and the format version."""
    path = pathlib.Path(path)
    arrays = dict(arrays, **{f"coord__{d}": np.asarray(v) for d, v in zip(dims, axes)})
    atomic_savez(path, arrays, dict(meta, dims=list(dims), format_version=FORMAT_VERSION), files)
    return path
