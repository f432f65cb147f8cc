"""Figs. 10 and 11 of the paper: rotary-speed up- and down-sweeps at l_dp = 5000 m.

Section 4.2: length 5000 m, the parameters of Table 3 (e_o = 0.0127 m, D_w = 0.381 m), the
rotary-table speed walked up ("up-sweep") and down ("down-sweep"), each speed starting from
the final state of the previous one: `jd.sweep(mode="continue", axis="rpm")` and the same
with `reverse=True`. Both weights on bit run in one call each (the WOB axis is vmapped, the
RPM axis scanned):

- Fig. 10: W_ob = 22.24 kN; Fig. 11: W_ob = 66.72 kN (the value printed in section 4.2).

The paper gives no RPM range; we sweep 10-80 rpm (the mitigation of Figs. 12-17 moves
between 20 and 45 rpm). As in the paper the up- and the down-sweep are overlaid, with the
up-sweep's critical vibrations marked below the data and the down-sweep's above; rows are
(a) axial z and (b) lateral r (the paper's two panels), plus φ̇ for reference, each with
its peaks (dots, the paper's maxima) and troughs (rings, where bit-bounce z < −s_o and
stick φ̇ = 0 show), and (d) the stick-slip severity (max φ̇ − min φ̇)/(2 mean φ̇) against
the speed, the curve drillers read for stick-slip.

Paper's claims to compare: at 22.24 kN no critical vibrations up to about 30 rpm in the
up-sweep and below 20 rpm in the down-sweep, bit-bounce and whirl beyond, up- and
down-sweeps differ (sensitivity to the initial conditions). At 66.72 kN a wider range of
non-critical responses, with stick-slip and some whirl at low speed, especially in the
down-sweep.

    python experiments/fig10_11_rpm_sweeps.py [--full] [--out DIR]
"""

import _common as C  # noqa: I001  (first: sets up the devices before JAX starts)

import numpy as np

NAME = "fig10_11_rpm_sweeps"
RPM_RANGE = (10.0, 80.0)


def main(argv=None):
    timer = C.Timer()
    args = C.parse_args(__doc__, small=C.Resolution(71, 200.0, 100.0), full=C.Resolution(281, 400.0, 200.0),
                        argv=argv)
    p = C.table3(l_dp=5000.0)
    grid = {"wob": np.array([C.WOB_LOW, C.WOB_HIGH_RPM]), "rpm": np.linspace(*RPM_RANGE, args.res.points)}
    up = C.run_sweep(args, f"{NAME}_up", p, grid, mode="continue", axis="rpm")
    down = C.run_sweep(args, f"{NAME}_down", p, grid, mode="continue", axis="rpm", reverse=True)
    plots = C.plots_module()
    for fig_no, wob in ((10, C.WOB_LOW), (11, C.WOB_HIGH_RPM)):
        u, d = up.select(wob=wob), down.select(wob=wob)
        fig = plots.bifurcation_panels(
            [u, d], variables=("z", "r", "phi_dot"), labels=["up-sweep", "down-sweep"], layout="overlay",
            metrics=("stick_slip_severity",),
            title=(f"Fig. {fig_no}: rotary-speed up- and down-sweeps, $W_{{ob}}$ = {wob / 1e3:.2f} kN, "
                   f"$l_{{dp}}$ = 5000 m; {C.window_text(args)}"),
        )
        C.save_figure(args, fig, f"fig{fig_no}_rpm_sweeps_{wob / 1e3:.2f}kN")
    timer.report(NAME)


if __name__ == "__main__":
    main()
