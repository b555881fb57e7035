"""hinfwalk._hermite.CubicHermite equals scipy's CubicHermiteSpline to the last bit.

The gait's and the Riccati solution's splines moved from scipy (whose import costs a CLI start
0.3-0.6 s) to this class; every simulated number depends on them, so the check is equality,
not closeness: same values, same signs of zeros, NaN where scipy gives NaN.
"""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicHermiteSpline

import hinfwalk as hw
from hinfwalk._hermite import CubicHermite


def _points(x, rng, n=2000):
    span = x[-1] - x[0]
    inside = rng.uniform(x[0], x[-1], n)
    outside = rng.uniform(x[0] - 0.2 * span, x[-1] + 0.2 * span, n // 4)
    mids = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([x, mids, inside, outside, [x[0], x[-1], np.nan, -0.0]])


def _same(a, b):
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True)
    finite = np.isfinite(a)
    assert np.array_equal(np.signbit(a[finite]), np.signbit(b[finite]))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 40),
    trailing=st.sampled_from([(), (3,), (2, 2)]),
    seed=st.integers(0, 2**32 - 1),
    scale=st.floats(1e-3, 1e3),
)
def test_values_and_derivative_equal_scipy_bit_for_bit(n, trailing, seed, scale):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.01, 1.0, n)) * scale - rng.uniform(-5, 5)
    y = rng.standard_normal((n, *trailing)) * scale
    dy = rng.standard_normal((n, *trailing))
    ref, ours = CubicHermiteSpline(x, y, dy), CubicHermite(x, y, dy)
    p = _points(x, rng, 300)
    _same(ref(p), ours(p))
    _same(ref.derivative()(p), ours.derivative()(p))
    _same(np.asarray(ref(float(p[3]))), ours(float(p[3])))  # scalar in, (trailing) shape out
    _same(ref(p[:6].reshape(2, 3)), ours(p[:6].reshape(2, 3)))


def test_the_gait_splines_equal_scipy_bit_for_bit():
    orbit = hw.load_gait("rabbit").orbit()
    rng = np.random.default_rng(1)
    cases = [
        (orbit.theta[::-1], orbit.zeta[::-1], orbit.dzeta[::-1]),
        (orbit.theta[::-1], orbit.time[::-1], -1.0 / np.sqrt(2 * orbit.zeta[::-1])),
        (orbit.time, orbit.theta, -np.sqrt(2 * orbit.zeta)),
    ]
    for x, y, dy in cases:
        ref, ours = CubicHermiteSpline(x, y, dy), CubicHermite(x, y, dy)
        p = _points(x, rng)
        _same(ref(p), ours(p))
        _same(ref.derivative()(p), ours.derivative()(p))


@pytest.mark.parametrize(
    "x, y, dy, match",
    [
        ([0.0], [1.0], [0.0], "at least 2 points"),
        ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0], "strictly increasing"),
        ([0.0, 1.0], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0], "one per x"),
        ([0.0, 1.0], [0.0, 1.0], [0.0], "one per x"),
    ],
)
def test_bad_breakpoints_are_refused(x, y, dy, match):
    with pytest.raises(ValueError, match=match):
        CubicHermite(x, y, dy)


def test_loading_a_gait_and_its_orbit_does_not_import_scipy_interpolate():
    code = (
        "import sys, hinfwalk as hw; g = hw.load_gait('rabbit'); o = g.orbit(); o.theta_at(0.1); o.zeta_at(0.2);"
        "print('scipy.interpolate' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
