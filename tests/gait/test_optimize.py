"""Gait optimization with IPOPT (section 5.2)."""

import time

import numpy as np
import pytest

from hinfwalk.gait import GaitOptimizationError, GaitSettings, load, optimize_gait


def test_cold_start_regenerates_the_shipped_gait():
    t0 = time.perf_counter()
    gait = optimize_gait(step_length=0.45, speed=0.80)
    elapsed = time.perf_counter() - t0
    shipped = load("rabbit")
    assert np.abs(gait.alpha - shipped.alpha).max() < 1e-6
    assert gait.cost == pytest.approx(shipped.cost, rel=1e-6)
    assert elapsed < 60  # the benchmark target (10 s on 2 cores) is measured in bench/, not here


def test_without_impact_margin_the_optimum_matches_the_reference_feasibility_figures():
    """SPEC 3.2: cost <= ~820, peak torque ~32 N m, friction ratio <= 0.43, delta^2 Psi ~ 0.63."""
    gait = optimize_gait(settings=GaitSettings(mu=0.6, impact_mu=0.6, strike_window=0.0))
    m = gait.margins()
    assert gait.cost < 830
    assert m["peak_torque"] == pytest.approx(32.0, abs=1.0)
    assert m["max_friction_ratio"] <= 0.435
    assert m["delta2_psi"] == pytest.approx(0.63, abs=0.02)
    assert m["impact_friction_ratio"] == pytest.approx(0.6, abs=1e-6)  # active: why the shipped gait keeps a margin


def test_infeasible_request_names_status_and_constraints():
    with pytest.raises(GaitOptimizationError) as info:
        # 15 iterations end as 60 do (Maximum_Iterations_Exceeded, the same five violated groups, period among
        # them; measured), in half the time
        optimize_gait(speed=5.0, max_iter=15)
    err = info.value
    assert err.status
    assert "period" in str(err) and err.violations
    assert any("period" in name for name in err.violations)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"step_length": -0.1}, "step_length"),
        ({"speed": 0.0}, "speed"),
        ({"speed": 50.0}, "speed"),
        ({"n_grid": 7}, "n_grid"),
        ({"mu": -1}, "mu"),
    ],
)
def test_bad_settings_are_named(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GaitSettings(**kwargs)
