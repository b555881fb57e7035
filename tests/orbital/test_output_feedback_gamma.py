"""gamma_min of the generic H-infinity output feedback (control equation (16) and filter equation (17)).

Checked by its definition on the cart-pole swing: the bracket [gamma_infeasible, gamma_min] is within
rtol, the design at gamma_min meets C1, C2, C4, the one at gamma_infeasible does not (while the control
equation alone is still solvable there: the filter is what binds), gamma_min is at least the state
feedback's, and it grows with the measurement noise sigma_y (the filter needs more attenuation
headroom the less it can trust the positions).
"""

import numpy as np
import pytest

from hinfwalk.orbital import (
    design_hinf,
    design_output_feedback,
    find_orbit,
    gamma_min_output_feedback,
    linearize_transverse,
)
from hinfwalk.orbital.models import cart_pole, rimless_wheel
from hinfwalk.riccati import RiccatiError

WEIGHTS = dict(Q=[10.0, 10.0, 10.0], R=1.0, sigma_w=0.1)


@pytest.fixture(scope="module")
def swing():
    sys = cart_pole()
    x0 = [-0.2 * 0.5 * np.sin(1.0) / 1.2, 1.0, 0.0, 0.0]
    orb = find_orbit(sys, x0, fixed=[0, 1], n_grid=1201)
    return sys, linearize_transverse(sys, orb)


@pytest.fixture(scope="module")
def noisy(swing):
    sys, lin = swing
    return gamma_min_output_feedback(sys, lin, sigma_y=1.0, rtol=2e-2, **WEIGHTS)


def _feasible(sys, lin, gamma, sigma_y):
    try:
        of = design_output_feedback(sys, design_hinf(lin, gamma, **WEIGHTS), sigma_y=sigma_y)
    except RiccatiError:
        return False
    return all(c["ok"] for c in of.conditions.values())


def test_bracket_and_conditions(swing, noisy):
    sys, lin = swing
    r = noisy
    assert r.converged and r.gamma_infeasible is not None
    assert r.gamma_infeasible < r.gamma_min <= r.gamma_infeasible * (1 + r.rtol)
    assert r.gamma_min >= r.state_gamma_min
    assert all(c["ok"] for c in r.design.conditions.values()) and r.design.gamma == r.gamma_min
    assert _feasible(sys, lin, r.gamma_min, 1.0)
    assert not _feasible(sys, lin, r.gamma_infeasible, 1.0)
    # the control equation alone is still solvable below gamma_min: with noisy positions the filter binds
    assert design_hinf(lin, r.gamma_infeasible, **WEIGHTS).spectral_radius < 1.0
    assert r.gamma_min > 2.0 * r.state_gamma_min


@pytest.mark.slow
def test_gamma_min_grows_with_the_measurement_noise(swing, noisy):
    sys, lin = swing
    quiet = gamma_min_output_feedback(sys, lin, sigma_y=1e-3, rtol=2e-2, **WEIGHTS)
    assert quiet.state_gamma_min <= quiet.gamma_min < noisy.gamma_min
    # precise positions: the output feedback costs almost nothing over the state feedback
    assert quiet.gamma_min <= 1.1 * quiet.state_gamma_min


def test_bad_inputs():
    sys, ex = rimless_wheel()
    lin = linearize_transverse(sys, find_orbit(sys, [ex.theta_plus, ex.omega_star]))
    with pytest.raises(ValueError, match="no output"):
        gamma_min_output_feedback(sys, lin)
    swing_sys = cart_pole()
    with pytest.raises(ValueError, match="rtol"):
        gamma_min_output_feedback(swing_sys, lin, rtol=0.0)
    with pytest.raises(ValueError, match="max_iter"):
        gamma_min_output_feedback(swing_sys, lin, max_iter=-1)
