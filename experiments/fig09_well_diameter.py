"""Fig. 9 of the paper: the 26-inch well, W_ob = 22.24 kN, reset initial conditions.

What is varied. Section 4.1 introduces Fig. 9 with "A higher value of well diameter is
considered, corresponding to situations related to the well opening where 26" is a typical
value. The weight on bit is 22.24 kN and all other parameters remain the same." That is
one well diameter, D_w = 26 in = 0.6604 m, instead of 15 in, with everything else as in
Fig. 5, and the discussion that follows reads like the length diagrams of Figs. 5-8 ("only
three peaks where the deflection is significant", "not enough to induce lateral contact ...
for this range of parameters"). The caption says "Diagrams varying well diameter", but no
range of diameters is given anywhere and the section is "Influence of drill-string length".
We therefore read Fig. 9 as **the length sweep (l_dp 100-10 000 m, reset) at D_w = 26 in**,
and draw it beside the same sweep at 15 in (Fig. 5) for comparison.

The other reading is available as `--vary d_well`: D_w swept from 15 in to 26 in at a
fixed `--l-dp` (default 5000 m, the reference length of section 4.2; the paper gives no
length for Fig. 9), reset initial conditions.

Note what a larger well changes in this model: the clearance c_w = (D_w - De_co)/2 (76 mm
-> 216 mm), the bit radius in the torque on bit (T_ob ∝ r_w = D_w/2: "larger contact
surface with the formation") and the cutting depth term, and the viscous torque c_t.

Paper's claims to compare: stick-slip is preponderant for every value, the other responses
are bit-bounce ("no desirable operational dynamics"); φ̇ well above the table speed even
without stick-slip; no whirl (only three peaks of significant deflection, none reaching the
wall).

    python experiments/fig09_well_diameter.py [--full] [--vary {length,d_well}] [--l-dp M]
"""

import _common as C  # noqa: I001  (first: sets up the devices before JAX starts)

import numpy as np

NAME = "fig09_well_diameter"
D_WELL_15IN = 0.381


def _extra(ap):
    ap.add_argument("--vary", choices=("length", "d_well"), default="length",
                    help="what the diagrams sweep: l_dp at D_w = 26 in (default, see the docstring) "
                         "or D_w from 15 in to 26 in at --l-dp")
    ap.add_argument("--l-dp", type=float, default=5000.0, help="drill-pipe length (m) for --vary d_well")


def main(argv=None):
    timer = C.Timer()
    args = C.parse_args(__doc__, small=C.Resolution(100, 200.0, 100.0), full=C.Resolution(397, 400.0, 200.0),
                        extra=_extra, argv=argv)
    plots = C.plots_module()
    if args.vary == "length":
        p26 = C.table3(wob=C.WOB_LOW, d_well=C.D_WELL_26IN)
        p15 = C.table3(wob=C.WOB_LOW, d_well=D_WELL_15IN)
        r26 = C.run_sweep(args, f"{NAME}_length_26in_reset", p26, C.length_grid(args))
        r15 = C.run_sweep(args, f"{NAME}_length_15in_reset", p15, C.length_grid(args))
        fig = plots.bifurcation_panels(
            [r26, r15], variables=("z", "phi_dot", "r"),
            labels=["Fig. 9: D_w = 26 in", "Fig. 5 for comparison: D_w = 15 in"],
            title=("Drill-string length sweep, reset, $W_{ob}$ = 22.24 kN, 30 rpm, $e_o$ = 0.5 in; "
                   + C.window_text(args)),
        )
        C.save_figure(args, fig, f"{NAME}_length")
    else:
        p = C.table3(wob=C.WOB_LOW, l_dp=args.l_dp)
        grid = {"d_well": np.linspace(D_WELL_15IN, C.D_WELL_26IN, args.res.points)}
        res = C.run_sweep(args, f"{NAME}_dwell_l{args.l_dp:g}_reset", p, grid)
        fig = plots.bifurcation_panels(
            res, variables=("z", "phi_dot", "r"), labels=["reset"], units={"d_well": "in"},
            title=(f"Well-diameter sweep 15-26 in, reset, $l_{{dp}}$ = {args.l_dp:g} m, $W_{{ob}}$ = 22.24 kN, "
                   f"30 rpm; {C.window_text(args)}"),
        )
        C.save_figure(args, fig, f"{NAME}_dwell_l{args.l_dp:g}")
    timer.report(NAME)


if __name__ == "__main__":
    main()
