"""The paper's named operating points (docs/model.md section 4), as `DrillString`s.

Which regime each one shows is an outcome of the model and of the initial state, not a
promise of its name.
"""

from __future__ import annotations

from .params import DrillString

__all__ = ["presets"]


def _make_presets() -> dict[str, DrillString]:
    return {
        # Table 2: normal operation.
        "normal": DrillString(),
        # Section 3.2: bit-bounce with stick-slip.
        "bounce_stickslip": DrillString(l_dp=5000.0, rpm=20.0),
        # Section 3.3: bit-bounce with whirl.
        "bounce_whirl": DrillString(l_dp=5000.0, rpm=40.0),
        # Section 5, Fig. 13: the mitigation study's starting point.
        "mitigation": DrillString(l_dp=5000.0, rpm=45.0, wob=66.72e3),
    }


class _Presets(dict):
    """A dict whose missing keys raise a `KeyError` listing the available presets."""

    def __missing__(self, key):
        raise KeyError(f"Unknown preset {key!r}; available presets: {sorted(self)}.")


presets: dict[str, DrillString] = _Presets(_make_presets())
