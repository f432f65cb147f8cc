"""The paper's named operating points (docs/model.md section 4), as `DrillString`s.

A preset is named after a regime only if it shows that regime from its own start
(`DrillString.start`, docs/model.md section 5b; the model is multistable): measured over
t = 100-200 s at the defaults, exact contact,

- `normal` (steady start): no critical vibration;
- `bounce_stickslip` (rest start): bit-bounce with stick-slip (off the rock ~70 % of the
  time, the bit nearly stops, min φ̇ ≈ 0.005 rad/s); from the steady start it drills
  normally, from the wall start it whirls backward without bouncing;
- `bounce_whirl` (wall start): bit-bounce with backward whirl, the paper's Fig. 4 (off
  the rock ~69 %, on the wall throughout, θ̇/Ω ≈ −1.29); from the steady start it only
  bounces;
- `mitigation` (steady start): the mitigation study's starting point (Fig. 13); it drills
  normally from the steady start and bounces with backward whirl from the wall start.
"""

from __future__ import annotations

from .params import DrillString

__all__ = ["presets"]


def _make_presets() -> dict[str, DrillString]:
    return {
        # Table 2: normal operation.
        "normal": DrillString(),
        # Section 3.2: bit-bounce with stick-slip (shown from rest).
        "bounce_stickslip": DrillString(l_dp=5000.0, rpm=20.0, start="rest"),
        # Section 3.3, Fig. 4: bit-bounce with (backward) whirl (shown from the wall).
        "bounce_whirl": DrillString(l_dp=5000.0, rpm=40.0, start="wall"),
        # Section 5, Fig. 13: the mitigation study's starting point.
        "mitigation": DrillString(l_dp=5000.0, rpm=45.0, wob=66.72e3),
    }


class _Presets(dict):
    """A dict whose missing keys raise a `KeyError` listing the available presets."""

    def __missing__(self, key):
        raise KeyError(f"Unknown preset {key!r}; available presets: {sorted(self)}.")


presets: dict[str, DrillString] = _Presets(_make_presets())
"""The paper's four cases by name, each a `DrillString` (docs/model.md section 4):

- "normal": Table 2 (2000 m, 30 rpm, 44.76 kN), steady start;
- "bounce_stickslip": 5000 m, 20 rpm, from rest (section 3.2);
- "bounce_whirl": 5000 m, 40 rpm, from the wall (section 3.3, Fig. 4);
- "mitigation": 5000 m, 45 rpm, 66.72 kN, steady start (section 5, Fig. 13).

An unknown name raises `KeyError` listing the presets. `jaxdrill presets` prints them."""
