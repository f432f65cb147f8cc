"""The claim criteria of experiments/claims.py on hand-made flag sequences."""

import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "experiments"))
import claims as C  # noqa: E402


def test_onset_is_the_first_bounce_from_which_half_of_the_rest_bounce():
    x = np.arange(100.0, 1300.0, 100.0)  # 12 lengths
    # the isolated bounce at 200 m does not count (4 of the 11 lengths from there bounce);
    # from 900 m on, 3 of 4 do
    b = np.array([0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0], bool)
    assert C._onset(x, b) == 900.0
    assert np.isnan(C._onset(x, np.zeros(12, bool)))
    assert C._onset(x, np.ones(12, bool)) == 100.0


def test_near_is_within_25_percent_and_rejects_nan():
    assert C._near(1125.0, 1500.0) and C._near(1875.0, 1500.0)
    assert not C._near(1100.0, 1500.0) and not C._near(1900.0, 1500.0)
    assert not C._near(float("nan"), 1500.0) and not C._near(float("inf"), 20.0)


def test_first_critical_speed():
    rpm = np.array([10.0, 12.0, 14.0, 16.0])
    assert C._first_critical(rpm, np.array([0, 0, 1, 0], bool)) == 14.0
    assert C._first_critical(rpm, np.zeros(4, bool)) == float("inf")


def test_every_claim_has_a_unique_key_and_a_criterion():
    keys = [c.key for c in C.CLAIMS]
    assert len(keys) == len(set(keys)) == 19
    assert all(c.criterion and c.paper and c.figure for c in C.CLAIMS)
