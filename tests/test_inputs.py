"""Inputs refused at once, in one line that names the field: unknown keywords (with a "did
you mean"), non-finite values, inverted bounds, distribution families instead of frozen
distributions, distributions with mass outside a field's valid range, repeated or
non-numeric grid values."""

import numpy as np
import pytest
from scipy import stats

import jaxdrill as jd


@pytest.mark.parametrize("make, match", [
    (lambda: jd.DrillString(wbo=1.0), r"DrillString: unknown field 'wbo' \(did you mean 'wob'\?\); its fields: E, G"),
    (lambda: jd.TopDrive(kp=1.0), r"TopDrive: unknown field 'kp' \(did you mean 'k_p'\?\)"),
    (lambda: jd.Schedule([40.0, 50.0], [4e4, 4e4], [20.0], rmp=5.0), r"Schedule: unknown field 'rmp' \(did you mean"),
    (lambda: jd.Perturbation(lateral_vel=0.1), r"unknown field 'lateral_vel' \(did you mean 'lateral_velocity'\?\)"),
    (lambda: jd.SolveSettings(rtoll=1e-9), r"SolveSettings: unknown field 'rtoll' \(did you mean 'rtol'\?\)"),
    (lambda: jd.sweeps.Execution(engin="native"), r"Execution: unknown field 'engin' \(did you mean 'engine'\?\)"),
])
def test_unknown_keyword_names_the_field_it_might_mean(make, match):
    with pytest.raises(TypeError, match=match):
        make()


def test_non_finite_and_inverted_values_say_so():
    for name in ("k_p", "k_i", "j_td", "t_max"):
        with pytest.raises(ValueError, match=f"TopDrive field `{name}` .* must be finite, got nan"):
            jd.TopDrive(**{name: np.nan})
    with pytest.raises(ValueError, match="must be finite, got inf"):
        jd.DrillString(wob=np.inf)
    with pytest.raises(ValueError, match=r"`rpm_bounds` is inverted: low 100 > high 50 rev/min"):
        jd.Schedule([60.0, 70.0], [4e4, 4e4], [20.0], rpm_bounds=(100.0, 50.0))
    with pytest.raises(ValueError, match=r"`wob_bounds` is inverted"):
        jd.Schedule([60.0, 70.0], [4e4, 4e4], [20.0], wob_bounds=(9e4, 1e4))
    with pytest.raises(ValueError, match=r"Schedule `t_switch` must be finite"):
        jd.Schedule([60.0, 70.0], [4e4, 4e4], [np.nan])
    with pytest.raises(ValueError, match="`max_rpm_rate` must be a finite rate > 0"):
        jd.Schedule([60.0, 70.0], [4e4, 4e4], [20.0], max_rpm_rate=0.0)


def test_uncertainty_checks_its_distributions_when_built():
    with pytest.raises(ValueError, match=r"`k_c` .* distribution family scipy.stats.norm itself"):
        jd.Uncertainty(k_c=stats.norm)
    with pytest.raises(ValueError, match=r"`k_c` .* puts 10.6 % of its mass outside the valid range \(> 0 N/m\)"):
        jd.Uncertainty(k_c=stats.norm(2.5e7, 2e7))
    with pytest.raises(ValueError, match=r"`rho_fl` .* 10 % of its mass outside the valid range \(>= 0"):
        jd.Uncertainty(rho_fl=stats.uniform(-100.0, 1000.0))
    with pytest.raises(ValueError, match=r"'kc' is not a numeric DrillString field \(did you mean 'k_c'\?\)"):
        jd.Uncertainty(kc=stats.uniform(1e7, 1e7))
    # supports inside the range pass, a support touching a ">= 0" bound too
    jd.Uncertainty(k_c=stats.lognorm(0.5, scale=2.5e7), rho_fl=stats.uniform(0.0, 2000.0), c2=stats.norm(0.0, 1e-4))


def test_grid_values_are_numbers_given_once():
    p = jd.DrillString()
    with pytest.raises(ValueError, match=r"`grid\['rpm'\]` repeats \[40.0\] rev/min"):
        jd.sweep(p, {"rpm": [40.0, 40.0, 60.0]}, t1=1.0, progress=False)
    with pytest.raises(ValueError, match=r"`grid\['wob'\]` must be numbers in N, got \['a', 'b'\]"):
        jd.sweep(p, {"wob": ["a", "b"]}, t1=1.0, progress=False)
