"""Figures of a simulated run: the paper's four-panel phase portraits (Figs. 2-4),
stacked time histories and amplitude spectra, with units on every axis and the critical
levels drawn in.

Every function takes a `Trajectory` and the `DrillString` it was simulated with, returns a
`matplotlib.figure.Figure` and accepts `window=(t_start, t_end)` (s) to restrict the data
drawn. Figures are built with the object-oriented API on `matplotlib.figure.Figure`
directly, never through `pyplot`, so nothing is registered in pyplot's global state and the
functions work under any backend (Agg included) and in threads. Save with
`fig.savefig("out.png", dpi=150)`; in Jupyter a returned figure displays itself.

```python
import jaxdrill as jd
from jaxdrill import plots
p = jd.presets["bounce_whirl"]
tr = jd.simulate(p, t1=200.0)
plots.phase_portraits(tr, p, t_transient=100.0).savefig("phase.png", dpi=150)
plots.time_histories(tr, p, t_transient=100.0).savefig("time.png", dpi=150)
plots.time_histories(tr, p, surface=True)   # with the surface torque and weight on bit
plots.spectra(tr, p, t_transient=100.0).savefig("spectra.png", dpi=150)
```

Units drawn: displacements in mm, velocities in mm/s, angular speeds in rad/s, angles in
rad, forces in kN, torques in kN m, time in s.

Figures of a sweep (`jd.sweep` -> `SweepResult`), same conventions:

```python
rpm = np.linspace(10, 80, 64)
up = jd.sweep(p, {"rpm": rpm}, t1=200.0, mode="continue")
down = jd.sweep(p, {"rpm": rpm}, t1=200.0, mode="continue", reverse=True)
plots.bifurcation_panels([up, down]).savefig("bif.png", dpi=150)      # Figs. 10-11
plots.bifurcation_panels([up, down], extrema="max")   # the paper's maxima-only form
plots.bifurcation_panels([up, down], metrics=("stick_slip_severity",))  # + severity row
plots.sweep_metric([up, down], "stick_slip_severity")  # severity against rpm alone
res = jd.sweep(p, {"rpm": rpm, "wob": np.linspace(10e3, 100e3, 64)}, t1=200.0)
plots.regime_map(res).savefig("map.png", dpi=150)
plots.severity_maps(res).savefig("severity.png", dpi=150)
plots.bifurcation(res.select(wob=22.24e3), "phi_dot")   # one row of a 2-D sweep
```

Swept coordinates are drawn in user units: rpm in rev/min, W_ob in kN, lengths and
diameters in m (`units={"d_well": "in"}` for inches); metrics: fractions in %, ROP in m/h,
MSE in MPa.

The figure of a replayed operating schedule (Figs. 12-17):

```python
from jaxdrill.optimise import paper_strategy_rpm
schedule = paper_strategy_rpm()
stages, tr = jd.replay_strategy(jd.presets["mitigation"], schedule, t1=470.0, return_trajectory=True)
plots.plot_schedule(jd.presets["mitigation"], schedule, tr, stages=stages).savefig("schedule.png", dpi=150)
```

Figures of basin stability and of the whirl threshold (docs/model.md section 5b), and of
parameter sensitivities:

```python
import numpy as np
import scipy.stats
q = jd.presets["normal"]
grid = {"rpm": np.linspace(30, 60, 8), "wob": np.linspace(30e3, 60e3, 8)}
kick = jd.Perturbation(lateral_velocity=(0.0, 0.08))
basin = jd.basin_stability(q, grid, n=32, perturbation=kick)
plots.basin_map(basin, "whirl").savefig("basin_whirl.png", dpi=150)  # P(whirl) per cell
plots.threshold_map(jd.whirl_threshold(q, grid)).savefig("threshold.png", dpi=150)
nominal = jd.sweep(q, grid, t1=200.0)       # the same grid at the nominal parameters
u = jd.Uncertainty(mu_e=scipy.stats.uniform(0.30, 0.10))
under = jd.basin_stability(q, grid, n=64, perturbation=None, uncertainty=u)
plots.uncertainty_maps(nominal, under, level=0.9)   # regime map | P(bit-bounce) | P(stick-slip)
s = jd.sensitivities(q, t1=20.0)             # the first t_transient = 10 s discarded
plots.sensitivity_bars(s).savefig("sensitivity.png", dpi=150)  # ranked f·∂m/∂f per measure
```

Figures of the top drive (docs/model.md section 9, `docs/control.md`):

```python
maps = {"prescribed": res_prescribed, "soft_speed": res_soft}   # 2-D sweeps, rpm x W_ob
plots.controller_maps(maps)                  # one colour scale across the controllers
plots.gain_map(res_gains, marks={"soft_speed": jd.TopDrive.soft_speed(p)})  # a k_p x k_i sweep
plots.controller_histories({"prescribed": tr0, "soft_speed": tr1})
```

The distributed pipe's waves over depth and time (docs/model.md section 10):

```python
q = jd.DrillString(l_dp=5000.0, rpm=60.0, pipe_segments=40, start="rest")
plots.pipe_waves(jd.simulate(q, t1=10.0), q).savefig("waves.png", dpi=150)
```

Every figure of a result is a function here that takes the result and returns the
`Figure` (with `ax=` to draw into given axes where the figure has them); results carry
no `plot` method.

Bifurcation diagrams draw both envelopes by default, the peaks (local maxima, dots) and
the troughs (local minima, rings) of each point: the troughs are where the paper's
bit-bounce flag (z < −s_o) and stick (φ̇ = 0) show. The bit-bounce marker and the maps'
bit-bounce classes are the classifier's flag, the bit off the rock (p_b ≤ 0) somewhere in
the window, which a bit can meet with z above −s_o.

Modules, each one figure family read top to bottom: `trajectory` (phase portraits, time
histories), `spectrum` (amplitude spectra with the natural frequencies), `bifurcation` (with
its marker rows and legend in `bifurcation_marks`), `curves` (a metric against the swept
field), `maps` (regime and severity maps), `schedule`, `basin` (basin-stability and
whirl-threshold maps), `sensitivity` (ranked sensitivity bars), `top_drive` (controllers
side by side, the gain landscape, histories under each controller), `pipe` (the distributed
pipe's space–time maps); `style` holds the colours,
units and helpers they share.
"""

from .basin import basin_map as basin_map
from .basin import threshold_map as threshold_map
from .bifurcation import bifurcation as bifurcation
from .bifurcation import bifurcation_panels as bifurcation_panels
from .curves import sweep_metric as sweep_metric
from .maps import regime_map as regime_map
from .pipe import pipe_waves as pipe_waves
from .maps import severity_maps as severity_maps
from .schedule import plot_schedule as plot_schedule
from .sensitivity import sensitivity_bars as sensitivity_bars
from .spectrum import spectra as spectra
from .top_drive import controller_histories as controller_histories
from .top_drive import controller_maps as controller_maps
from .top_drive import gain_map as gain_map
from .uncertainty import sobol_bars as sobol_bars
from .uncertainty import uncertainty_maps as uncertainty_maps
from .trajectory import phase_portraits as phase_portraits
from .trajectory import time_histories as time_histories

__all__ = [
    "phase_portraits", "time_histories", "spectra",
    "bifurcation", "bifurcation_panels", "sweep_metric", "regime_map", "severity_maps",
    "plot_schedule", "basin_map", "threshold_map", "sensitivity_bars",
    "controller_maps", "gain_map", "controller_histories", "sobol_bars", "uncertainty_maps", "pipe_waves",
]
