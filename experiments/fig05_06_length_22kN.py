"""Figs. 5 and 6 of the paper: bifurcation diagrams against drill-string length at
W_ob = 22.24 kN.

Section 4.1: e_o = 0.0127 m (0.5 in), D_w = 0.381 m (15 in), W_ob = 22.24 kN, the other
parameters of Table 3 (30 rpm = π rad/s, l_BHA = 300 m, ...). "Drill-string length" is the
drill-pipe length `l_dp` (docs/model.md section 3 item 9), swept here from 100 m to 10 000 m.

- Fig. 5, "reset": every length starts from the default initial state.
- Fig. 6, "previous": each length starts from the final state of the previous (shorter)
  length (`jd.sweep(mode="continue", axis="l_dp")`).

Drawn side by side, rows = peaks of z (axial), φ̇ (torsional) and r (lateral) in the window
after the transient, with the critical vibrations marked along the length axis.

Paper's claims to compare: reset, efficient responses up to about 1500 m, bit-bounce beyond;
whirl around 7000 m and beyond 8000 m with an abrupt drop of φ̇ near 7000 m; r grows with
length. Previous: fewer critical behaviours, appropriate conditions extended to about
7000 m.

    python experiments/fig05_06_length_22kN.py [--full] [--out DIR]
"""

import _common as C  # noqa: I001  (first: sets up the devices before JAX starts)

NAME = "fig05_06_length_22kN"


def main(argv=None):
    C.length_figure(__doc__, argv, NAME, C.WOB_LOW, "22.24 kN", (5, 6))


if __name__ == "__main__":
    main()
