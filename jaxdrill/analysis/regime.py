"""Critical vibrations (paper section 4; docs/model.md section 6) over a window after the
transient, as pure JAX functions that work under `jit` and `vmap`.

The `Regime` is also the per-point record of sweeps: one run's flags, metrics, peaks and
troughs, result code, step count and final state, with leading grid axes in a `SweepResult`.
`point_record` builds it for one solved point (both sweep engines call it), and
`Regime.to_flat` / `Regime.from_flat` are its one file codec.

Time averages are sample means over the save times in the window, so they are time
fractions when the save grid is uniform (the default).
"""

from __future__ import annotations

from typing import Any

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.coefficients import derive
from ..warn import warn
from ..model.params import DrillString, implausible_fields
from ..solve.results import RESULT_MESSAGES, RESULTS, Trajectory
from ..solve.integrate import trajectory

__all__ = ["default_t_transient", "classify", "classify_window", "point_record", "Regime", "FLAG_NAMES", "METRIC_INFO",
           "PEAK_VARIABLES", "REGIME_NAMES", "SEVERITY_CONVENTION", "STICK_TOL", "DEFAULT_N_PEAKS",
           "WALL_PENETRATION_LIMIT", "PenetrationWarning", "warn_wall_penetration"]

SUCCESS = RESULTS.SUCCESS
FLAG_NAMES = ("bit_bounce", "stick_slip", "whirl", "backward_whirl")
"""The boolean flags of a `Regime` record (and of `SweepResult.flags`), docs/model.md section 6."""
STICK_TOL = 0.05  # φ̇ ≤ STICK_TOL·Ω counts as stuck (docs/model.md section 6)
"""Default stuck threshold (-): φ̇ ≤ `STICK_TOL`·Ω counts as stuck (`stick_tol=` of `classify`
and `sweep`; docs/model.md section 6)."""

PEAK_VARIABLES = ("z", "z_dot", "phi_dot", "r", "r_dot")
"""The variables whose local maxima and minima a record keeps (`Regime.peaks`, `troughs`):
z (m), ż (m/s), φ̇ (rad/s), r (m), ṙ (m/s)."""
SEVERITY_CONVENTION = "(max φ̇ − min φ̇) / (2 · mean φ̇)"
"""The stick-slip severity's definition, in words for figures and tables: half the peak-to-peak
bit speed over its mean (some tools quote twice this)."""
DEFAULT_N_PEAKS = 32  # maxima (and minima) kept per variable: the one default of `classify` and `sweep`
"""Maxima (and minima) kept per variable of `PEAK_VARIABLES`: the default `n_peaks` of
`classify` and `sweep`."""

# The categorical regime code of a record, 1·bit_bounce + 2·stick_slip + 4·whirl, and its
# name; -1 for a failed (or not computed) point (`SweepResult.regime_code`).
REGIME_NAMES = {
    -1: "failed",
    0: "normal",
    1: "bit-bounce",
    2: "stick-slip",
    3: "bit-bounce + stick-slip",
    4: "whirl",
    5: "bit-bounce + whirl",
    6: "stick-slip + whirl",
    7: "bit-bounce + stick-slip + whirl",
}
"""Regime code -> name: the code of a record is 1·bit_bounce + 2·stick_slip + 4·whirl (0:
"normal"), -1 a failed or not computed point (`SweepResult.regime_code`, the colours of
`plots.regime_map`)."""
MAX_DEFAULT_TRANSIENT = 100.0  # s: the axial mode decays in ~80 s (docs/model.md section 6)


def default_t_transient(t1, t_transient=None):
    """The start of the classification window in s: `t_transient` if given, else the one
    default rule of the package, min(100 s, t1/2) (`classify`, `sweep` and the command line
    all use it). Works on traced `t1` too."""
    if t_transient is not None:
        return t_transient
    if isinstance(t1, jax.core.Tracer):
        return jnp.minimum(MAX_DEFAULT_TRANSIENT, 0.5 * t1)
    return min(MAX_DEFAULT_TRANSIENT, 0.5 * float(t1))


# name -> (unit, description); the order is the order of `Regime.metrics`.
METRIC_INFO = {
    "off_rock_fraction": ("-", "fraction of the window with the bit off the rock (p_b ≤ 0)"),
    "min_z": ("m", "minimum bit displacement z"),
    "z_below_so": ("-", "paper's bit-bounce flag: min z < −s_o (1 or 0)"),
    "stuck_fraction": ("-", "fraction of the window with φ̇ ≤ tol·Ω"),
    "stick_slip_severity": ("-", "stick-slip severity " + SEVERITY_CONVENTION),
    "min_phi_dot": ("rad/s", "minimum bit speed"),
    "max_phi_dot": ("rad/s", "maximum bit speed"),
    "mean_phi_dot": ("rad/s", "mean bit speed"),
    "wall_contact_fraction": ("-", "fraction of the window with r > c_w"),
    "max_r": ("m", "maximum radial displacement"),
    "max_wall_penetration": ("m", "largest penetration of the collars into the wall, max(r − c_w, 0): the wall "
                                  "is a penalty spring, k_w (default k_c: docs/model.md section 2)"),
    "wall_penetration_fraction": ("-", "max_wall_penetration / c_w, the clearance; above "
                                       "WALL_PENETRATION_LIMIT the penalty wall no longer acts as a wall"),
    "max_rock_penetration": ("m", "largest penetration of the bit into the rock, max p_b (static: W_ob/(k_a + k_c))"),
    "whirl_ratio": ("-", "mean θ̇ / mean Ω while in wall contact (0 without contact)"),
    "mean_rop": ("m/s", "mean ROP of eq. 9 over the window"),
    "mean_rop_on_rock": ("m/s", "mean ROP counting only time on the rock"),
    "mean_torque": ("N m", "mean bit torque T_ob"),
    "mse": ("Pa", "mechanical specific energy (Teale), W/A + 2πN T/(A ROP); inf if ROP = 0"),
    "implausible": ("-", "fields of the point outside their plausible range, a bitmask over PARAMETER_INFO's "
                         "order (0: none; `jaxdrill.model.implausible_fields` names them)"),
}
"""Metric name -> (unit, description) of every entry of `Regime.metrics` (and
`SweepResult.metrics`), in the record's order; units SI (fractions "-" in 0-1)."""
# The wall is a penalty spring: past this fraction of the clearance c_w the collars are
# deep inside it (tens of mm at the default k_c) and the wall forces mean little.
WALL_PENETRATION_LIMIT = 0.1
"""Fraction of the clearance c_w (-) past which `classify` and `sweep` warn
(`PenetrationWarning`): the collars are then deep in the penalty wall and its forces mean
little (docs/model.md section 2)."""


class PenetrationWarning(UserWarning):
    """The collars went deeper into the (penalty) wall than `WALL_PENETRATION_LIMIT` × c_w."""


class Regime(eqx.Module):
    """Critical vibrations of one run (or of a batch or grid of runs, with leading axes).

    Flags (bool): `bit_bounce`, `stick_slip`, `whirl`, `backward_whirl`.
    `metrics`: dict of the quantities in `METRIC_INFO` (SI units).
    `peaks`: dict variable -> local maxima in the window (first `n_peaks`, NaN-padded),
    for bifurcation diagrams; `peak_counts` holds how many maxima each variable had.
    `troughs`, `trough_counts`: the same for the local minima (the lower envelope of a
    bifurcation diagram: a bit-bounce or stick point reaches its critical level in the
    troughs of z or φ̇, never in the peaks).
    `result`: the run's result code (`RESULTS`); metrics of a failed run are NaN and flags
    False. `num_steps`: solver steps (-1 where unknown). `y_final`: the state ((n_state,),
    as `state_layout(p)` orders it) at the end of the classified trajectory (to continue a
    run from).
    """

    bit_bounce: Any
    stick_slip: Any
    whirl: Any
    backward_whirl: Any
    metrics: dict
    peaks: dict
    peak_counts: dict
    result: Any
    num_steps: Any
    y_final: Any
    troughs: dict
    trough_counts: dict

    def summary(self) -> str:
        """Readable text summary of a single (unbatched) run."""
        code = int(np.asarray(self.result))
        if code != SUCCESS:
            return f"run failed: {RESULT_MESSAGES.get(code, code)} (code {code})"
        m = {k: float(np.asarray(v)) for k, v in self.metrics.items()}
        names = []
        if bool(self.bit_bounce):
            names.append("bit-bounce")
        if bool(self.stick_slip):
            names.append("stick-slip")
        if bool(self.whirl):
            names.append("backward whirl" if bool(self.backward_whirl) else "forward whirl")
        head = "critical vibrations: " + (", ".join(names) if names else "none (normal drilling)")
        lines = [
            head,
            f"  bit-bounce   off rock {100 * m['off_rock_fraction']:.1f}% of window, min z = {1e3 * m['min_z']:.3f} mm"
            f" (paper flag z < -s_o: {'yes' if m['z_below_so'] else 'no'})",
            f"  stick-slip   stuck {100 * m['stuck_fraction']:.1f}%, severity {m['stick_slip_severity']:.3f}"
            f" [{SEVERITY_CONVENTION}], bit speed {m['min_phi_dot']:.3f}..{m['max_phi_dot']:.3f} rad/s",
            f"  whirl        wall contact {100 * m['wall_contact_fraction']:.1f}%, max r = {1e3 * m['max_r']:.2f} mm,"
            f" whirl ratio {m['whirl_ratio']:+.3f}",
            f"  drilling     ROP {3600 * m['mean_rop']:.2f} m/h (on rock {3600 * m['mean_rop_on_rock']:.2f} m/h),"
            f" torque {m['mean_torque']:.0f} N m, MSE {m['mse'] / 1e6:.1f} MPa",
            _penetration_line(m),
        ]
        if m["implausible"]:
            from_fields = ", ".join(implausible_fields(m["implausible"]))
            lines.append(f"  caution      outside the plausible range of real strings: {from_fields} (`jaxdrill params`)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Flags and metrics as plain Python values (for JSON), metrics in `METRIC_INFO` order."""
        def conv(v):
            a = np.asarray(v)
            return a.item() if a.ndim == 0 else a.tolist()

        out = {k: conv(getattr(self, k)) for k in FLAG_NAMES + ("result",)}
        out["metrics"] = {k: conv(self.metrics[k]) for k in METRIC_INFO if k in self.metrics}
        return out

    # -- the file codec of per-point records (sweep chunks and results) --------------

    def to_flat(self) -> dict:
        """Every leaf as numpy under a flat name: the flags, `result`, `num_steps` and
        `y_final` by their field names; dict entries as `metrics.<name>`,
        `peaks.<variable>`, `peak_counts.<variable>`, `troughs.<variable>`,
        `trough_counts.<variable>`."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, dict):
                out.update({f"{f.name}.{k}": np.asarray(x) for k, x in v.items()})
            else:
                out[f.name] = np.asarray(v)
        return out

    @classmethod
    def from_flat(cls, arrays: dict) -> "Regime":
        """Inverse of `to_flat` (other keys are ignored); a missing field raises `KeyError`
        naming it."""
        kw = {}
        for f in dataclasses.fields(cls):
            if f.name in _DICT_FIELDS:
                prefix = f.name + "."
                kw[f.name] = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
                if not kw[f.name]:
                    raise KeyError(f"{f.name}.*")
            else:
                kw[f.name] = arrays[f.name]
        for k in FLAG_NAMES:
            kw[k] = np.asarray(kw[k]).astype(bool)
        return cls(**kw)


_DICT_FIELDS = ("metrics", "peaks", "peak_counts", "troughs", "trough_counts")


def _penetration_line(m: dict) -> str:
    frac = m["wall_penetration_fraction"]
    line = (f"  penalties    collars up to {1e3 * m['max_wall_penetration']:.2f} mm into the wall ({100 * frac:.1f}% of "
            f"the clearance), bit up to {1e3 * m['max_rock_penetration']:.2f} mm into the rock")
    if frac > WALL_PENETRATION_LIMIT:
        line += f" [over {100 * WALL_PENETRATION_LIMIT:.0f}%: the penalty wall is soft here, docs/model.md section 2]"
    return line


def warn_wall_penetration(fraction, what: str = "the run") -> None:
    """One `PenetrationWarning` where any of `fraction` (the metric `wall_penetration_fraction`,
    any shape, NaN for failed points) exceeds `WALL_PENETRATION_LIMIT`; `what` names the runs."""
    f = np.asarray(fraction, dtype=np.float64)
    over = np.nan_to_num(f, nan=0.0) > WALL_PENETRATION_LIMIT
    if not np.any(over):
        return
    count = "" if f.ndim == 0 else f" at {int(np.sum(over))} of {f.size} points"
    warn(
        f"In {what} the collars go up to {100 * np.nanmax(f):.1f}% of the clearance into the wall{count} (limit "
        f"{100 * WALL_PENETRATION_LIMIT:.0f}%): the wall is a penalty spring (k_w, default the rock's k_c), and this "
        "deep inside it the wall forces are not a rigid wall's; a stiffer wall, e.g. k_w=1e9 N/m, keeps the collars "
        "near the clearance (docs/model.md section 2); metric `max_wall_penetration`.",
        PenetrationWarning)


def _masked_mean(v, w):
    n = jnp.sum(w, axis=-1)
    return jnp.sum(jnp.where(w, v, 0.0), axis=-1) / jnp.maximum(n, 1)


def _first(v, count, n_peaks):
    """The values of `v` where the running count `count` of marked samples first reaches
    1, 2, ..., n_peaks (NaN past the last), and the total count."""
    # One binary search per extremum: the same indices as jnp.nonzero(mask, size=n_peaks),
    # without its scatter (measured 2x faster under vmap on the CPU; the sweeps classify
    # every point through here).
    idx = jnp.searchsorted(count, jnp.arange(1, n_peaks + 1, dtype=count.dtype), side="left")
    n = v.shape[0]
    return jnp.where(idx < n, v[jnp.minimum(idx, n - 1)], jnp.nan), count[-1]


def _extrema(v, w, n_peaks):
    """Local maxima v[i-1] < v[i] >= v[i+1] and local minima v[i-1] > v[i] <= v[i+1] (the
    mirror rule) with i in the window: (peaks, peak count, troughs, trough count), the
    first n_peaks of each, NaN-padded. The first and last samples never count."""
    mid, lo, hi = v[1:-1], v[:-2], v[2:]
    edge = jnp.zeros(1, bool)
    is_max = jnp.concatenate([edge, (mid > lo) & (mid >= hi) & w[1:-1], edge])
    is_min = jnp.concatenate([edge, (mid < lo) & (mid <= hi) & w[1:-1], edge])
    # Both running counts from one cumulative sum, the minima's in the high 32 bits (a
    # window has far fewer than 2^32 samples): the sum is most of this function's cost.
    both = jnp.cumsum(is_max.astype(jnp.int64) + (is_min.astype(jnp.int64) << 32))
    peaks, n_max = _first(v, both & 0xFFFFFFFF, n_peaks)
    troughs, n_min = _first(v, both >> 32, n_peaks)
    return peaks, n_max, troughs, n_min



def classify_window(tr: Trajectory, p: DrillString, t_transient, stick_tol=STICK_TOL,
                    n_peaks=DEFAULT_N_PEAKS, coeffs=None) -> Regime:
    """Traceable core of `classify` for one unbatched trajectory. `coeffs`: `derive(p)`
    where the caller has it already (a solved field), else derived here."""
    w = tr.t >= t_transient
    c_w = (derive(p) if coeffs is None else coeffs).c_w
    area = jnp.pi * p.d_well**2 / 4
    on_rock = tr.p_b > 0
    off_frac = _masked_mean((~on_rock).astype(float), w)
    big = jnp.inf
    z_min = jnp.min(jnp.where(w, tr.z, big))
    phid = tr.phi_dot
    stuck = phid <= stick_tol * tr.omega
    stuck_frac = _masked_mean(stuck.astype(float), w)
    pmax = jnp.max(jnp.where(w, phid, -big))
    pmin = jnp.min(jnp.where(w, phid, big))
    pmean = _masked_mean(phid, w)
    severity = (pmax - pmin) / (2.0 * jnp.where(pmean != 0, pmean, 1.0))
    r = tr.r
    r_max = jnp.max(jnp.where(w, r, -big))
    wall_pen = jnp.maximum(r_max - c_w, 0.0)  # the wall is a penalty spring: how deep the collars go
    contact = (r > c_w) & w
    contact_frac = _masked_mean(contact.astype(float), w)
    any_contact = jnp.any(contact)
    thd = tr.theta_dot
    mean_thd_c = _masked_mean(thd, contact)
    mean_om_c = _masked_mean(tr.omega, contact)
    whirl_ratio = jnp.where(any_contact, mean_thd_c / jnp.where(mean_om_c > 0, mean_om_c, 1.0), 0.0)

    rop = _masked_mean(tr.rop, w)
    rop_on = _masked_mean(tr.rop * on_rock, w)
    torque = _masked_mean(tr.T_ob, w)
    wob = _masked_mean(tr.wob, w)
    # Teale: 2π N T with N in rev/s is (mean φ̇) T.
    mse = jnp.where(rop > 0, wob / area + pmean * torque / (area * jnp.where(rop > 0, rop, 1.0)), jnp.inf)

    metrics = {
        "off_rock_fraction": off_frac,
        "min_z": z_min,
        "z_below_so": (z_min < -p.s_o).astype(float),
        "stuck_fraction": stuck_frac,
        "stick_slip_severity": severity,
        "min_phi_dot": pmin,
        "max_phi_dot": pmax,
        "mean_phi_dot": pmean,
        "wall_contact_fraction": contact_frac,
        "max_r": r_max,
        "max_wall_penetration": wall_pen,
        "wall_penetration_fraction": wall_pen / c_w,
        "max_rock_penetration": jnp.max(jnp.where(w, tr.p_b, -big)),
        "whirl_ratio": whirl_ratio,
        "mean_rop": rop,
        "mean_rop_on_rock": rop_on,
        "mean_torque": torque,
        "mse": mse,
        "implausible": p.implausible(),
    }
    series = {"z": tr.z, "z_dot": tr.z_dot, "phi_dot": phid, "r": r, "r_dot": tr.r_dot}
    peaks, counts, troughs, t_counts = {}, {}, {}, {}
    for k in PEAK_VARIABLES:
        peaks[k], counts[k], troughs[k], t_counts[k] = _extrema(series[k], w, n_peaks)

    ok = tr.result == SUCCESS
    metrics = {k: jnp.where(ok, v, jnp.nan) for k, v in metrics.items()}
    peaks = {k: jnp.where(ok, v, jnp.nan) for k, v in peaks.items()}
    troughs = {k: jnp.where(ok, v, jnp.nan) for k, v in troughs.items()}
    return Regime(
        bit_bounce=ok & (off_frac > 0),
        stick_slip=ok & (stuck_frac > 0),
        whirl=ok & any_contact,
        backward_whirl=ok & any_contact & (mean_thd_c < 0),
        metrics=metrics,
        peaks=peaks,
        peak_counts=counts,
        result=tr.result,
        num_steps=jnp.asarray(tr.stats.get("num_steps", -1)),
        y_final=tr.ys[-1],
        troughs=troughs,
        trough_counts=t_counts,
    )


def point_record(field, ts, ys, code, num_steps, t_transient, stick_tol=STICK_TOL,
                 n_peaks=DEFAULT_N_PEAKS) -> Regime:
    """The per-point record of one solved point (traceable): the forces of the `field`
    that was solved, at its saved window `ts`/`ys`, classified. Both sweep engines go
    through here, so their records agree by construction."""
    tr = trajectory(field, ts, ys, code, {"num_steps": num_steps})
    return classify_window(tr, field.p, t_transient, stick_tol, n_peaks, field.coeffs)


def classify(
    traj: Trajectory,
    p: DrillString,
    t_transient: float | None = None,
    *,
    stick_tol: float = STICK_TOL,
    n_peaks: int = DEFAULT_N_PEAKS,
) -> Regime:
    """Classify the critical vibrations of `traj` over the window t ≥ `t_transient` (s);
    `t_transient=None` (default) is min(100 s, t1/2) with t1 the trajectory's last save
    time (`default_t_transient`).

    - Bit-bounce: the bit leaves the rock (p_b = z − s_o sin(n_b φ) ≤ 0) in the window;
      also the paper's own flag min z < −s_o.
    - Stick-slip: φ̇ ≤ `stick_tol`·Ω somewhere in the window; severity is
      (max φ̇ − min φ̇)/(2 mean φ̇) (half the peak-to-peak over the mean; some tools quote
      twice this, dividing by the mean alone).
    - Whirl: the collars touch the wall (r > c_w); backward when the mean θ̇ in contact is
      negative; `whirl_ratio` = mean θ̇ / Ω in contact.
    - ROP (eq. 9) and mechanical specific energy (Teale).

    `stick_tol` (default 0.05, in [0, 1)) and `n_peaks` (default 32: maxima and minima kept
    per variable) as for `sweep`. Works on a batch of trajectories too when called under
    `jax.vmap`. Returns a `Regime`. Raises `ValueError` for a negative or non-finite
    `t_transient`, one that leaves no save time in the window, or `stick_tol` outside [0, 1).
    """
    if t_transient is None:
        t_transient = default_t_transient(traj.t[..., -1] if isinstance(traj.t, jax.core.Tracer)
                                          else float(np.max(np.asarray(traj.t)[..., -1])))
    if not isinstance(traj.t, jax.core.Tracer) and not isinstance(t_transient, jax.core.Tracer):
        t_np = np.asarray(traj.t)
        tt = float(t_transient)
        if not np.isfinite(tt) or tt < 0:
            raise ValueError(f"`t_transient` must be a time >= 0 s, got {t_transient!r}.")
        if t_np.ndim == 1 and not np.any(t_np >= tt):
            raise ValueError(
                f"`t_transient`={t_transient} s leaves no save time in the window "
                f"(the trajectory ends at t = {t_np[-1]} s)."
            )
    if not (0 <= stick_tol < 1):
        raise ValueError(f"`stick_tol` must be in [0, 1), got {stick_tol!r}.")
    traced = isinstance(traj.t, jax.core.Tracer) or isinstance(t_transient, jax.core.Tracer)
    if traced:  # inside the user's jit/vmap: inline
        return classify_window(traj, p, t_transient, stick_tol, int(n_peaks))
    # Concrete call: one compiled function (op-by-op dispatch would take seconds).
    reg = _classify_jit(traj, p, jnp.asarray(t_transient, jnp.float64), float(stick_tol), int(n_peaks))
    warn_wall_penetration(reg.metrics["wall_penetration_fraction"])
    return reg


_classify_jit = eqx.filter_jit(classify_window)
