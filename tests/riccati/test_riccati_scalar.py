"""A scalar periodic problem with a closed-form solution (Bernoulli equation).

With C1 = 0 and eps = 0 (so Q = 0 and the default W = 0), eq. (16) reads
    -dp/dt = 2 a(t) p + s(t) p^2,    s = gamma^-2 b1^2 - b2(t)^2,
and r = 1/p satisfies the *linear* equation dr/dt = 2 a(t) r + s(t). With
I_a(t) = int_0^t a and I_s = int_0^T exp(-2 I_a) s,
    r(t) = exp(2 I_a(t)) [r(0) + int_0^t exp(-2 I_a(tau)) s(tau) dtau],
and the jump p(T-) = j^2 p(0+), i.e. r(0) = j^2 r(T), gives
    r(T) = exp(2 I_a(T)) I_s / (1 - j^2 exp(2 I_a(T))).
It is positive (p > 0) when s < 0 and j^2 exp(2 I_a(T)) > 1 (an open loop that is unstable
with the jump); the multiplier of the period map at p is 1 / (j^2 exp(2 I_a(T))), so the
spectral radius of the closed-loop monodromy is 1 / (|j| exp(I_a(T))). The trivial fixed point
p = 0 is also periodic (and not positive definite): the solver must find the other one.
"""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from hinfwalk.riccati import solve_periodic_dre, solve_periodic_riccati

B1 = 0.3
GAMMA = 1.0


def _closed_form(T, a0, a1, j, b20):
    w = 2 * np.pi / T

    def Ia(t):
        return a0 * t + a1 / w * (1 - np.cos(w * t))

    def s(t):
        return (B1 / GAMMA) ** 2 - (b20 * (1 + 0.5 * np.cos(w * t))) ** 2

    def integrand(tau):
        return np.exp(-2 * Ia(tau)) * s(tau)

    Is = quad(integrand, 0, T, epsabs=0, epsrel=1e-13, limit=200)[0]
    eAT = np.exp(2 * Ia(T))
    rT = eAT * Is / (1 - j**2 * eAT)
    r0 = j**2 * rT

    def p(t):
        return 1.0 / (np.exp(2 * Ia(t)) * (r0 + quad(integrand, 0, t, epsabs=0, epsrel=1e-13, limit=200)[0]))

    return p, 1.0 / (abs(j) * np.exp(Ia(T)))


@settings(max_examples=12, deadline=None)
@given(
    T=st.floats(0.3, 2.0),
    a0=st.floats(-0.5, 1.5),
    a1=st.floats(-1.0, 1.0),
    j=st.floats(0.3, 2.5),
    b20=st.floats(0.8, 2.0),
)
def test_scalar_bernoulli_closed_form(T, a0, a1, j, b20):
    """p(t) matches the closed form to 1e-8 relative at grid points and between them
    (observed ~1e-12); the spectral radius matches 1 / (|j| exp(a0 T))."""
    assume(abs(j) * np.exp(a0 * T) > 1.05)
    w = 2 * np.pi / T
    p_exact, rho_exact = _closed_form(T, a0, a1, j, b20)

    def A(t):
        return np.array([[a0 + a1 * np.sin(w * t)]])

    def B2(t):
        return np.array([[b20 * (1 + 0.5 * np.cos(w * t))]])

    sol = solve_periodic_riccati(A, [[B1]], B2, np.zeros((1, 1)), T, [[j]], GAMMA, 0.0)
    assert sol.jump_weight[0, 0] == 0.0
    idx = np.r_[0 : sol.t.size : 97, sol.t.size - 1]
    exact = np.array([p_exact(t) for t in sol.t[idx]])
    np.testing.assert_allclose(sol.P[idx, 0, 0], exact, rtol=1e-8)
    t_mid = np.linspace(0.013, 0.987, 7) * T
    np.testing.assert_allclose(sol.P_at(t_mid)[:, 0, 0], [p_exact(t) for t in t_mid], rtol=1e-8)
    assert sol.spectral_radius == pytest.approx(rho_exact, rel=1e-8)
    assert sol.P[-1, 0, 0] == pytest.approx(j**2 * sol.P[0, 0, 0], rel=1e-10)


@pytest.mark.parametrize("method", ["magnus", "ode"])
def test_indefinite_q_fallback(method):
    """General core with Q < 0: -dp/dt = 2 a p - 1 - p^2 (a = 2). The solution from p = 0 escapes
    (so the Magnus tree cannot be used and the interval-by-interval sweep takes over), the start
    from W = 0 fails, the restart converges to the stabilizing root p+ = a + sqrt(a^2 - 1)."""
    a = 2.0
    sol = solve_periodic_dre([[a]], [[-1.0]], [[-1.0]], 2.0, [[1.0]], n_grid=200, method=method)
    np.testing.assert_allclose(sol.P[:, 0, 0], a + np.sqrt(a * a - 1), rtol=1e-9)
    assert sol.spectral_radius == pytest.approx(np.exp(-np.sqrt(a * a - 1) * 2.0), rel=1e-8)
    assert sol.gamma is None and sol.eps is None
