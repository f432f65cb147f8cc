"""experiments/mechanisms.py (the measured mechanisms of the six bit-bounce claims) and how
experiments/claims.py reads them: the agreement measure on hand-made flags, the score's
"reproduced or explained" counts, and (slow) the script at its smoke size."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

EXPERIMENTS = pathlib.Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXPERIMENTS))
# experiments/_common.py (imported by mechanisms) sets XLA_FLAGS and MPLBACKEND for the
# experiments' own processes; only those two are put back, for the subprocesses that other
# tests of this worker start (the rest of the environment is not touched).
_SET_BY_EXPERIMENTS = ("XLA_FLAGS", "MPLBACKEND")
_before = {k: os.environ.get(k) for k in _SET_BY_EXPERIMENTS}
import claims as C  # noqa: E402
import mechanisms as M  # noqa: E402

for _k, _v in _before.items():
    if _v is None:
        os.environ.pop(_k, None)
    else:
        os.environ[_k] = _v


def test_agreement_counts_and_best_factor():
    ratio = np.array([0.5, 0.9, 1.1, 1.3, 1.6, 2.0])  # W_ob / W_c
    predicted = ratio < 1.0
    simulated = np.array([1, 1, 1, 1, 0, 0], bool)  # bounces up to 1.3 W_c
    a = M.agreement(predicted, simulated, ratio)
    assert a["points"] == 6 and a["agree"] == pytest.approx(4 / 6)
    assert (a["both_bounce"], a["both_quiet"], a["bounce_not_predicted"], a["predicted_not_bounce"]) == (2, 2, 2, 0)
    assert a["recall_below_wc"] == 1.0
    assert a["kappa"] == 1.6 and a["agree_kappa"] == 1.0  # "bounces iff W_ob < 1.6 W_c" separates them
    assert a["min_ratio_quiet"] == 1.6


def test_claims_score_reads_measured_mechanisms(tmp_path):
    claims = {"fig5_onset": {"explained": True, "text": "onset moves", "parameter": "s_o = 0.0007 m"},
              "fig17_wob": {"explained": False, "text": "marginal", "parameter": None}}
    (tmp_path / "mechanisms_default.json").write_text(json.dumps({"claims": claims}))
    mech, source = C.measured_mechanisms(tmp_path, "smoke")  # falls back to the default size
    assert source == "mechanisms_default.json" and mech["fig5_onset"][0] and not mech["fig17_wob"][0]
    assert C.measured_mechanisms(tmp_path / "none", "smoke") == ({}, None)
    hit = {"normal"}  # one claim reproduced, one explained, 17 open
    scored = {"steady": {k: {"pass": np.full((1, 1), k in hit), "value": [["v"]]} for k in C.CLAIM_KEYS}}
    text, counts = C.start_table(scored, mech)
    assert counts["any_start"] == 1 and counts["explained"] == 1
    assert "reproduced or explained: 2 of 19" in text
    assert 4 not in counts["open"] and 19 in counts["open"] and 1 not in counts["open"] and len(counts["open"]) == 17
    assert "explained: onset moves" in text and "not explained: marginal" in text


@pytest.mark.slow
def test_script_runs_at_smoke_size(tmp_path):
    """The whole script at its smoke size (about 2 min on 2 cores, most of it compilation)."""
    run = subprocess.run([sys.executable, str(EXPERIMENTS / "mechanisms.py"), "--size", "smoke", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    m = json.loads((tmp_path / "mechanisms_smoke.json").read_text())
    assert set(m["claims"]) == set(M.KEYS)
    assert all(0.0 <= a["agree"] <= 1.0 for a in m["maps"].values())
    assert (tmp_path / "mechanisms_smoke.png").stat().st_size > 0
    assert "| 4 |" in (tmp_path / "mechanisms_smoke.md").read_text()
