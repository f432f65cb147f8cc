"""Figs. 7 and 8 of the paper: bifurcation diagrams against drill-string length at
W_ob = 67.72 kN.

Section 4.1, second part: as Figs. 5-6 (e_o = 0.0127 m, D_w = 0.381 m, Table 3, 30 rpm),
with the weight on bit raised to 67.72 kN (the value printed in section 4.1; section 4.2
uses 66.72 kN for Fig. 11). `l_dp` is swept from 100 m to 10 000 m.

- Fig. 7, "reset": every length from the default initial state.
- Fig. 8, "previous": each length from the final state of the previous (shorter) length.

Paper's claims to compare: reset, bit-bounce starts at 3000 m (later than at 22.24 kN), and
larger torsional and lateral peaks at great depth. Previous: no critical vibrations except a
peak close to 500 m (stick-slip and bit-bounce) and, close to 10 000 m, bit-bounce and then
whirl.

    python experiments/fig07_08_length_68kN.py [--full] [--out DIR]
"""

import _common as C  # noqa: I001  (first: sets up the devices before JAX starts)

NAME = "fig07_08_length_68kN"


def main(argv=None):
    timer = C.Timer()
    args = C.parse_args(__doc__, small=C.Resolution(100, 200.0, 100.0), full=C.Resolution(397, 400.0, 200.0),
                        argv=argv)
    p = C.table3(wob=C.WOB_HIGH_LENGTH)
    reset, previous = C.length_pair(args, NAME, p)
    plots = C.plots_module()
    fig = plots.bifurcation_panels(
        [reset, previous], variables=("z", "phi_dot", "r"),
        labels=["Fig. 7: reset initial conditions", "Fig. 8: previous initial conditions"],
        title=f"Drill-string length sweep, $W_{{ob}}$ = 67.72 kN, 30 rpm, $D_w$ = 15 in, $e_o$ = 0.5 in; {C.window_text(args)}",
    )
    C.save_figure(args, fig, NAME)
    timer.report(NAME)


if __name__ == "__main__":
    main()
