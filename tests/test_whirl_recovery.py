"""experiments/whirl_recovery.py: the decay-time fit on a hand-made hyperbolic swing, and
(slow) the smoke size end to end."""

import json
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "experiments"))
import whirl_recovery as W  # noqa: E402


def test_decay_time_recovers_a_hyperbolic_swing():
    t = 100.0 * np.arange(8)
    for tau in (150.0, 600.0, 2000.0):
        swing = list(80.0 / (1.0 + t / tau))
        assert W.decay_time(swing) == pytest.approx(tau, rel=1e-12)
    assert np.isnan(W.decay_time([80.0, 70.0]))  # too few windows
    assert W.decay_time([80.0, 80.0, 80.0]) == float("inf")  # no decay


@pytest.mark.slow
def test_smoke_size_end_to_end(tmp_path):
    W.main(["--size", "smoke", "--out", str(tmp_path)])
    out = json.loads((tmp_path / "whirl_recovery_smoke.json").read_text())
    assert out["start"] == "wall" and len(out["runs"]) == 2
    for r in out["runs"]:
        assert r["success"] and r["whirl_before"] == 1.0  # the wall start whirls before the procedure
        assert r["depth_lost_m"] > 0 and r["duration_s"] == pytest.approx(r["hold_s"] + W.DOWN + r["ramp_s"])
    assert (tmp_path / "whirl_recovery_time.png").stat().st_size > 5_000


def test_swing_period_of_a_planar_swing_with_ripples():
    """r = |(x, y)| of a swing along a tilted line, period 2π/ω, plus a fast axial-like ripple
    in r that `swing_period` must ignore: π/ω."""
    omega = 0.36
    t = np.arange(0.0, 400.0, 0.25)
    s = 0.07 * np.cos(omega * t) + 0.002 * np.sin(7.0 * t)
    xy = np.stack([s * np.cos(0.4), s * np.sin(0.4)], axis=1)
    assert W.swing_period(t, xy, 10.0, 390.0) == pytest.approx(np.pi / omega, rel=2e-3)
    assert np.isnan(W.swing_period(t, xy, 10.0, 12.0))  # no full period in the window
