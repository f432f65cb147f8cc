"""Point-list sweeps (`jd.sweep(p, points={...})`): equal to `simulate` + `classify` point by
point, on every engine, resumable and in parts like grid sweeps, exported with the fields
as coordinates; clear errors."""

import importlib.util

import numpy as np
import pytest

import jaxdrill as jd

P = jd.presets["bounce_whirl"].replace(start="steady")  # on-centre bouncing: not chaotic over short runs
PTS = {"rpm": np.array([45.0, 60.0, 70.0]), "wob": np.array([60e3, 50e3, 40e3])}
KW = dict(t1=6.0, t_transient=3.0, progress=False)
TS = np.linspace(3.0, 6.0, 301)


def test_points_equal_simulate_and_classify():
    res = jd.sweep(P, points=PTS, engine="vmap", **KW)
    assert res.dims == ("point",) and res.shape == (3,)
    np.testing.assert_array_equal(res.points["rpm"], PTS["rpm"])
    for i in range(3):
        q = P.replace(rpm=PTS["rpm"][i], wob=PTS["wob"][i])
        reg = jd.classify(jd.simulate(q, t1=6.0, ts=TS), q, t_transient=3.0)
        for m in ("off_rock_fraction", "max_r", "mean_phi_dot", "mean_rop"):
            np.testing.assert_allclose(res.metrics[m][i], reg.metrics[m], rtol=1e-9, err_msg=m)  # vmap: last bits
    for eng in ("refill", "native"):
        other = jd.sweep(P, points=PTS, engine=eng, **KW)
        for m in ("mean_phi_dot", "max_r", "mean_rop"):
            np.testing.assert_allclose(other.metrics[m], res.metrics[m], rtol=1e-6, err_msg=(eng, m))


def test_points_resume_parts_and_export(tmp_path):
    out = tmp_path / "pts.npz"
    whole = jd.sweep(P, points=PTS, engine="refill", out=out, chunk_size=1, lanes=1, **KW)
    again = jd.sweep(P, points=PTS, engine="refill", out=out, chunk_size=1, lanes=1, **KW)
    assert again.meta.get("reused") and np.array_equal(again.metrics["max_r"], whole.metrics["max_r"])
    parts = [jd.sweep(P, points=PTS, engine="refill", chunk_size=1, lanes=1, part=(k, 2), **KW) for k in range(2)]
    merged = jd.SweepResult.merge(parts)
    np.testing.assert_array_equal(merged.metrics["max_r"], whole.metrics["max_r"])
    # another point list is another sweep: the file is not reused for it
    with pytest.raises(ValueError, match="another"):
        jd.sweep(P, points=dict(PTS, rpm=PTS["rpm"] + 1.0), engine="refill", out=out, **KW)
    if importlib.util.find_spec("xarray"):
        ds = whole.to_xarray()
        np.testing.assert_array_equal(ds["wob"].values, PTS["wob"])
        assert ds["wob"].dims == ("point",) and ds["wob"].attrs["units"] == "N"


def test_point_list_errors():
    with pytest.raises(ValueError, match="equal lengths"):
        jd.sweep(P, points={"rpm": [40.0, 50.0], "wob": [5e4]}, **KW)
    with pytest.raises(ValueError, match="not a DrillString field"):
        jd.sweep(P, points={"rpmm": [40.0]}, **KW)
    with pytest.raises(ValueError, match="not both"):
        jd.sweep(P, {"rpm": [40.0]}, points={"wob": [5e4]}, **KW)
    with pytest.raises(ValueError, match="invalid point.*mu_d"):
        jd.sweep(P, points={"mu_d": [0.3, 0.5]}, **KW)  # mu_d > mu_e at the second point
    with pytest.raises(ValueError, match="`grid`.*or `points`"):
        jd.sweep(P, **KW)
