"""Keeps the numpy/scipy oracle (reference_model.py) honest against docs/model.md.

All numbers below are copied from docs/model.md (sections 4 and 5).
"""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference_model as rm  # noqa: E402

# docs/model.md section 5 pins eps and tau for the checks.
PIN = {"eps": 100.0, "tau": 10.0}

# docs/model.md section 4: derived values for the defaults (relative tolerance 1e-6).
DERIVED = {
    "m_a": 159990.2465,
    "m_l": 119367.6144,
    "J": 861.06465,
    "k_a": 815040.07,
    "k_t": 1769.6991,
    "I": 1.3239750e-4,
    "c_h": 21829.692,
    "c_t": 7.3877950,
    "rop": 8.810947e-4,
    "delta_c": 1.7621895e-3,
}
CUT = 1.8322039e-3  # zeta * sqrt(D_w * delta_c / 2)


@pytest.mark.parametrize("name", sorted(DERIVED))
def test_derived(name):
    d = rm.derived(rm.params(**PIN))
    assert d[name] == pytest.approx(DERIVED[name], rel=1e-6)


def test_cutting_term_and_omega():
    p = rm.params(**PIN)
    d = rm.derived(p)
    cut = p["zeta"] * np.sqrt(p["d_well"] * d["delta_c"] / 2.0)
    assert cut == pytest.approx(CUT, rel=1e-6)
    assert d["omega"] == pytest.approx(np.pi, rel=1e-15)  # 30 rpm = pi rad/s


def _check(sol, table, rtol):
    got = np.stack([sol["r"], sol["z"], sol["phid"], sol["theta_dot"]], axis=1)
    ref = np.asarray(table)
    err = np.abs(got - ref)
    assert np.all(err <= rtol * np.abs(ref) + 1e-10), (got, ref)


def test_normal_table():
    # preset normal, default initial state, t = 0.5 and 1.0 (columns r, z, phid, theta_dot)
    table = [
        [1.259024118e-02, 4.042289921e-03, 3.194205407, 3.254623730],
        [1.294456177e-02, 2.983002234e-03, 3.289483342, 3.297030150],
    ]
    p = rm.preset("normal", **PIN)
    sol = rm.solve(p, [0.5, 1.0], method="DOP853", rtol=1e-12, atol=1e-14)
    _check(sol, table, 1e-6)


def test_wall_contact_table_short():
    # The normal preset never reaches the wall; this exercises the wall branch
    # (docs/model.md section 5, third table, t = 0.5 and 1.0, pass at 1e-5).
    table = [
        [7.742964093e-02, 3.674023848e-03, 2.734002004, 1.463980649],
        [7.724351821e-02, 9.466698825e-04, 2.645516334, 1.060016357],
    ]
    p = rm.preset("normal", lateral_stiffness="consistent", **PIN)
    y0 = rm.initial_state(p)
    y0[:4] = [0.078, 0.0, 0.0, 0.2]
    sol = rm.solve(p, [0.5, 1.0], y0=y0, method="DOP853", rtol=1e-12, atol=1e-14)
    _check(sol, table, 1e-5)


def test_rhs_safe_at_centre_and_rest():
    p = rm.params(**PIN)
    y = rm.initial_state(p)
    y[:4] = 0.0  # r = 0 and V = 0
    dy = rm.rhs(0.0, y, p)
    assert dy.shape == (9,) and np.all(np.isfinite(dy))
    f = rm.forces(y, p)
    assert all(np.isfinite(v) for v in f.values())
