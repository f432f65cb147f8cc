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
    C.length_figure(__doc__, argv, NAME, C.WOB_HIGH_LENGTH, "67.72 kN", (7, 8))


if __name__ == "__main__":
    main()
